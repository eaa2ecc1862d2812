"""Writing result files atomically, so that a failed run never leaves a partial file."""

import contextlib
import os
import tempfile
from pathlib import Path

from rr_arm.errors import RrArmError


def check_output_path(path, *, field_name="--output"):
    """Raises if ``path`` cannot be written: its folder is missing or it is a folder."""
    path = Path(path)
    if path.is_dir():
        raise RrArmError(f"{field_name}: {path} is a directory; give a file name")
    if not path.parent.is_dir():
        raise RrArmError(f"{field_name}: the directory {path.parent} does not exist")


@contextlib.contextmanager
def atomic_output(path, *, field_name="--output"):
    """Yields a temporary path beside ``path``; renames it into place if the block succeeds.

    On any exception (Ctrl-C included) the temporary file is removed and
    ``path`` is untouched, so readers only ever see a complete file.
    """
    path = Path(path)
    check_output_path(path, field_name=field_name)
    temporary = None
    try:
        try:
            fd, temporary = tempfile.mkstemp(
                dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix
            )
        except OSError as e:
            raise RrArmError(
                f"{field_name}: cannot write in {path.parent} ({e.strerror})"
            ) from None
        os.close(fd)
        # mkstemp makes the file private (0600); give it the usual umask mode.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        yield Path(temporary)
        os.replace(temporary, path)
    except BaseException:
        # Ctrl-C included: the temporary goes, the destination is untouched.
        if temporary is not None:
            Path(temporary).unlink(missing_ok=True)
        raise


def write_text_atomically(path, text, *, field_name="--output"):
    """Writes ``text`` to a temporary file beside ``path``, then renames it into place."""
    with atomic_output(path, field_name=field_name) as temporary:
        temporary.write_text(text)
