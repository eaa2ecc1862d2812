"""Expands one xacro file in a process of its own, confined: rr_arm.model_xacro runs it.

rr_arm.model_xacro runs this file as a script (``python -I -B xacro_child.py``)
with an empty environment, and writes the request to its stdin as JSON: the
file, the folders it may read in, the packages ``$(find NAME)`` may name
({name: folder}), the folders that hold the xacro and yaml packages, and its
bounds. The answer on stdout is one line of JSON and, after it, the expanded
text: ``{"size": bytes, "found": [names], "reads": [files], "listed":
[folders]}`` then ``size`` bytes of UTF-8; or one of ``{"refused": [verb,
subject, reason]}``, ``{"unknown_package": name}``, ``{"failed": message}``,
``{"memory": true}`` and ``{"too_large": true}``.

It imports nothing of rr_arm, so that it starts in a tenth of a second.
Before it reads the file it limits itself (address space, CPU time, no file
to write, no core dump) and adds a Python audit hook that refuses to open a
file outside those folders, or one that is not a regular file or is larger
than the bound, to write, to run a program or to reach the network. The
hook is a safeguard around code that the user trusts, not a sandbox: only
trusted files come here.
"""

import json
import math
import os
import resource
import stat
import sys

# The audit events refused outright: those that change files, run programs or
# reach the network. Opening and listing are checked instead.
_REFUSED_PREFIXES = (
    "os.",
    "subprocess.",
    "socket.",
    "ctypes.",
    "shutil.",
    "pty.",
    "webbrowser.",
    "urllib.",
    "http.",
    "ftplib.",
    "smtplib.",
    "imaplib.",
    "poplib.",
    "nntplib.",
    "telnetlib.",
)
_LISTINGS = ("os.listdir", "os.scandir")
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_TRUNC
# Python's own modules, which an import inside xacro may still open.
_MODULE_SUFFIXES = (".py", ".pyc", ".so")
_CONFINED = "outside the model's folder and the packages it names (rr_arm reads nowhere else)"


class Refused(Exception):
    """What the expansion may not do; the message says it to the user."""


def _within(path, folders):
    real = os.path.realpath(path)
    return any(real == folder or real.startswith(folder.rstrip("/") + "/") for folder in folders)


class Confinement:
    """The audit hook: reads only in ``roots`` (which ``$(find …)`` extends), nothing else.

    Args:
        roots: the folders the expansion may read in.
        max_bytes: the largest file it may read (bytes).
    """

    def __init__(self, roots, *, max_bytes):
        self.roots = [os.path.realpath(root) for root in roots]
        self.max_bytes = max_bytes
        self.modules = [os.path.realpath(entry) for entry in sys.path if os.path.isdir(entry)]
        self.refusals, self.reads, self.listed = [], [], []

    def refuse(self, verb, subject, reason=""):
        """Refuses what the expansion does, said as ``verb subject`` and ``reason``."""
        self.refusals.append({"refused": [verb, subject, reason]})
        raise Refused(f"{verb} {subject}{reason}")

    def __call__(self, event, args):
        if event == "open":
            self._check_open(*args)
        elif event in _LISTINGS:
            self._check_listing(args[0])
        elif event.startswith(_REFUSED_PREFIXES):
            self.refuse("runs", event, " while it expands, which rr_arm refuses")

    def _check_open(self, path, mode, flags):
        if isinstance(path, int):
            return
        path = os.fsdecode(path)
        if any(letter in (mode or "") for letter in "wax+") or (flags or 0) & _WRITE_FLAGS:
            self.refuse("writes", path, " while it expands, which rr_arm refuses")
        if path.endswith(_MODULE_SUFFIXES) and _within(path, self.modules):
            return
        if not _within(path, self.roots):
            self.refuse("reads", path, f", {_CONFINED}")
        try:
            status = os.stat(path)
        except OSError:
            # Missing: xacro says so (or skips an optional include).
            return
        if not stat.S_ISREG(status.st_mode):
            self.refuse(
                "reads", path, ", which is not a regular file (a device, a pipe or a folder)"
            )
        if status.st_size > self.max_bytes:
            self.refuse(
                f"reads {path}, larger than {self.max_bytes:,} bytes, the most rr_arm reads"
            )
        self.reads.append(os.path.realpath(path))

    def _check_listing(self, path):
        path = os.fsdecode(path) if path is not None else "."
        if _within(path, self.modules):
            return
        if not _within(path, self.roots):
            self.refuse("lists", path, f", {_CONFINED}")
        self.listed.append(os.path.realpath(path))


def _limit(request):
    memory = request["memory"]
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    # CPU time past the parent's wall-time limit: a child left behind stops too.
    seconds = math.ceil(request["seconds"]) + 1
    resource.setrlimit(resource.RLIMIT_CPU, (seconds, seconds + 1))
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _substitutions(substitution_args, confinement, packages, found):
    """Points $(find …) at ``packages`` and refuses $(env …) and $(optenv …)."""

    class UnknownPackage(Exception):
        pass

    def find(name):
        if name not in packages:
            confinement.refusals.append({"unknown_package": name})
            raise UnknownPackage(name)
        folder = packages[name]
        confinement.roots.append(os.path.realpath(folder))
        found.append(name)
        return folder

    def environment(kind):
        def refused(name, *default, **defaults):
            confinement.refuse(
                "uses",
                f"$({kind} {name})",
                "; rr_arm expands xacro without the environment: write the value in the file",
            )

        return refused

    substitution_args._eval_find = find
    substitution_args._eval_env = environment("env")
    substitution_args._eval_optenv = environment("optenv")
    substitution_args._eval_dict.update(
        find=find, env=substitution_args._eval_env, optenv=substitution_args._eval_optenv
    )


def _expand(request):
    # minidom imports its parser when it first parses: before the hook, here.
    import xml.dom.expatbuilder  # noqa: F401

    import xacro
    from xacro import substitution_args

    confinement = Confinement(request["roots"], max_bytes=request["max_bytes"])
    found = []
    _substitutions(substitution_args, confinement, request["packages"], found)
    sys.addaudithook(confinement)
    try:
        text = xacro.process_file(request["file"]).toprettyxml(indent="  ")
    except Exception as e:
        if confinement.refusals:
            return confinement.refusals[0], b""
        if _caused_by(e, MemoryError):
            return {"memory": True}, b""
        cause = getattr(e, "exc", None) or e
        message = str(e).strip() or str(cause).strip()
        return {"failed": message.splitlines()[0] if message else type(cause).__name__}, b""
    if confinement.refusals:
        return confinement.refusals[0], b""
    data = text.encode("utf-8")
    if len(data) > request["max_bytes"]:
        return {"too_large": True}, b""
    header = {
        "size": len(data),
        "found": sorted(set(found)),
        "reads": sorted(set(confinement.reads)),
        "listed": sorted(set(confinement.listed)),
    }
    return header, data


def _caused_by(error, kind):
    """Whether ``error`` is of ``kind`` or wraps one (xacro keeps its cause in ``exc``)."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, kind):
            return True
        seen.add(id(error))
        error = getattr(error, "exc", None) or error.__cause__ or error.__context__
    return False


def main():
    request = json.loads(sys.stdin.buffer.read())
    _limit(request)
    sys.path.extend(folder for folder in request["sys_path"] if folder not in sys.path)
    # xacro's warnings and messages go to stderr, which no one reads.
    stdout, sys.stdout = sys.stdout, sys.stderr
    header, data = _expand(request)
    stdout.buffer.write(json.dumps(header).encode() + b"\n" + data)
    stdout.buffer.flush()


if __name__ == "__main__":
    main()
