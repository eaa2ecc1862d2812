"""What a model is made of beyond its own file, and where it may read.

``files_of`` reads a model and, for an SDF model, every file its
``<include>``s name, depth first (checked for cycles and bounded in depth and
number before Drake parses them, as Drake would recurse until its stack
overflows), and gives its ``ModelFiles``: the files it includes, the meshes
they name, its ``<mimic>`` couplings, and the folders it may read in (its
own, its package's and those of the packages it names). ``files_read`` lists
every file that walk reads.
"""

import dataclasses
import os
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from rr_arm.caches import Cache
from rr_arm.errors import RrArmError
from rr_arm.limits import (
    MAX_INCLUDE_DEPTH,
    MAX_INCLUDES,
    MAX_MANIFEST_BYTES,
    MAX_MODEL_BYTES,
    shown,
    shown_text,
)
from rr_arm.model_packages import resolve_url
from rr_arm.model_reading import (
    CONFINED,
    decoded_text,
    model_folders,
    model_text,
    read_bounded,
    within,
)


def _parsed(text, *, name):
    try:
        return ElementTree.fromstring(text)
    except ElementTree.ParseError as e:
        raise RrArmError(f"arm.model: {shown_text(name)} does not parse: {e}") from None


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
        reads: every file read beyond the model's own, resolved, in the
            order read: each of ``includes``, and each model.config that
            names one (files_read).
    """

    includes: tuple
    included_meshes: tuple
    roots: tuple
    mimics: tuple = ()
    reads: tuple = ()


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
_files_of = Cache("model_files", size=32)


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
    kept = _files_of.kept(key)
    if kept is not None and kept[0] == _stamps(kept[1].reads):
        return kept[1]
    files = _Includes(source).read()
    _files_of.keep(key, (_stamps(files.reads), files))
    return files


def files_read(source):
    """Every file Drake reads to parse a model, beyond the model's own file (files_of).

    Each file its SDF <include>s name, directly or through another, and
    each model.config that names one, resolved, in the order read. Meshes
    are not among them: only a drawing reads them (rr_arm.model_drawing);
    a xacro file's reads are in its expansion's text.

    Raises:
        RrArmError: as files_of.
    """
    return files_of(source).reads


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
        self.includes, self.meshes, self.mimics, self.reads = [], [], [], []
        for package in source.found_packages:
            self._name(package)

    def read(self):
        root = self._add(model_text(self.source), None)
        self._visit(root, self.source.origin, chain=())
        return ModelFiles(
            tuple(self.includes),
            tuple(self.meshes),
            tuple(self.roots),
            tuple(self.mimics),
            tuple(self.reads),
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
            self.reads.append(file)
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
            child = self._add(decoded_text(content, name=target), target)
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
        if not within(path, self.roots):
            raise RrArmError(
                f"arm.model: {shown_text(self.source.name)} includes "
                f"{shown_text(os.path.realpath(path))}, {CONFINED}"
            )
        if path.is_dir():
            return self._resolve(str(path / self._config_sdf(path)))
        return os.path.realpath(path)

    def _config_sdf(self, folder):
        """The SDF file a model folder's model.config names (model.sdf without one)."""
        config = folder / "model.config"
        if not config.exists():
            return "model.sdf"
        content = read_bounded(
            config, bound=MAX_MANIFEST_BYTES, field_name="arm.model", what="the model.config"
        )
        self.reads.append(os.path.realpath(config))
        return _sdf_named(content)


def _sdf_named(content):
    """The file a model.config's <sdf> names: model.sdf for none, or for one that does not parse."""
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
