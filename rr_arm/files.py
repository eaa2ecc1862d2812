"""Writing result files atomically, so that a failed run never leaves a partial file.

Errors about an output name the path and what is wrong with it; the command
line adds the option that gave the path.
"""

import contextlib
import csv
import io
import json
import os
import stat
import tempfile
from pathlib import Path

from rr_arm.errors import RrArmError


class OutputError(RrArmError):
    """An output file that cannot or must not be written.

    Attributes:
        path: the output's path, as given.
    """

    def __init__(self, path, message):
        super().__init__(f"{path}: {message}")
        self.path = Path(path)
        self.message = message

    def __reduce__(self):
        # As a sweep's worker sends it back: by the arguments it was made with.
        return type(self), (self.path, self.message)


def check_output_path(path, *, in_place=False):
    """Raises OutputError unless ``path`` can be written as a new or replaced regular file.

    It must not be a folder, its folder must exist, and if it exists it must
    be a regular file: a device or a pipe would be replaced by a file. Its
    folder must take new files, as the temporary beside it is one; a file
    written ``in_place`` (appended to) needs that only while it does not exist.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(path, "is a directory; give a file name")
    if not path.parent.is_dir():
        raise OutputError(path, f"its directory {path.parent} does not exist")
    if path.exists() and not stat.S_ISREG(path.stat().st_mode):
        raise OutputError(path, "exists and is not a regular file (a device, a pipe?)")
    if path.exists() and not path.stat().st_mode & stat.S_IWUSR:
        raise OutputError(path, "is read-only; make it writable or write elsewhere")
    if not (in_place and path.exists()):
        _check_takes_new_files(path.parent, path)


def check_output_folder(path):
    """Raises OutputError unless ``path`` is a folder that takes new files, or does not exist."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(path, "exists and is not a directory")
    if path.is_dir():
        _check_takes_new_files(path, path)


def _check_takes_new_files(folder, path):
    # A file with no name (O_TMPFILE where the system has it), so that the
    # check leaves nothing behind; access() would pass for root in a
    # read-only or immutable folder.
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise OutputError(path, f"cannot be written in {folder} ({e.strerror})") from None


@contextlib.contextmanager
def atomic_output(path):
    """Yields a temporary path beside ``path``; renames it into place if the block succeeds.

    On any exception (Ctrl-C and termination included) the temporary file is
    removed and ``path`` is untouched, so readers only ever see a complete
    file. A replaced file keeps its permissions; a symbolic link stays a
    link to the rewritten target. A write that fails (a full disk, a
    read-only folder) is an OutputError.
    """
    # A symbolic link is followed: its target is replaced, the link kept.
    path = Path(os.path.realpath(path)) if Path(path).is_symlink() else Path(path)
    check_output_path(path)
    temporary = None
    try:
        try:
            fd, temporary = tempfile.mkstemp(
                dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix
            )
            os.close(fd)
            # mkstemp makes the file private (0600): keep the replaced file's
            # mode, or give a new one the usual umask mode.
            if path.exists():
                mode = stat.S_IMODE(path.stat().st_mode)
            else:
                umask = os.umask(0)
                os.umask(umask)
                mode = 0o666 & ~umask
            os.chmod(temporary, mode)
        except OSError as e:
            raise OutputError(path, f"cannot be written in {path.parent} ({e.strerror})") from None
        try:
            yield Path(temporary)
            os.replace(temporary, path)
        except OSError as e:
            raise OutputError(path, f"cannot be written ({e.strerror})") from None
    except BaseException:
        if temporary is not None:
            Path(temporary).unlink(missing_ok=True)
        raise


def write_text_atomically(path, text):
    """Writes ``text`` to a temporary file beside ``path``, then renames it into place."""
    with atomic_output(path) as temporary:
        temporary.write_text(text)


def format_value(value):
    """A table cell: floats to 12 significant digits, lists as JSON, the rest as text.

    The one precision rule of every CSV and table rr_arm writes.
    """
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.12g}"
    if isinstance(value, (list, tuple)):
        return json.dumps(value)
    return str(value)


def write_csv(path, columns, rows):
    """Writes dict ``rows`` as CSV with the header ``columns``, atomically."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([format_value(row[column]) for column in columns])
    write_text_atomically(path, buffer.getvalue())
