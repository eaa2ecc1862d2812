"""Drawings: a model's visual geometry, every mesh one that Drake draws, read only where it may.

``drawing_source`` is the ModelSource a drawing (``animate``, the Meshcat
page) parses: the plant's model without actuators (rr_arm.plant_source),
without collision geometry, each material defined once, every STL or DAE
mesh converted to OBJ (a box without trimesh) and every OBJ one Meshcat's
page draws whole (``_obj_meshcat_draws``). ``check_mesh`` holds each mesh,
and each file Drake's Meshcat reads beside one, to the model's folders
(rr_arm.model_includes) and MAX_MESH_BYTES.
"""

import atexit
import hashlib
import io
import json
import os
import re
import shutil
import stat
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from rr_arm.caches import Cache
from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_MESH_BYTES, shown_text
from rr_arm.model_includes import files_of
from rr_arm.model_packages import resolve_url
from rr_arm.model_reading import CONFINED, read_bounded, within
from rr_arm.plant_source import edited_source, mesh_folder, name_mesh, plant_tree

# Mesh formats Drake's SceneGraph and visualizers take as they are.
DRAWN_MESH_SUFFIXES = (".obj", ".gltf", ".glb", ".vtk")
# The side of the box that stands in for a mesh that cannot be converted (m).
STAND_IN_BOX = 0.05
# Drawings kept, each with its model's text: a few, as a process draws one or two models.
_drawings = Cache("drawings", size=8)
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
    kept = _drawings.kept(key)
    if kept is not None:
        result, checked = kept
        for filename in checked:
            check_mesh(filename, roots=files.roots, source=source)
        return result
    checked = []
    root, lines, _ = plant_tree(source, actuators=False)
    _materials_named_once(root, lines)
    package_map = source.package_map()
    folder = mesh_folder(source)
    stand_ins = []
    for parent in root.iter():
        for collision in parent.findall("collision"):
            parent.remove(collision)
    for mesh in root.iter("mesh"):
        uri = mesh.find("uri")
        name = ((uri.text or "") if uri is not None else mesh.get("filename", "")).strip()
        if not name:
            raise RrArmError(
                f"arm.model: {shown_text(source.name)} has a <mesh> that names no file "
                f"(an empty uri or filename)"
            )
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
        name_mesh(mesh, Path(filename).resolve().as_uri())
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
    result = edited_source(source, root, lines)
    _drawings.keep(key, (result, tuple(checked)))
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
    if not within(path, roots):
        raise RrArmError(f"{where}, {CONFINED}")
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
