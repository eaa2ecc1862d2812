"""Model files as people have them: packages, includes, xacro, meshes, and what they may read.

``package://NAME/...`` resolves through one Drake ``PackageMap`` per arm
(``make_package_map``): Drake's own ``drake`` package, the shipped ``rr_arm``
package, the packages on ``ROS_PACKAGE_PATH`` (searched within bounds), every
``package.xml`` in the model's folder and the folders above it, and the
scenario's own ``arm.packages`` (which win). A package that only Drake's
downloader has (``drake_models``) is in no map: naming one is refused in one
line that says what Drake would download, before Drake is asked.

A model reads only in its own folder, the folder of the package it is in,
and the folders of the packages it names (``files_of``): the SDF files
it includes (checked for cycles and bounded in depth and number before Drake
parses them), the meshes a drawing takes and the files those name (an OBJ's
material library and textures, a glTF's buffers and images, which Drake's
Meshcat embeds in its page). A symbolic link is followed, and its target must
lie there too.

A ``.xacro`` model runs the code it holds, so it is expanded only when the user
trusts it (``--trust-xacro``, or ``RR_ARM_TRUST_XACRO=1``): with the ``xacro``
package (the extra ``rr_arm[models]``), in a child process
(rr_arm.xacro_child) without the environment, within MAX_XACRO_SECONDS and
MAX_XACRO_MEMORY, reading only in the model's folders and the packages its
``$(find NAME)`` names, resolved through the same map.
"""

import atexit
import contextlib
import dataclasses
import functools
import hashlib
import importlib.util
import io
import json
import logging
import os
import re
import selectors
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
import warnings
import xml.etree.ElementTree as ElementTree
from importlib import resources
from pathlib import Path
from xml.parsers import expat

from pydrake.common import FindResourceOrThrow
from pydrake.multibody.parsing import PackageMap

from rr_arm.errors import RrArmError
from rr_arm.limits import (
    MAX_INCLUDE_DEPTH,
    MAX_INCLUDES,
    MAX_MANIFEST_BYTES,
    MAX_MESH_BYTES,
    MAX_MODEL_BYTES,
    MAX_PACKAGE_SEARCH_DEPTH,
    MAX_PACKAGE_SEARCH_ENTRIES,
    MAX_XACRO_MEMORY,
    MAX_XACRO_SECONDS,
    shown,
    shown_text,
)

# The model files rr_arm reads, by their extension.
MODEL_SUFFIXES = (".urdf", ".sdf", ".xacro")
# The environment variable that says xacro files may be expanded; the
# command line's --trust-xacro sets it for the run and its worker processes.
TRUST_XACRO_VARIABLE = "RR_ARM_TRUST_XACRO"
# What a model may read in, for messages.
_CONFINED = "outside the model's folder and the packages it names (rr_arm reads nowhere else)"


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


def _decoded(content, *, name):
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
    return _decoded(content, name=source.name)


def _parsed(text, *, name):
    try:
        return ElementTree.fromstring(text)
    except ElementTree.ParseError as e:
        raise RrArmError(f"arm.model: {shown_text(name)} does not parse: {e}") from None


# ---------------------------------------------------------------------------
# What a model is made of, and where it may read.


def _within(path, folders):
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


@dataclasses.dataclass(frozen=True)
class ModelFiles:
    """The files a model is made of beyond its own, and the folders it may read in.

    Attributes:
        includes: the resolved files its SDF <include>s name, directly or
            through another, in the order they are found.
        included_meshes: (file, name) of every mesh those files name, by
            the file that names it.
        roots: the resolved folders the model may read in: its own, its
            package's (model_folders), and those of every package it names
            (package:// and model:// URLs, a xacro file's $(find …)).
        mimics: the Mimic of every joint that mimics another, in the model
            and the files it includes.
    """

    includes: tuple
    included_meshes: tuple
    roots: tuple
    mimics: tuple = ()


@dataclasses.dataclass(frozen=True)
class Mimic:
    """A joint that a ``<mimic>`` couples to another: multiplier × (leader − reference) + offset.

    Attributes:
        joint: the name of the joint that follows.
        leader: the name of the joint it follows.
        multiplier, offset, reference: the coupling's terms (an SDF
            ``<mimic>`` has a reference; a URDF one does not).
    """

    joint: str
    leader: str
    multiplier: float = 1.0
    offset: float = 0.0
    reference: float = 0.0

    def follower_position(self, leader_position):
        """Where the coupling puts the joint (rad or m) with the leader at ``leader_position``."""
        return self.multiplier * (leader_position - self.reference) + self.offset


# A package named by a URL in a model's text.
_NAMED_PACKAGE = re.compile(r"(?:package|model)://([^/\s\"'<>]+)")
_files_of = {}


def files_of(source):
    """The ModelFiles of a ModelSource, its XML checked (check_model_xml).

    Kept per process by content and place while the files it includes are
    unchanged.

    Raises:
        RrArmError: the model or a file it includes does not parse, is not
            UTF-8, lies outside the model's folders and packages, cannot be
            read within MAX_MODEL_BYTES, includes itself, or includes more
            than MAX_INCLUDES files or deeper than MAX_INCLUDE_DEPTH; an
            include names a package that is unknown or only downloadable; or
            a joint is refused (check_model_xml).
    """
    key = (source.digest, source.origin, source.packages, source.found_packages)
    kept = _files_of.get(key)
    if kept is not None and kept[0] == _stamps(kept[1].includes):
        return kept[1]
    files = _Includes(source).read()
    if len(_files_of) >= 32:
        _files_of.pop(next(iter(_files_of)))
    _files_of[key] = (_stamps(files.includes), files)
    return files


def _stamps(files):
    """What tells a changed file: its modification time and size, or None if it is gone."""
    stamps = []
    for file in files:
        try:
            status = os.stat(file)
            stamps.append((status.st_mtime_ns, status.st_size))
        except OSError:
            stamps.append(None)
    return tuple(stamps)


class _Includes:
    """Reads a model and, for an SDF model, every file its <include>s name, depth first."""

    def __init__(self, source):
        self.source = source
        self.package_map = source.package_map()
        self.roots = list(model_folders(source.origin))
        self.includes, self.meshes, self.mimics = [], [], []
        for package in source.found_packages:
            self._name(package)

    def read(self):
        root = self._add(model_text(self.source), None)
        self._visit(root, self.source.origin, chain=())
        return ModelFiles(
            tuple(self.includes), tuple(self.meshes), tuple(self.roots), tuple(self.mimics)
        )

    def _name(self, package):
        if self.package_map.Contains(package):
            folder = os.path.realpath(self.package_map.GetPath(package))
            if folder not in self.roots:
                self.roots.append(folder)

    def _add(self, text, file):
        """Parses and checks the text of the model (``file`` None) or of a file it includes."""
        root = _parsed(text, name=self.source.name if file is None else file)
        _check_limits(root, name=self.source.name)
        self.mimics.extend(_mimics(root, name=self.source.name))
        for package in sorted(set(_NAMED_PACKAGE.findall(text))):
            self._name(package)
        if file is not None:
            self.includes.append(file)
            for mesh in root.iter("mesh"):
                name = (mesh.findtext("uri") or mesh.get("filename", "")).strip()
                self.meshes.append((file, name))
        return root

    def _visit(self, root, file, *, chain):
        if root.tag != "sdf":
            return
        name = self.source.name
        for include in root.iter("include"):
            uri = (include.findtext("uri") or "").strip()
            if not uri:
                continue
            target = self._resolve(uri)
            path = (*chain, file, target)
            if target in (*chain, file):
                names = " → ".join(Path(part).name for part in path if part)
                raise RrArmError(f"arm.model: {shown_text(name)} includes itself: {names}")
            if len(path) - 1 > MAX_INCLUDE_DEPTH:
                raise RrArmError(
                    f"arm.model: {shown_text(name)} includes files more than "
                    f"{MAX_INCLUDE_DEPTH} deep (at {shown_text(target)}), the most rr_arm follows"
                )
            if len(self.includes) == MAX_INCLUDES:
                raise RrArmError(
                    f"arm.model: {shown_text(name)} includes more than {MAX_INCLUDES} files, "
                    f"the most rr_arm follows"
                )
            content = read_bounded(
                target, bound=MAX_MODEL_BYTES, field_name="arm.model", what="the included file"
            )
            child = self._add(_decoded(content, name=target), target)
            self._visit(child, target, chain=(*chain, file))

    def _resolve(self, uri):
        """The file an <include>'s URI names, as Drake finds it, where the model may read.

        Drake looks for a relative path from the working folder.
        """
        if uri.startswith(("package://", "model://")):
            self._name(uri.split("://", 1)[1].split("/", 1)[0])
            path = Path(resolve_url(self.package_map, uri))
        else:
            path = Path(uri.removeprefix("file://"))
        if not path.exists():
            raise RrArmError(
                f"arm.model: {shown_text(self.source.name)} includes {shown_text(uri)}, "
                f"which is not there (Drake looks for a relative path from the working folder)"
            )
        if not _within(path, self.roots):
            raise RrArmError(
                f"arm.model: {shown_text(self.source.name)} includes "
                f"{shown_text(os.path.realpath(path))}, {_CONFINED}"
            )
        if path.is_dir():
            return self._resolve(str(path / _model_config_sdf(path)))
        return os.path.realpath(path)


def _model_config_sdf(folder):
    """The SDF file a model folder's model.config names (model.sdf without one)."""
    config = folder / "model.config"
    if not config.exists():
        return "model.sdf"
    content = read_bounded(
        config, bound=MAX_MANIFEST_BYTES, field_name="arm.model", what="the model.config"
    )
    try:
        return (ElementTree.fromstring(content).findtext("sdf") or "model.sdf").strip()
    except ElementTree.ParseError:
        return "model.sdf"


def check_model_xml(source):
    """Raises for what Drake would abort on, read from the XML.

    The model's files (files_of: what it includes, within bounds and
    its folders), and a joint whose lower limit lies above its upper one
    (Drake aborts the process), in the model and every file it includes. A
    mimic joint is the arm's to refuse once its joints are locked
    (rr_arm.arm_plant.lock_joints).

    Raises:
        RrArmError: naming arm.model, the joint or file and what is wrong.
    """
    files_of(source)


def _mimics(root, *, name):
    """The Mimic of each joint of a URDF or SDF root that has a ``<mimic>``."""
    mimics = []
    for joint in root.iter("joint"):
        mimic = joint.find("mimic")
        if mimic is None:
            mimic = joint.find("axis/mimic")
        if mimic is None:
            continue
        terms = {}
        for term in ("multiplier", "offset", "reference"):
            # URDF gives the terms as attributes, SDF as elements.
            value = mimic.get(term, mimic.findtext(term))
            try:
                terms[term] = float(value) if value is not None else None
            except ValueError:
                raise RrArmError(
                    f"arm.model: joint {joint.get('name')!r} of {shown_text(name)} has a <mimic> "
                    f"whose {term} is not a number: {shown(value)}"
                ) from None
        mimics.append(
            Mimic(
                joint.get("name"),
                mimic.get("joint", ""),
                **{term: value for term, value in terms.items() if value is not None},
            )
        )
    return mimics


def _check_limits(root, *, name):
    for joint in root.iter("joint"):
        joint_name = joint.get("name")
        limit = joint.find("limit")
        lower, upper = (None, None) if limit is None else (limit.get("lower"), limit.get("upper"))
        if limit is None:
            lower_node, upper_node = joint.find("axis/limit/lower"), joint.find("axis/limit/upper")
            lower = None if lower_node is None else lower_node.text
            upper = None if upper_node is None else upper_node.text
        try:
            lower, upper = float(lower), float(upper)
        except (TypeError, ValueError):
            continue
        if lower > upper:
            raise RrArmError(
                f"arm.model: joint {joint_name!r} of {shown_text(name)} has its lower limit "
                f"{lower:g} above its upper limit {upper:g}"
            )


@dataclasses.dataclass(frozen=True)
class ModelWarning:
    """One of Drake's messages about a model, in one line.

    Attributes:
        text: what Drake says, its build paths cut (drake_message).
        line: the line it cites, or None.
        place: where that line is, when not in the model's own file: " of
            its xacro expansion", " of FILE" (a file it includes); "".
    """

    text: str
    line: int | None = None
    place: str = ""

    @property
    def in_model(self):
        """Whether ``line`` is a line of the model's own text (its file's or its expansion's)."""
        return self.line is not None and self.place in ("", _EXPANSION)

    def __str__(self):
        if self.line is None:
            return self.text
        return f"{_lines([self.line])}{self.place}: {self.text}"


# Where Drake says its message is: "/arm.urdf:25: warning: …", "<literal-string>.urdf:25:
# error: …" for a model given as text.
_DRAKE_PLACE = re.compile(r"(?P<file>.+?):(?P<line>\d+): (?:warning|error): ")
# A path of Drake's own build ("bazel-out/k8-opt/bin/external/drake+/…/unit_inertia.h"),
# all but its file's name.
_BUILD_PATH = re.compile(r"\S*(?:bazel-out|_virtual_includes|external/drake)\S*/")
# Where a line of a xacro file's expansion is, for messages.
_EXPANSION = " of its xacro expansion"
# How many line numbers a grouped warning lists.
_LISTED_LINES = 8


def drake_message(text, *, source=None):
    """One of Drake's messages about ``source`` (a ModelSource, or None) as a ModelWarning.

    Drake says why on the lines after the first (an inertia's "do not
    satisfy the triangle inequality"), between the rows of a matrix, which
    are left out. A line of the text Drake parsed is the same line of the
    model's file (plant_source and drawing_source keep every line where it
    is), or of its xacro expansion.
    """
    first, *rest = text.strip().splitlines() or [""]
    kept = [first, *(part for part in rest if not part.strip().startswith("["))]
    line = _BUILD_PATH.sub("", " ".join(" ".join(kept).split()))
    match = _DRAKE_PLACE.match(line)
    if match is None:
        return ModelWarning(line)
    file, number, what = match["file"], int(match["line"]), line[match.end() :]
    if source is not None and _is_model_text(file, source):
        return ModelWarning(what, number, _EXPANSION if source.expanded else "")
    return ModelWarning(what, number, f" of {shown_text(_drake_path(file))}")


def _drake_path(file):
    # Drake writes an SDF file's absolute path with two or three slashes.
    return "/" + file.lstrip("/") if file.startswith("/") else file


def _is_model_text(file, source):
    if file.startswith("<"):
        return True
    own = source.filename or source.origin
    return own is not None and os.path.realpath(_drake_path(file)) == os.path.realpath(own)


def _lines(numbers):
    """ "line 25", or "lines 25, 31 and 40" (the first _LISTED_LINES, then how many more)."""
    numbers = sorted(set(numbers))
    if len(numbers) == 1:
        return f"line {numbers[0]}"
    listed = [str(number) for number in numbers[:_LISTED_LINES]]
    if len(numbers) > _LISTED_LINES:
        return f"lines {', '.join(listed)} and {len(numbers) - _LISTED_LINES} more"
    return f"lines {', '.join(listed[:-1])} and {listed[-1]}"


class DrakeWarnings(logging.Handler):
    """Drake's warnings while a model is parsed, kept instead of printed.

    Use as a context manager; ``messages`` holds each warning as a
    ModelWarning (drake_message).

    Args:
        source: the ModelSource Drake parses, whose lines the warnings cite.
    """

    def __init__(self, source=None):
        super().__init__(level=logging.WARNING)
        self.source = source
        self.messages = []

    def emit(self, record):
        self.messages.append(drake_message(record.getMessage(), source=self.source))

    def __enter__(self):
        logger = logging.getLogger("drake")
        self._saved = logger.level, logger.propagate
        logger.setLevel(logging.WARNING)
        logger.propagate = False
        logger.addHandler(self)
        return self

    def __exit__(self, *exc):
        logger = logging.getLogger("drake")
        logger.removeHandler(self)
        logger.setLevel(self._saved[0])
        logger.propagate = self._saved[1]
        return False


_shown_warnings = set()


def show_model_warnings(messages, *, name):
    """Prints each of Drake's warnings about a model once per process, in one line.

    ``messages`` are ModelWarnings. One that Drake gives at several lines
    (a friction attribute on every joint) is one line that lists them;
    printed once, it is not printed again for the model, from whichever of
    its plants (kinematic, dynamic, drawn) it comes.
    """
    grouped = {}
    for message in messages:
        grouped.setdefault((message.text, message.place), []).append(message.line)
    for (text, place), lines in grouped.items():
        if (name, text) in _shown_warnings:
            continue
        _shown_warnings.add((name, text))
        numbers = [line for line in lines if line is not None]
        where = f"{_lines(numbers)}{place}: " if numbers else ""
        print(f"warning: arm.model: {shown_text(name)}: {where}{text}", file=sys.stderr)


# ---------------------------------------------------------------------------
# Packages.


def rr_arm_package_xml():
    """The package.xml of the package ``rr_arm``: the Python package's folder.

    So package://rr_arm/models/... names the shipped models.
    """
    return str(resources.files("rr_arm") / "package.xml")


def check_packages(packages):
    """Raises unless every ``arm.packages`` entry has a name and names an existing folder."""
    for name, folder in packages.items():
        if not name or "/" in name:
            raise RrArmError(
                f"arm.packages: {shown(name)} cannot name a package; a package's name is not "
                f"empty and holds no '/'"
            )
        if not Path(folder).is_dir():
            raise RrArmError(
                f"arm.packages.{name}: must be a folder holding the package, "
                f"got {shown_text(folder)}"
            )


@functools.cache
def remote_packages():
    """The packages only Drake's downloader has, by name: the URL it would fetch first, or "".

    Drake's default PackageMap holds its own package, ``drake``, and these;
    Drake ships each one's download parameters as a JSON file.
    """
    urls = {}
    for name in sorted(set(PackageMap().GetPackageNames()) - {"drake"}):
        try:
            parameters = FindResourceOrThrow(f"drake/multibody/parsing/{name}.json")
            urls[name] = json.loads(Path(parameters).read_text())["urls"][0]
        except (RuntimeError, OSError, ValueError, KeyError, IndexError):
            urls[name] = ""
    return urls


def download_refusal(package, *, name, field_name="arm.model"):
    """The one-line RrArmError for a model that names a package only Drake's downloader has."""
    url = remote_packages()[package]
    return RrArmError(
        f"{field_name}: {shown_text(name)} names the package {package!r}, which Drake would "
        f"download{f' from {url}' if url else ''}; rr_arm downloads nothing: put the package "
        f"on this machine and name its folder in arm.packages"
    )


def make_package_map(packages=(), model_file=None):
    """The PackageMap that resolves an arm's package:// URLs (see the module docstring).

    It holds no package that Drake would download.

    Args:
        packages: (name, folder) pairs, the scenario's arm.packages.
        model_file: the model's file, whose folder and those above it are
            searched for package.xml files; None for none.

    Raises:
        RrArmError: a package.xml found is not a regular file of at most
            MAX_MANIFEST_BYTES, or Drake cannot read it.
    """
    package_map = PackageMap()
    for name in remote_packages():
        package_map.Remove(name)
    package_map.AddPackageXml(rr_arm_package_xml())
    if os.environ.get("ROS_PACKAGE_PATH"):
        package_map.AddMap(_ros_packages())
    if model_file is not None:
        for folder in Path(model_file).resolve().parents:
            manifest = folder / "package.xml"
            if os.path.lexists(manifest):
                _add_package_xml(package_map, manifest, field_name="arm.model")
    for name, folder in packages:
        if package_map.Contains(name):
            package_map.Remove(name)
        package_map.Add(name, str(Path(folder).resolve()))
    return package_map


def use_package_map(target, package_map):
    """Makes the PackageMap ``target`` (a Parser's) hold exactly ``package_map``'s packages.

    A Parser's own map holds the packages Drake would download.
    """
    for name in target.GetPackageNames():
        target.Remove(name)
    target.AddMap(package_map)


def _ros_packages():
    """The packages under ROS_PACKAGE_PATH's folders (those that do not exist are skipped).

    Raises:
        RrArmError: a package.xml there is not a regular file of at most
            MAX_MANIFEST_BYTES, does not parse or names no package.
    """
    package_map = PackageMap.MakeEmpty()
    manifests, _ = _ros_manifests(os.environ["ROS_PACKAGE_PATH"])
    for manifest in manifests:
        _add_package_xml(package_map, manifest, field_name="ROS_PACKAGE_PATH")
    return package_map


# Folders that hold no packages, only the system's view of itself.
_PSEUDO_FOLDERS = ("/proc", "/sys", "/dev")


@functools.lru_cache(maxsize=4)
def _ros_manifests(ros_package_path):
    """The package.xml files under ROS_PACKAGE_PATH's folders, searched once per value.

    Each entry is searched depth first, in the order of names, at most
    MAX_PACKAGE_SEARCH_DEPTH folders deep; a folder holding a package.xml
    is a package, and holds no other. Folders seen before (through a link),
    /proc, /sys and /dev, and folders that cannot be read are skipped; the
    search stops after MAX_PACKAGE_SEARCH_ENTRIES entries in all.

    Returns:
        (manifests, skipped): the package.xml paths, and what the bounds
        left out ("" for nothing), for a message about a package not found.
    """
    manifests, seen, entries, deeper = [], set(), 0, None
    folders = [(Path(entry), 0) for entry in reversed(ros_package_path.split(os.pathsep)) if entry]
    while folders:
        folder, depth = folders.pop()
        real = os.path.realpath(folder)
        if real in seen or _within(real, _PSEUDO_FOLDERS):
            continue
        seen.add(real)
        children = []
        try:
            with os.scandir(folder) as iterator:
                for child in iterator:
                    entries += 1
                    if entries > MAX_PACKAGE_SEARCH_ENTRIES:
                        skipped = (
                            f"the search of ROS_PACKAGE_PATH stopped after "
                            f"{MAX_PACKAGE_SEARCH_ENTRIES:,} entries, in {shown_text(folder)}"
                        )
                        return tuple(manifests), skipped
                    children.append(child)
        except OSError:
            continue
        if any(child.name == "package.xml" for child in children):
            manifests.append(folder / "package.xml")
            continue
        subfolders = sorted((child for child in children if _is_folder(child)), key=_name)
        if subfolders and depth == MAX_PACKAGE_SEARCH_DEPTH:
            deeper = deeper or folder
            continue
        folders.extend((Path(child.path), depth + 1) for child in reversed(subfolders))
    skipped = ""
    if deeper is not None:
        skipped = (
            f"the search of ROS_PACKAGE_PATH goes {MAX_PACKAGE_SEARCH_DEPTH} folders deep, "
            f"not below {shown_text(deeper)}"
        )
    return tuple(manifests), skipped


def _is_folder(entry):
    try:
        return entry.is_dir()
    except OSError:
        return False


def _name(entry):
    return entry.name


def _search_note():
    """What the bounded search of ROS_PACKAGE_PATH left out, as "; …", or ""."""
    value = os.environ.get("ROS_PACKAGE_PATH")
    skipped = _ros_manifests(value)[1] if value else ""
    return f"; {skipped}" if skipped else ""


def _add_package_xml(package_map, manifest, *, field_name):
    """Adds the package of a package.xml, the first of its name kept; one line if it is bad."""
    read_bounded(
        manifest, bound=MAX_MANIFEST_BYTES, field_name=field_name, what="the package manifest"
    )
    try:
        name = PackageMap.MakeEmpty()
        name.AddPackageXml(str(manifest))
    except RuntimeError as e:
        raise RrArmError(
            f"{field_name}: {shown_text(manifest)} is not a package.xml Drake can read: "
            f"{str(e).strip().splitlines()[0]}"
        ) from None
    (package,) = name.GetPackageNames()
    if not package_map.Contains(package):
        package_map.AddMap(name)


def resolve_url(package_map, url, *, field_name="arm.model"):
    """The file a package:// (or model://) URL names.

    Raises:
        RrArmError: the package is unknown, or only Drake's downloader has it.
    """
    package = url.split("://", 1)[-1].split("/", 1)[0]
    if not package_map.Contains(package) and package in remote_packages():
        raise download_refusal(package, name=url, field_name=field_name)
    try:
        return package_map.ResolveUrl(url)
    except RuntimeError as e:
        error = model_error(e, name=url, field_name=field_name, doing="cannot be found")
        raise RrArmError(f"{error}{_search_note()}") from None


def model_error(error, *, name, field_name="arm.model", doing="does not parse", source=None):
    """A one-line RrArmError for Drake's error about a model: its whole cause (drake_message).

    ``source`` is the ModelSource Drake parsed, whose lines the error cites.
    """
    text = str(error).strip() or type(error).__name__
    return RrArmError(
        f"{field_name}: {shown_text(name)} {doing}: {drake_message(text, source=source)}"
    )


# ---------------------------------------------------------------------------
# xacro, expanded in a child process when trusted.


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


_expansions = {}
_expansions_lock = threading.Lock()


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
    with _expansions_lock:
        kept = _expansions.get(key)
    if kept is not None and _fingerprint(kept.reads, kept.listed) == kept.fingerprint:
        return kept.text, kept.found
    header, text = _run_xacro_child(path, name=name, packages=packages)
    reads, listed = tuple(header.get("reads", ())), tuple(header.get("listed", ()))
    found = tuple(header.get("found", ()))
    expansion = _Expansion(text, found, reads, listed, _fingerprint(reads, listed))
    with _expansions_lock:
        _expansions[key] = expansion
        while len(_expansions) > 16:
            _expansions.pop(next(iter(_expansions)))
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
            f"name its folder in arm.packages{_search_note()}"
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


def declared_efforts(source):
    """The effort limit (N·m or N) each joint of a URDF or SDF declares, by joint name.

    Drake gives an actuator the limit of a URDF <transmission>; a file
    without transmissions still declares its joints' efforts, which these
    are. Positive finite values only; {} for a model whose XML does not parse.
    """

    text = model_text(source)
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError:
        return {}
    efforts = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        value = limit.get("effort") if limit is not None else None
        if value is None:
            # SDF: <joint><axis><limit><effort>.
            effort = joint.find("axis/limit/effort")
            value = effort.text if effort is not None else None
        try:
            value = float(value)
        except (TypeError, ValueError):
            continue
        if 0.0 < value < float("inf"):
            efforts[joint.get("name")] = value
    return efforts


# ---------------------------------------------------------------------------
# What Drake parses: the model's text, each of its lines where it is in the file.


def _line_tree(text, *, name):
    """The XML's root element, and each element's (first, last) line in ``text``.

    The names are read as written, a namespace's prefix in them
    (``drake:…``), so that the text written back (_written) is read by
    Drake as the model's own.

    Raises:
        RrArmError: the text does not parse.
    """
    builder = ElementTree.TreeBuilder()
    parser = expat.ParserCreate()
    parser.buffer_text = True
    lines = {}

    def start(tag, attributes):
        lines[builder.start(tag, attributes)] = parser.CurrentLineNumber

    def end(tag):
        element = builder.end(tag)
        lines[element] = (lines[element], parser.CurrentLineNumber)

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = builder.data
    try:
        parser.Parse(text, True)
    except expat.ExpatError as e:
        raise RrArmError(f"arm.model: {shown_text(name)} does not parse: {e}") from None
    return builder.close(), lines


def _written(root, lines):
    """``root`` as XML text in which every element of the model starts on its line of the model.

    ElementTree writes no comment, no XML declaration and an element's
    attributes on one line, and an element removed takes its lines with it:
    newlines put back before an element make up for them (the whitespace
    between elements means nothing to URDF or SDF). So a line that Drake
    cites in the text is the line of the model's file.
    """
    parents = {child: parent for parent in root.iter() for child in parent}
    _, written = _line_tree(ElementTree.tostring(root, encoding="unicode"), name="")
    lead, shift = 0, 0
    for element, (start, _) in zip(root.iter(), written.values(), strict=True):
        missing = lines[element][0] - (start + shift) if element in lines else 0
        if missing <= 0:
            continue
        shift += missing
        parent = parents.get(element)
        if parent is None:
            lead = missing
        elif parent[0] is element:
            parent.text = (parent.text or "") + "\n" * missing
        else:
            before = parent[list(parent).index(element) - 1]
            before.tail = (before.tail or "") + "\n" * missing
    return "\n" * lead + ElementTree.tostring(root, encoding="unicode")


def element_at(source, line, tag):
    """The name of the innermost ``tag`` element of the model's text holding ``line``, or None."""
    root, lines = _line_tree(model_text(source), name=source.name)
    name = None
    for element in root.iter(tag):
        first, last = lines[element]
        if first <= line <= last:
            name = element.get("name")
    return name


def _without_massless_inertias(root):
    """Gives every link of mass 0 no inertia either; whether one had some.

    Drake takes a link of mass 0 with an inertia for 1 kg, with a warning
    (pybullet's iiwa base and Panda flange are such links); of mass 0 it has
    none to turn.
    """
    changed = False
    for link in root.iter("link"):
        mass, inertia = link.find("inertial/mass"), link.find("inertial/inertia")
        if mass is None or inertia is None:
            continue
        # URDF: <mass value="…"/> and <inertia ixx="…" …/>; SDF: <mass>…</mass> and <ixx>…</ixx>.
        if not _is_zero(mass.get("value", mass.text)):
            continue
        for moment in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            if inertia.get(moment) is not None and not _is_zero(inertia.get(moment)):
                inertia.set(moment, "0")
                changed = True
        for moment in inertia:
            if not _is_zero(moment.text):
                moment.text = "0"
                changed = True
    return changed


def _is_zero(value):
    try:
        return float(value) == 0.0
    except (TypeError, ValueError):
        return False


def _without_mimics(root):
    """Removes every joint's ``<mimic>``; whether there was one.

    Drake makes a mimic a coupler constraint, and a joint with one cannot be
    locked; rr_arm locks both joints of every mimic (check_mimics, from the
    file's own XML), so the coupling has nothing left to couple.
    """
    removed = False
    for parent in [*root.iter("joint"), *root.iter("axis")]:
        for mimic in parent.findall("mimic"):
            parent.remove(mimic)
            removed = True
    return removed


def _without_transmissions(root):
    """Removes a URDF's <transmission> elements; whether it had any.

    A plant for kinematics or a drawing has no actuators, and Drake refuses
    transmissions it cannot make actuators of (two named alike, as in
    pybullet's xArm 6).
    """
    transmissions = root.findall("transmission")
    for transmission in transmissions:
        root.remove(transmission)
    return bool(transmissions)


def _absolute_meshes(root, folder):
    """Names each mesh of a relative path by its file:// URI in ``folder``, as its file does."""
    for mesh in root.iter("mesh"):
        uri = mesh.find("uri")
        name = (uri.text or "").strip() if uri is not None else mesh.get("filename", "")
        if not name or "://" in name or Path(name).is_absolute():
            continue
        url = (Path(folder) / name).absolute().as_uri()
        if uri is not None:
            uri.text = url
        else:
            mesh.set("filename", url)


def _edited(source, root, lines):
    """The ModelSource of an edited model root: its text (_written), parsed as text."""
    text = _written(root, lines)
    return dataclasses.replace(
        source,
        filename=None,
        text=text,
        digest=hashlib.sha1(text.encode()).hexdigest(),
        text_format="sdf" if root.tag == "sdf" else "urdf",
    )


def _model_folder(source):
    return Path(source.origin).parent if source.origin else Path.cwd()


_plant_sources = {}


def plant_source(source, *, actuators=True):
    """The ModelSource that Drake parses into a plant: the model, but for what no plant uses.

    A link of mass 0 has no inertia (_without_massless_inertias), a joint no
    ``<mimic>`` (_without_mimics: rr_arm locks both of its joints); without
    ``actuators`` (a plant for kinematics or a drawing) the model has no
    <transmission>. ``source`` itself when neither changes it; otherwise its
    text, each element on its line of the model's file (_written) and each
    relative mesh path made absolute, so that Drake reads it as the file.
    Kept per process by content and place.

    Raises:
        RrArmError: the model's text does not parse.
    """
    key = (source.digest, source.origin, source.text is None, actuators)
    kept = _plant_sources.get(key)
    if kept is not None:
        return kept
    root, lines = _line_tree(model_text(source), name=source.name)
    changed = _without_massless_inertias(root)
    changed |= _without_mimics(root)
    if not actuators:
        changed |= _without_transmissions(root)
    if changed:
        _absolute_meshes(root, _model_folder(source))
    result = _edited(source, root, lines) if changed else source
    if len(_plant_sources) >= 32:
        _plant_sources.pop(next(iter(_plant_sources)))
    _plant_sources[key] = result
    return result


def duplicate_actuator(source):
    """A URDF actuator name that two transmissions of the model give, and their lines; or None.

    Drake refuses such a model's actuators (pybullet's xArm 6 names two
    ``motor3``), without saying where.

    Returns:
        (name, first line, second line), or None.
    """
    root, lines = _line_tree(model_text(source), name=source.name)
    seen = {}
    for actuator in root.findall("transmission/actuator"):
        name = actuator.get("name")
        if name in seen:
            return name, seen[name], lines[actuator][0]
        seen[name] = lines[actuator][0]
    return None


# ---------------------------------------------------------------------------
# Drawings: visual geometry, every mesh one that Drake draws, read only where the model may.

# Mesh formats Drake's SceneGraph and visualizers take as they are.
DRAWN_MESH_SUFFIXES = (".obj", ".gltf", ".glb", ".vtk")
# The side of the box that stands in for a mesh that cannot be converted (m).
STAND_IN_BOX = 0.05
_drawings = {}
_converted_folder = None


def drawing_source(source):
    """The ModelSource to draw: its visual geometry only, every mesh one Drake draws.

    The plant's model without actuators (plant_source), each element on
    its line of the model's file. Collision geometry is dropped (a drawing
    never needs it, and Drake's SceneGraph refuses some meshes as collision
    shapes), and a material defined again with another colour is renamed
    (_materials_named_once). A visual mesh in another format (STL, DAE) is
    converted to OBJ with trimesh (the extra ``rr_arm[models]``) into a
    folder of this process's; without trimesh it is drawn as a box of
    STAND_IN_BOX, with a one-line warning; an OBJ whose parts Meshcat's page
    would not draw is copied there so that it does (_obj_meshcat_draws). Every mesh,
    of the model and of the files it includes, and every file Drake's
    Meshcat reads beside one (check_mesh) must lie where the model may read
    (files_of). Made once per model content and place; the meshes are
    checked again each time, as Drake reads them again.

    Raises:
        RrArmError: the model's XML does not parse, or a mesh it names
            cannot be found or read, or it or a file beside it lies outside
            the model's folders and packages, is not a regular file or is
            larger than MAX_MESH_BYTES.
    """

    files = files_of(source)
    # Relative and package paths resolve from where the model is.
    key = (source.digest, source.origin, source.packages, source.found_packages, files)
    if key in _drawings:
        result, checked = _drawings[key]
        for filename in checked:
            check_mesh(filename, roots=files.roots, source=source)
        return result
    checked = []
    root, lines = _line_tree(model_text(source), name=source.name)
    _without_massless_inertias(root)
    _without_mimics(root)
    _without_transmissions(root)
    _materials_named_once(root, lines)
    package_map = source.package_map()
    folder = _model_folder(source)
    stand_ins = []
    for parent in root.iter():
        for collision in parent.findall("collision"):
            parent.remove(collision)
    for mesh in root.iter("mesh"):
        uri = mesh.find("uri")
        name = uri.text.strip() if uri is not None else mesh.get("filename", "")
        filename = _mesh_file(name, package_map=package_map, folder=folder, source=source)
        check_mesh(filename, roots=files.roots, source=source)
        checked.append(filename)
        if Path(filename).stat().st_size == 0:
            raise RrArmError(
                f"arm.model: {shown_text(source.name)} names an empty mesh file: {shown_text(name)}"
            )
        if Path(filename).suffix.lower() not in DRAWN_MESH_SUFFIXES:
            converted = _converted(filename, source=source)
            if converted is None:
                stand_ins.append(name)
                _make_box(mesh, uri)
                continue
            filename = converted
        elif Path(filename).suffix.lower() == ".obj":
            filename = _obj_meshcat_draws(filename)
        # A model given as text names its files by absolute file:// URIs.
        url = Path(filename).resolve().as_uri()
        if uri is not None:
            uri.text = url
        else:
            mesh.set("filename", url)
    for file, name in files.included_meshes:
        # An included file is drawn as it is, its collision geometry too;
        # a mesh file that is not there is Drake's to report.
        if name.startswith(("package://", "model://")):
            filename = resolve_url(package_map, name)
        else:
            filename = Path(file).parent / name.removeprefix("file://")
        if os.path.lexists(filename):
            check_mesh(filename, roots=files.roots, source=source)
            checked.append(filename)
    if stand_ins:
        print(
            f"warning: {len(stand_ins)} meshes of {shown_text(source.name)} are drawn as boxes "
            f"(e.g. {shown_text(stand_ins[0])}); pip install 'rr_arm[models]' to draw them",
            file=sys.stderr,
        )
    result = _edited(source, root, lines)
    _drawings[key] = (result, tuple(checked))
    return result


def _materials_named_once(root, lines):
    """Renames, in place, each URDF material that the model defines again another way.

    Drake refuses a material name defined twice with different colours or
    textures (the Kinova's carbon_fiber); renamed after its line, each
    visual is drawn as it says. A material that only names one is the
    first definition of that name.
    """
    first, names = {}, {}
    for material in root.iter("material") if root.tag == "robot" else ():
        name = material.get("name")
        color, texture = material.find("color"), material.find("texture")
        if name is None or (color is None and texture is None):
            continue
        try:
            rgba = tuple(float(value) for value in (color.get("rgba") or "").split())
        except (AttributeError, ValueError):
            rgba = color.get("rgba") if color is not None else None
        definition = (rgba, texture.get("filename") if texture is not None else None)
        first.setdefault(name, definition)
        if definition != first[name]:
            renamed = names.setdefault((name, definition), f"{name}_{lines[material][0]}")
            material.set("name", renamed)


def _mesh_file(name, *, package_map, folder, source):
    """The file a mesh's filename or URI names."""
    if name.startswith(("package://", "model://")):
        return resolve_url(package_map, name)
    if name.startswith("file://"):
        name = name[len("file://") :]
    path = Path(name) if Path(name).is_absolute() else folder / name
    if not os.path.lexists(path):
        raise RrArmError(
            f"arm.model: {shown_text(source.name)} names a mesh that is not there: "
            f"{shown_text(name)}"
        )
    return str(path)


def check_mesh(filename, *, roots, source):
    """Raises unless a mesh, and every file Drake reads beside it, may be read.

    Each must lie in ``roots`` (files_of) and be a regular file of
    at most MAX_MESH_BYTES. Beside an OBJ, Drake's Meshcat reads the
    material library of its first ``mtllib`` (and Drake's OBJ reader every
    ``mtllib``'s) and each ``map_…`` texture in it, relative to the OBJ's
    folder; beside a glTF, every ``uri`` of its ``images`` and ``buffers``
    that is not a ``data:`` URI, relative to the glTF's folder. Files
    beside a mesh that are not there are no concern: Drake goes on without.

    Raises:
        RrArmError: naming the mesh or the file beside it, and what is wrong.
    """
    _check_drawn_file(filename, roots=roots, source=source, named="names the mesh")
    suffix = Path(filename).suffix.lower()
    if suffix not in (".obj", ".gltf"):
        return
    content = read_bounded(
        filename, bound=MAX_MESH_BYTES, field_name="arm.model", what="the mesh file"
    )
    mesh = f"names the mesh {shown_text(filename)}"
    side = _obj_side_files(content) if suffix == ".obj" else _gltf_side_files(content)
    # Drake reads them from the mesh's folder as it is named, or as it resolves.
    for folder in dict.fromkeys([Path(filename).parent, Path(os.path.realpath(filename)).parent]):
        for name, reads in side:
            path = folder / name
            if not os.path.lexists(path):
                continue
            _check_drawn_file(path, roots=roots, source=source, named=f"{mesh}, which names")
            if not reads:
                continue
            library = read_bounded(
                path, bound=MAX_MESH_BYTES, field_name="arm.model", what="the material library"
            )
            for texture in _mtl_textures(library):
                if os.path.lexists(folder / texture):
                    _check_drawn_file(
                        folder / texture,
                        roots=roots,
                        source=source,
                        named=f"{mesh}, whose material library {shown_text(name)} names",
                    )


def _check_drawn_file(path, *, roots, source, named):
    """Raises unless ``path`` lies in ``roots`` and is a regular file within MAX_MESH_BYTES.

    ``named`` says how the model names it, for the message ("names the mesh").
    """
    where = f"arm.model: {shown_text(source.name)} {named} {shown_text(os.path.abspath(path))}"
    if os.path.realpath(path) != os.path.abspath(path):
        where += f" (a link to {shown_text(os.path.realpath(path))})"
    if not _within(path, roots):
        raise RrArmError(f"{where}, {_CONFINED}")
    try:
        status = os.stat(path)
    except OSError as e:
        raise RrArmError(f"{where}, which cannot be read ({e.strerror})") from None
    if not stat.S_ISREG(status.st_mode):
        raise RrArmError(f"{where}, which is not a regular file (a device, a pipe or a folder)")
    if status.st_size > MAX_MESH_BYTES:
        raise RrArmError(
            f"{where}, which is larger than {MAX_MESH_BYTES:,} bytes, the most rr_arm reads"
        )


# Drake's Meshcat takes the first word after the first "mtllib " of an OBJ,
# and each map_ line's last word of that library (meshcat.cc); its OBJ
# reader takes every word of every mtllib statement.
_MTLLIB_STATEMENT = re.compile(rb"^[ \t]*mtllib[ \t]+([^\r\n]*)", re.MULTILINE)
_MTL_MAP = re.compile(rb"map_[^\r\n]+\s(\S+)\s*(?:\Z|\r|\n)")


def _obj_side_files(content):
    """The material libraries an OBJ names, as (name, whether its textures are read)."""
    names = {}
    first = content.find(b"mtllib ")
    if first >= 0:
        start = first + len(b"mtllib ")
        # Drake's window: as many bytes as the offset of the next newline.
        newline = content.find(b"\n", start)
        window = content[start:] if newline < 0 else content[start : start + newline]
        word = re.search(rb"\S+", window)
        if word is not None:
            names[word.group()] = True
    for statement in _MTLLIB_STATEMENT.findall(content):
        for word in statement.split():
            names.setdefault(word, False)
    return [(os.fsdecode(name), reads) for name, reads in names.items()]


def _mtl_textures(library):
    return [os.fsdecode(match) for match in _MTL_MAP.findall(library)]


def _gltf_side_files(content):
    """The files a glTF names (images and buffers that are not data: URIs), as (name, False)."""
    try:
        gltf = json.loads(content)
    except ValueError:
        return []
    names = []
    for array in ("images", "buffers"):
        items = gltf.get(array) if isinstance(gltf, dict) else None
        for item in items if isinstance(items, list) else ():
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                names.append((uri, False))
    return names


def _converted(filename, *, source):
    """An OBJ copy of a mesh file, made with trimesh; None without trimesh.

    trimesh reads the mesh's bytes only: no file beside it (a DAE's
    textures), which it would read from anywhere.
    """
    try:
        import trimesh
    except ImportError:
        return None
    content = read_bounded(
        filename, bound=MAX_MESH_BYTES, field_name="arm.model", what="the mesh file"
    )
    key = hashlib.sha1(content).hexdigest()
    target = _converted_in() / f"{key}.obj"
    if not target.exists():
        try:
            with warnings.catch_warnings():
                # pycollada sets array shapes, which NumPy 2.5 deprecates:
                # its warning is no news to a user.
                warnings.simplefilter("ignore", DeprecationWarning)
                mesh = trimesh.load(
                    io.BytesIO(content), file_type=Path(filename).suffix[1:].lower(), force="mesh"
                )
        except Exception as e:
            raise RrArmError(
                f"arm.model: {shown_text(source.name)} has a mesh trimesh cannot read: "
                f"{shown_text(filename)} ({type(e).__name__})"
            ) from None
        if len(getattr(mesh, "faces", ())) == 0:
            raise RrArmError(
                f"arm.model: {shown_text(source.name)} has a mesh with no faces to draw: "
                f"{shown_text(filename)}"
            )
        # Its material library named for it: another mesh's is another file.
        mesh.export(target, mtl_name=f"{key}.mtl")
    return str(target)


_FACE = re.compile(rb"^([ \t]*f[ \t]+)([^\r\n]*)", re.MULTILINE)
_TEXTURE_COORDINATES = re.compile(rb"^[ \t]*vt[ \t]", re.MULTILINE)


def _obj_meshcat_draws(filename):
    """An OBJ that Meshcat's page draws whole: ``filename``, or a copy in this process's folder.

    The page merges an OBJ's parts into one geometry, and draws none of it
    when some parts have texture coordinates and others not (three.js's
    mergeGeometries refuses them): pybullet's Panda forearm, wrist and hand
    are such files. The copy gives each face without texture coordinates the
    coordinate (0, 0), one of its own, and names its material library by a
    copy of it whose textures are named by their paths, so that it is drawn
    in its colours and textures still.
    """
    content = read_bounded(
        filename, bound=MAX_MESH_BYTES, field_name="arm.model", what="the mesh file"
    )
    faces = [match.group(2).split() for match in _FACE.finditer(content)]
    mixed = _TEXTURE_COORDINATES.search(content) and any(
        not _has_texture_coordinate(vertex) for face in faces for vertex in face
    )
    if not mixed:
        return filename
    folder = Path(filename).parent
    libraries = _obj_side_files(content)
    library = folder / libraries[0][0] if libraries and libraries[0][1] else None
    library_text = b""
    if library is not None and library.is_file():
        library_text = read_bounded(
            library, bound=MAX_MESH_BYTES, field_name="arm.model", what="the material library"
        )
    key = hashlib.sha1(content + b"\0" + library_text + os.fsencode(folder)).hexdigest()
    target = _converted_in() / f"{key}.obj"
    if not target.exists():
        if library_text:
            (target.parent / f"{key}.mtl").write_bytes(_textures_by_path(library_text, folder))
        body = _FACE.sub(lambda match: match.group(1) + _with_coordinates(match.group(2)), content)
        mtllib = f"mtllib {key}.mtl\n".encode() if library_text else b""
        # The coordinate of its own comes first: the file's own move up by one.
        body = re.sub(rb"^[ \t]*mtllib[^\r\n]*", b"", body, flags=re.MULTILINE)
        target.write_bytes(mtllib + b"vt 0 0\n" + body)
    return str(target)


def _has_texture_coordinate(vertex):
    parts = vertex.split(b"/")
    return len(parts) > 1 and parts[1] != b""


def _with_coordinates(face):
    """A face's vertices, each with a texture coordinate: its own one up, or the first."""
    vertices = []
    for vertex in face.split():
        position, *rest = vertex.split(b"/")
        coordinate = rest[0] if rest else b""
        if not coordinate:
            coordinate = b"1"
        elif not coordinate.startswith(b"-"):
            coordinate = str(int(coordinate) + 1).encode()
        vertices.append(b"/".join([position, coordinate, *rest[1:]]))
    return b" ".join(vertices)


def _textures_by_path(library, folder):
    """A material library's text with each map_ file named by its path in ``folder``."""

    def by_path(match):
        start, end = match.start(1) - match.start(), match.end(1) - match.start()
        path = os.fsencode(folder / os.fsdecode(match.group(1)))
        return match.group(0)[:start] + path + match.group(0)[end:]

    return _MTL_MAP.sub(by_path, library)


def _converted_in():
    """This process's folder of converted meshes, made once and removed at exit."""
    global _converted_folder
    if _converted_folder is None:
        _converted_folder = Path(tempfile.mkdtemp(prefix="rr_arm_meshes_"))
        atexit.register(shutil.rmtree, _converted_folder, ignore_errors=True)
    return _converted_folder


def _make_box(mesh, uri):
    """Turns a mesh element into a box of STAND_IN_BOX, in place."""
    size = " ".join([f"{STAND_IN_BOX:g}"] * 3)
    mesh.clear()
    if uri is not None:
        # SDF: <geometry><box><size>…</size></box></geometry>.
        mesh.tag = "box"
        mesh.text = None
        ElementTree.SubElement(mesh, "size").text = size
    else:
        mesh.tag = "box"
        mesh.set("size", size)
