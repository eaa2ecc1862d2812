"""xacro: a ``.xacro`` model expanded, only when the user trusts it, in a confined child process.

A xacro file runs the code it holds, so it is expanded only when the user
trusts it (``--trust-xacro``, or ``RR_ARM_TRUST_XACRO=1``): with the ``xacro``
package (the extra ``rr_arm[models]``), in a child process
(rr_arm.xacro_child) without the environment, within MAX_XACRO_SECONDS and
MAX_XACRO_MEMORY, reading only in the model's folders and the packages its
``$(find NAME)`` names, resolved through the arm's package map
(rr_arm.model_packages).
"""

import contextlib
import dataclasses
import hashlib
import importlib.util
import json
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

from rr_arm.caches import Cache
from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_MODEL_BYTES, MAX_XACRO_MEMORY, MAX_XACRO_SECONDS, shown_text
from rr_arm.model_packages import download_refusal, remote_packages, search_note
from rr_arm.model_reading import model_folders, read_bounded

# The environment variable that says xacro files may be expanded; the
# command line's --trust-xacro sets it for the run and its worker processes.
TRUST_XACRO_VARIABLE = "RR_ARM_TRUST_XACRO"


def xacro_trusted():
    """Whether the user trusts xacro files to be expanded (RR_ARM_TRUST_XACRO=1)."""
    return os.environ.get(TRUST_XACRO_VARIABLE) == "1"


@contextlib.contextmanager
def trusting_xacro(trusted):
    """Sets RR_ARM_TRUST_XACRO=1 within the block if ``trusted`` (so worker processes see it)."""
    if not trusted:
        yield
        return
    saved = os.environ.get(TRUST_XACRO_VARIABLE)
    os.environ[TRUST_XACRO_VARIABLE] = "1"
    try:
        yield
    finally:
        if saved is None:
            del os.environ[TRUST_XACRO_VARIABLE]
        else:
            os.environ[TRUST_XACRO_VARIABLE] = saved


_XACRO_CHILD = Path(__file__).with_name("xacro_child.py")
# The most bytes of the child's first line, which holds the files it read.
_HEADER_BYTES = 1_000_000


@dataclasses.dataclass(frozen=True)
class _Expansion:
    """A xacro file's expansion, and the files and folders it read, by their content."""

    text: str
    found: tuple
    reads: tuple
    listed: tuple
    fingerprint: str


_expansions = Cache("xacro_expansions", size=16)


def expand_xacro(path, *, name, package_map):
    """The URDF text of a trusted .xacro file, and the packages its ``$(find …)`` named.

    Expanded in a child process (rr_arm.xacro_child; see the module
    docstring), and kept per process while the files it read are unchanged.
    Threads may expand at once.

    Raises:
        RrArmError: the file is not trusted (RR_ARM_TRUST_XACRO), the xacro
            package is missing, or the file does not expand within the bounds
            and its folders.
    """
    path = Path(os.path.realpath(path))
    if not xacro_trusted():
        urdf = path.name.removesuffix(".xacro")
        urdf = urdf if urdf.endswith((".urdf", ".sdf")) else f"{urdf}.urdf"
        raise RrArmError(
            f"arm.model: {shown_text(name)} is a xacro file, and expanding one runs the code "
            f"it holds: if you trust it, pass --trust-xacro (or set {TRUST_XACRO_VARIABLE}=1), "
            f"or expand it yourself (xacro {path.name} > {urdf}) and name the URDF"
        )
    if _module_folders() is None:
        raise RrArmError(
            f"arm.model: {shown_text(name)} is a xacro file; expanding it needs the xacro "
            f"package: pip install 'rr_arm[models]'"
        )
    packages = {package: package_map.GetPath(package) for package in package_map.GetPackageNames()}
    key = (str(path), tuple(sorted(packages.items())))
    kept = _expansions.kept(key)
    if kept is not None and _fingerprint(kept.reads, kept.listed) == kept.fingerprint:
        return kept.text, kept.found
    header, text = _run_xacro_child(path, name=name, packages=packages)
    reads, listed = tuple(header.get("reads", ())), tuple(header.get("listed", ()))
    found = tuple(header.get("found", ()))
    expansion = _Expansion(text, found, reads, listed, _fingerprint(reads, listed))
    _expansions.keep(key, expansion)
    return expansion.text, expansion.found


def _module_folders():
    """The folders that hold the xacro and yaml packages, for the child's sys.path; None without.

    The child starts isolated (``python -I``), and xacro may be on the
    PYTHONPATH (a ROS installation's).
    """
    folders = []
    for name in ("xacro", "yaml"):
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            return None
        folders.append(str(Path(spec.origin).parent.parent))
    return list(dict.fromkeys(folders))


def _fingerprint(reads, listed):
    """A hash of the files' contents and the folders' names; None if one cannot be read."""
    digest = hashlib.sha1()
    try:
        for file in reads:
            content = read_bounded(file, bound=MAX_MODEL_BYTES, field_name="", what="")
            digest.update(hashlib.sha1(content).digest())
        for folder in listed:
            digest.update("\0".join(sorted(os.listdir(folder))).encode("utf-8", "surrogateescape"))
    except (RrArmError, OSError):
        return None
    return digest.hexdigest()


def _run_xacro_child(path, *, name, packages):
    """Runs rr_arm.xacro_child on ``path``; returns its answer and the expanded text.

    Raises:
        RrArmError: the child refused, failed, took longer than
            MAX_XACRO_SECONDS or answered more than MAX_MODEL_BYTES.
    """
    request = {
        "file": str(path),
        "roots": list(model_folders(path)),
        "packages": packages,
        "sys_path": _module_folders(),
        "max_bytes": MAX_MODEL_BYTES,
        "memory": MAX_XACRO_MEMORY,
        "seconds": MAX_XACRO_SECONDS,
    }
    deadline = time.monotonic() + MAX_XACRO_SECONDS
    # An empty environment: $(env …) reads nothing of the user's.
    process = subprocess.Popen(
        [sys.executable, "-I", "-B", "-X", "utf8", str(_XACRO_CHILD)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env={},
        cwd=path.parent,
    )
    try:
        with contextlib.suppress(BrokenPipeError):
            process.stdin.write(json.dumps(request).encode())
        with contextlib.suppress(BrokenPipeError):
            process.stdin.close()
        output = _read_until(process.stdout, deadline, bound=MAX_MODEL_BYTES + _HEADER_BYTES)
        if output is not None:
            try:
                process.wait(timeout=max(deadline - time.monotonic(), 0.0))
            except subprocess.TimeoutExpired:
                output = None
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        process.stdout.close()
    if output is None or process.returncode == -signal.SIGXCPU:
        raise RrArmError(
            f"arm.model: {shown_text(name)} does not expand within {MAX_XACRO_SECONDS:g} s, "
            f"the longest rr_arm waits for xacro"
        )
    line, _, data = output.partition(b"\n")
    try:
        header = json.loads(line)
    except ValueError:
        header = None
    if not isinstance(header, dict):
        header = {}
    if len(data) > MAX_MODEL_BYTES or header.get("too_large"):
        raise RrArmError(
            f"arm.model: {shown_text(name)} expands to more than {MAX_MODEL_BYTES:,} bytes, "
            f"the most rr_arm reads"
        )
    if "size" in header and header["size"] == len(data):
        return header, data.decode("utf-8")
    raise _child_error(header, name=name, returncode=process.returncode)


def _read_until(stream, deadline, *, bound):
    """A pipe's bytes until its end, or None at ``deadline``; at most ``bound`` + 1 of them."""
    chunks, size = [], 0
    with selectors.DefaultSelector() as selector:
        selector.register(stream, selectors.EVENT_READ)
        while size <= bound:
            if not selector.select(max(deadline - time.monotonic(), 0.0)):
                return None
            chunk = os.read(stream.fileno(), 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    return b"".join(chunks)


def _child_error(header, *, name, returncode):
    """The one-line RrArmError for the child's answer (rr_arm.xacro_child) other than a text."""
    shown_name = shown_text(name)
    if "refused" in header:
        verb, subject, reason = header["refused"]
        return RrArmError(f"arm.model: {shown_name} {verb} {shown_text(subject)}{reason}")
    if "unknown_package" in header:
        package = header["unknown_package"]
        if package in remote_packages():
            return download_refusal(package, name=name)
        return RrArmError(
            f"arm.model: {shown_name} uses $(find {package}), a package that is not known; "
            f"name its folder in arm.packages{search_note()}"
        )
    if header.get("memory"):
        return RrArmError(
            f"arm.model: {shown_name} needs more than {MAX_XACRO_MEMORY:,} bytes of memory to "
            f"expand, the most rr_arm gives xacro"
        )
    if "failed" in header:
        return RrArmError(f"arm.model: {shown_name} does not expand with xacro: {header['failed']}")
    return RrArmError(
        f"arm.model: {shown_name} does not expand: the process that expands it ended with "
        f"status {returncode} and no answer"
    )
