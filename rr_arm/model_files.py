"""Model files as people have them: packages, xacro, and what Drake would download.

``package://NAME/...`` resolves through one Drake ``PackageMap`` per arm
(``make_package_map``): the shipped ``rr_arm`` package, the packages on
``ROS_PACKAGE_PATH``, every ``package.xml`` in the model's folder and the
folders above it, and the scenario's own ``arm.packages`` (which win).
A ``.xacro`` model is expanded with the ``xacro`` package (the optional
extra ``rr_arm[models]``), its ``$(find NAME)`` resolved through the same
map. A package Drake only knows how to download (``drake_models``) is
refused in one line that says so.
"""

import atexit
import dataclasses
import functools
import hashlib
import logging
import os
import shutil
import stat
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ElementTree
from importlib import resources
from pathlib import Path

from pydrake.multibody.parsing import PackageMap

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_MESH_BYTES, MAX_MODEL_BYTES, shown_text

# The model files rr_arm reads, by their extension.
MODEL_SUFFIXES = (".urdf", ".sdf", ".xacro")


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
    try:
        return content.decode("utf-8")
    except UnicodeDecodeError as e:
        raise RrArmError(
            f"arm.model: {shown_text(source.name)} is not UTF-8 text (byte {e.start} is "
            f"{content[e.start]:#x})"
        ) from None


def check_model_xml(source):
    """Raises for what Drake would abort on or rr_arm would get wrong, read from the XML.

    A file that is not UTF-8, a joint whose lower limit lies above its upper
    one (Drake aborts the process), and a mimic joint (a coupling rr_arm's
    kinematics do not model: the run would ignore it).

    Raises:
        RrArmError: naming arm.model, the joint and what is wrong.
    """

    # A model's content is checked once per process: AddArm parses it for
    # each plant (kinematic, dynamic, drawing, every sweep case's).
    if source.digest in _checked_models:
        return
    text = model_text(source)
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as e:
        raise RrArmError(f"arm.model: {shown_text(source.name)} does not parse: {e}") from None
    for joint in root.iter("joint"):
        name = joint.get("name")
        if joint.find("mimic") is not None or joint.find("axis/mimic") is not None:
            raise RrArmError(
                f"arm.model: joint {name!r} of {shown_text(source.name)} mimics another joint, "
                f"a coupling rr_arm's kinematics do not model; lock it (arm.locked_joints) or "
                f"remove the <mimic>"
            )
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
                f"arm.model: joint {name!r} of {shown_text(source.name)} has its lower limit "
                f"{lower:g} above its upper limit {upper:g}"
            )
    _checked_models.add(source.digest)


_checked_models = set()


class DrakeWarnings(logging.Handler):
    """Drake's warnings while a model is parsed, kept instead of printed.

    Use as a context manager; ``messages`` holds each warning in one line.
    """

    def __init__(self):
        super().__init__(level=logging.WARNING)
        self.messages = []

    def emit(self, record):
        # Drake says why on the lines after the first (an inertia's "do not
        # satisfy the triangle inequality"), between the rows of a matrix.
        first, *rest = record.getMessage().strip().splitlines()
        kept = [first, *(part for part in rest if not part.strip().startswith("["))]
        line = " ".join(" ".join(kept).split())
        # "file.urdf:25: warning: While parsing …" → "line 25: While parsing …".
        where, _, what = line.partition(": warning: ")
        if what and where.rsplit(":", 1)[-1].isdigit():
            line = f"line {where.rsplit(':', 1)[-1]}: {what}"
        self.messages.append(line)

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
    """Prints each of Drake's warnings about a model once per process, one line each."""

    for message in messages:
        if (name, message) not in _shown_warnings:
            _shown_warnings.add((name, message))
            print(f"warning: arm.model: {shown_text(name)}: {message}", file=sys.stderr)


def rr_arm_package_xml():
    """The package.xml of the package ``rr_arm``: the Python package's folder.

    So package://rr_arm/models/... names the shipped models.
    """
    return str(resources.files("rr_arm") / "package.xml")


def check_packages(packages):
    """Raises unless every ``arm.packages`` entry names an existing folder."""
    for name, folder in packages.items():
        if not Path(folder).is_dir():
            raise RrArmError(
                f"arm.packages.{name}: must be a folder holding the package, "
                f"got {shown_text(folder)}"
            )


def make_package_map(packages=(), model_file=None):
    """The PackageMap that resolves an arm's package:// URLs (see the module docstring).

    Args:
        packages: (name, folder) pairs, the scenario's arm.packages.
        model_file: the model's file, whose folder and those above it are
            searched for package.xml files; None for none.
    """
    package_map = PackageMap()
    package_map.AddPackageXml(rr_arm_package_xml())
    if os.environ.get("ROS_PACKAGE_PATH"):
        package_map.AddMap(_ros_packages())
    if model_file is not None:
        for folder in Path(model_file).resolve().parents:
            manifest = folder / "package.xml"
            if manifest.is_file():
                _add_package_xml(package_map, manifest, field_name="arm.model")
    for name, folder in packages:
        if package_map.Contains(name):
            package_map.Remove(name)
        package_map.Add(name, str(Path(folder).resolve()))
    return package_map


def _ros_packages():
    """The packages under ROS_PACKAGE_PATH's folders (those that do not exist are skipped).

    Raises:
        RrArmError: a package.xml there does not parse or names no package.
    """
    package_map = PackageMap.MakeEmpty()
    for manifest in _ros_manifests(os.environ["ROS_PACKAGE_PATH"]):
        _add_package_xml(package_map, manifest, field_name="ROS_PACKAGE_PATH")
    return package_map


@functools.lru_cache(maxsize=4)
def _ros_manifests(ros_package_path):
    """The package.xml files under ROS_PACKAGE_PATH's folders, searched once per value."""
    return tuple(
        manifest
        for entry in ros_package_path.split(os.pathsep)
        if entry and Path(entry).is_dir()
        for manifest in sorted(Path(entry).rglob("package.xml"))
    )


def _add_package_xml(package_map, manifest, *, field_name):
    """Adds the package of a package.xml, the first of its name kept; one line if it is bad."""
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


def _quietly(make):
    """``make()`` with Drake's info messages (a download starting, say) held back."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return make()
    finally:
        logger.setLevel(level)


def resolve_url(package_map, url, *, field_name="arm.model"):
    """The file a package:// URL names.

    Raises:
        RrArmError: the package is unknown, or only Drake's downloader has it.
    """
    try:
        return _quietly(lambda: package_map.ResolveUrl(url))
    except RuntimeError as e:
        raise model_error(e, name=url, field_name=field_name, doing="cannot be found") from None


def model_error(error, *, name, field_name="arm.model", doing="does not parse"):
    """A one-line RrArmError for Drake's error about a model, naming a needed download."""
    text = str(error).strip()
    if "when downloading" in text:
        package = text.split("when downloading '", 1)[-1].split("'", 1)[0]
        url, reason = "", ""
        if "Candidate " in text:
            url = text.split("Candidate ", 1)[1].split(" ", 1)[0]
            reason = text.split("failed:", 2)[-1].strip().splitlines()[0]
        return RrArmError(
            f"{field_name}: {shown_text(name)} needs Drake to download the package {package!r}"
            f"{f' from {url}' if url else ''}, which failed ({reason or 'no network'}); "
            f"put the package on this machine and name its folder in arm.packages"
        )
    first = text.splitlines()[0] if text else type(error).__name__
    return RrArmError(f"{field_name}: {shown_text(name)} {doing}: {first}")


def expand_xacro(path, *, name, package_map):
    """The URDF text of a .xacro file, ``$(find NAME)`` resolved through ``package_map``.

    Raises:
        RrArmError: the xacro package is missing, or the file does not expand.
    """
    try:
        import xacro
        from xacro import substitution_args
    except ImportError:
        raise RrArmError(
            f"arm.model: {shown_text(name)} is a xacro file; expanding it needs the xacro "
            f"package: pip install 'rr_arm[models]'"
        ) from None

    def find(package):
        if not package_map.Contains(package):
            raise RrArmError(
                f"arm.model: {shown_text(name)} uses $(find {package}), a package that is "
                f"not known; name its folder in arm.packages"
            )
        return package_map.GetPath(package)

    original = substitution_args._eval_find
    substitution_args._eval_find = find
    try:
        document = xacro.process_file(str(path))
    except RrArmError:
        raise
    except Exception as e:
        cause = getattr(e, "exc", None)
        if isinstance(cause, RrArmError):
            raise cause from None
        raise RrArmError(
            f"arm.model: {shown_text(name)} does not expand with xacro: "
            f"{str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__}"
        ) from None
    finally:
        substitution_args._eval_find = original
    return document.toprettyxml(indent="  ")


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


# Mesh formats Drake's SceneGraph and visualizers take as they are.
DRAWN_MESH_SUFFIXES = (".obj", ".gltf", ".glb", ".vtk")
# The side of the box that stands in for a mesh that cannot be converted (m).
STAND_IN_BOX = 0.05
_drawings = {}
_converted_folder = None


def drawing_source(source):
    """The ModelSource to draw: its visual geometry only, every mesh one Drake draws.

    Collision geometry is dropped (a drawing never needs it, and Drake's
    SceneGraph refuses some meshes as collision shapes). A visual mesh in
    another format (STL, DAE) is converted to OBJ with trimesh (the extra
    ``rr_arm[models]``) into a folder of this process's; without trimesh it
    is drawn as a box of STAND_IN_BOX, with a one-line warning. Made once
    per model content and place.

    Raises:
        RrArmError: the model's XML does not parse, or a mesh it names
            cannot be found or read.
    """

    # Relative and package paths resolve from where the model is.
    key = (source.digest, source.origin, source.packages)
    if key in _drawings:
        return _drawings[key]
    text = model_text(source)
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as e:
        raise RrArmError(f"arm.model: {shown_text(source.name)} does not parse: {e}") from None
    package_map = source.package_map()
    folder = Path(source.origin).parent if source.origin else Path.cwd()
    stand_ins = []
    for parent in root.iter():
        for collision in parent.findall("collision"):
            parent.remove(collision)
    for mesh in root.iter("mesh"):
        uri = mesh.find("uri")
        name = uri.text.strip() if uri is not None else mesh.get("filename", "")
        filename = _mesh_file(name, package_map=package_map, folder=folder, source=source)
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
        # A model given as text names its files by absolute file:// URIs.
        url = Path(filename).resolve().as_uri()
        if uri is not None:
            uri.text = url
        else:
            mesh.set("filename", url)
    if stand_ins:
        print(
            f"warning: {len(stand_ins)} meshes of {shown_text(source.name)} are drawn as boxes "
            f"(e.g. {shown_text(stand_ins[0])}); pip install 'rr_arm[models]' to draw them",
            file=sys.stderr,
        )
    drawn = ElementTree.tostring(root, encoding="unicode")
    result = dataclasses.replace(
        source,
        filename=None,
        text=drawn,
        digest=hashlib.sha1(drawn.encode()).hexdigest(),
        text_format="sdf" if root.tag == "sdf" else "urdf",
    )
    _drawings[key] = result
    return result


def _mesh_file(name, *, package_map, folder, source):
    """The file a mesh's filename or URI names."""
    if name.startswith("package://"):
        return resolve_url(package_map, name)
    if name.startswith("file://"):
        name = name[len("file://") :]
    path = Path(name) if Path(name).is_absolute() else folder / name
    if not path.is_file():
        raise RrArmError(
            f"arm.model: {shown_text(source.name)} names a mesh that is not there: "
            f"{shown_text(name)}"
        )
    return str(path)


def _converted(filename, *, source):
    """An OBJ copy of a mesh file, made with trimesh; None without trimesh."""
    global _converted_folder
    try:
        import trimesh
    except ImportError:
        return None
    if _converted_folder is None:
        _converted_folder = Path(tempfile.mkdtemp(prefix="rr_arm_meshes_"))
        atexit.register(shutil.rmtree, _converted_folder, ignore_errors=True)
    content = read_bounded(
        filename, bound=MAX_MESH_BYTES, field_name="arm.model", what="the mesh file"
    )
    key = hashlib.sha1(content).hexdigest()
    target = _converted_folder / f"{key}.obj"
    if not target.exists():
        try:
            with warnings.catch_warnings():
                # pycollada sets array shapes, which NumPy 2.5 deprecates:
                # its warning is no news to a user.
                warnings.simplefilter("ignore", DeprecationWarning)
                mesh = trimesh.load(filename, force="mesh")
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
        mesh.export(target)
    return str(target)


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
