"""What Drake parses into a plant: the model, but for what no plant uses, each line in place.

``plant_source`` is the ModelSource Drake parses: a link of mass 0 has no
inertia, a joint no ``<mimic>`` (rr_arm locks both of its joints), and a
plant for kinematics or a drawing no ``<transmission>``. Its text keeps
every element on its line of the model's file (``line_tree``, ``_written``),
so that a line Drake cites is the user's (rr_arm.model_messages). The
model's XML also says what Drake does not: the element at a line
(``element_at``), an actuator named twice (refused by ``plant_source`` for a
plant with actuators, at both lines), and the efforts its joints declare
(``declared_efforts``).
"""

import dataclasses
import hashlib
import xml.etree.ElementTree as ElementTree
from pathlib import Path
from xml.parsers import expat

from rr_arm.caches import Cache
from rr_arm.errors import RrArmError
from rr_arm.limits import shown_text
from rr_arm.model_reading import model_text


def line_tree(text, *, name):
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
    _, written = line_tree(ElementTree.tostring(root, encoding="unicode"), name="")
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
    root, lines = line_tree(model_text(source), name=source.name)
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
        name_mesh(mesh, (Path(folder) / name).absolute().as_uri())


def name_mesh(mesh, url):
    """Names the file of a <mesh> ``url``: in its <uri> (SDF), or as its filename (URDF)."""
    uri = mesh.find("uri")
    if uri is not None:
        uri.text = url
    else:
        mesh.set("filename", url)


def edited_source(source, root, lines):
    """The ModelSource of an edited model root: its text (_written), parsed as text."""
    text = _written(root, lines)
    return dataclasses.replace(
        source,
        filename=None,
        text=text,
        digest=hashlib.sha1(text.encode()).hexdigest(),
        text_format="sdf" if root.tag == "sdf" else "urdf",
    )


def mesh_folder(source):
    """The folder a model's relative mesh paths are from: its file's, or the working folder."""
    return Path(source.origin).parent if source.origin else Path.cwd()


_plant_sources = Cache("plant_sources", size=32)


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
        RrArmError: the model's text does not parse, or, with ``actuators``,
            two of its transmissions name one actuator.
    """
    key = (source.digest, source.origin, source.text is None, actuators)
    return _plant_sources.get(key, lambda: _plant_source(source, actuators=actuators))


def _plant_source(source, *, actuators):
    root, lines, changed = plant_tree(source, actuators=actuators)
    if actuators:
        _check_actuator_names(root, lines, source)
    if not changed:
        return source
    _absolute_meshes(root, mesh_folder(source))
    return edited_source(source, root, lines)


def plant_tree(source, *, actuators):
    """The model's XML as a plant takes it, each element's lines, and whether that changed it.

    Its links of mass 0 without inertia, its joints without ``<mimic>``, and
    without ``actuators`` no <transmission> (see plant_source).

    Returns:
        (root, lines, changed): the root element, each element's (first,
        last) line in the model's text (line_tree), and whether an element
        was changed or removed.

    Raises:
        RrArmError: the model's text does not parse.
    """
    root, lines = line_tree(model_text(source), name=source.name)
    changed = _without_massless_inertias(root)
    changed |= _without_mimics(root)
    if not actuators:
        changed |= _without_transmissions(root)
    return root, lines, changed


def _check_actuator_names(root, lines, source):
    """Raises unless each URDF actuator name is given by one transmission.

    Drake refuses a model whose transmissions name one actuator twice
    (pybullet's xArm 6 names two ``motor3``), without saying where.
    """
    seen = {}
    for actuator in root.findall("transmission/actuator"):
        name, line = actuator.get("name"), lines[actuator][0]
        if name in seen:
            raise RrArmError(
                f"arm.model: {shown_text(source.name)} names the actuator {name!r} in two "
                f"transmissions (lines {seen[name]} and {line}), and Drake's actuators need a "
                f"name each; name each once, or remove the transmissions (a kinematic plant "
                f"and a drawing take none, and plant: dynamic gives each joint one)"
            )
        seen[name] = line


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
