"""Reading a model's files: within a bound of bytes, as UTF-8, and only in its folders.

``read_bounded`` reads a regular file of at most a bound without blocking on
it; ``model_text`` is a ModelSource's XML text. A model reads only in its own
folder, the folder of the package it is in (``model_folders``), and the
folders of the packages it names (rr_arm.model_includes); ``within`` says
whether a file, its links followed, lies there.
"""

import os
import stat
from pathlib import Path

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_MODEL_BYTES, shown_text

# The model files rr_arm reads, by their extension.
MODEL_SUFFIXES = (".urdf", ".sdf", ".xacro")
# What a model may read in, for messages.
CONFINED = "outside the model's folder and the packages it names (rr_arm reads nowhere else)"


def read_bounded(path, *, bound, field_name, what):
    """The bytes of a regular file of at most ``bound`` bytes, read without blocking on it.

    Raises:
        RrArmError: naming ``field_name``: the path is missing, unreadable, not a
            regular file (a FIFO, a device) or larger than ``bound``.
    """
    try:
        # Opened without blocking: a FIFO with no writer must not wait for ever.
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise RrArmError(
            f"{field_name}: {what} {shown_text(path)} cannot be read ({e.strerror})"
        ) from None
    with os.fdopen(descriptor, "rb") as f:
        status = os.fstat(f.fileno())
        if not stat.S_ISREG(status.st_mode):
            raise RrArmError(
                f"{field_name}: {what} {shown_text(path)} is not a regular file "
                f"(a device, a pipe or a folder)"
            )
        if status.st_size > bound:
            raise RrArmError(
                f"{field_name}: {what} {shown_text(path)} is larger than {bound:,} bytes, "
                f"the most rr_arm reads"
            )
        os.set_blocking(f.fileno(), True)
        content = f.read(bound + 1)
    if len(content) > bound:
        raise RrArmError(
            f"{field_name}: {what} {shown_text(path)} is larger than {bound:,} bytes, "
            f"the most rr_arm reads"
        )
    return content


def decoded_text(content, *, name):
    """``content`` as UTF-8 text; one line naming ``name`` where it is not."""
    try:
        return content.decode("utf-8")
    except UnicodeDecodeError as e:
        raise RrArmError(
            f"arm.model: {shown_text(name)} is not UTF-8 text (byte {e.start} is "
            f"{content[e.start]:#x})"
        ) from None


def model_text(source):
    """A ModelSource's XML text: its text, or its file's, read within MAX_MODEL_BYTES.

    Raises:
        RrArmError: the file cannot be read (read_bounded) or is not UTF-8.
    """
    if source.text is not None:
        return source.text
    content = read_bounded(
        source.filename, bound=MAX_MODEL_BYTES, field_name="arm.model", what="the model file"
    )
    return decoded_text(content, name=source.name)


def within(path, folders):
    """Whether ``path``, its links followed, lies in one of the resolved ``folders``."""
    real = os.path.realpath(path)
    return any(real == folder or real.startswith(folder.rstrip("/") + "/") for folder in folders)


def model_folders(model_file):
    """The resolved folders a model file reads in by itself: its own, and its package's.

    Its package is the nearest folder at or above the file's that holds a
    package.xml; () for a model given as text (None).
    """
    if model_file is None:
        return ()
    folder = Path(os.path.realpath(model_file)).parent
    folders = [str(folder)]
    for candidate in (folder, *folder.parents):
        if (candidate / "package.xml").is_file():
            folders.append(str(candidate))
            break
    return tuple(dict.fromkeys(folders))
