"""An arm's model in a MultibodyPlant: where it comes from, how it is added, and its checks.

A ``ModelSource`` is a model file (or a model's text) found and read once.
``AddArm`` parses it into a plant and welds its base; ``lock_joints`` and
``add_tool_frame`` apply the arm's config before the plant is finalized;
``finalize`` and ``check_arm_plant`` refuse what is not an arm. The files
themselves are the model modules': bounded reads and where a model may read
(rr_arm.model_reading), packages (rr_arm.model_packages), includes
(rr_arm.model_includes), xacro (rr_arm.model_xacro), Drake's messages
(rr_arm.model_messages), what Drake parses (rr_arm.plant_source) and
drawings (rr_arm.model_drawing); what rr_arm knows of an arm beyond its plant
is rr_arm.arm.ArmModel's.
"""

import dataclasses
import hashlib
import os
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.tree import FixedOffsetFrame

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_MODEL_BYTES, shown, shown_text
from rr_arm.model_includes import check_model_xml, files_of
from rr_arm.model_messages import DrakeWarnings, model_error, show_model_warnings
from rr_arm.model_packages import make_package_map, resolve_url, use_package_map
from rr_arm.model_reading import MODEL_SUFFIXES, read_bounded
from rr_arm.model_xacro import expand_xacro
from rr_arm.plant_source import plant_source

SUPPORTED_JOINT_TYPES = ("revolute", "prismatic")
# The name of the tool frame that arm.end_effector_offset adds to the model.
TOOL_FRAME = "rr_arm_tool"


@dataclasses.dataclass(frozen=True)
class ModelSource:
    """Where a model comes from: a file, or a model's text.

    Attributes:
        name: the scenario's ``model`` string, for messages.
        filename: the model file, or None for ``text``.
        text: the model's URDF text (the 2R's, rewritten; a xacro file's
            expansion), or None for ``filename``.
        digest: a hash of the model's content, so that anything kept for a
            model is never reused for a changed file.
        packages: the scenario's arm.packages, as (name, folder) pairs.
        origin: the file the model came from (a xacro file for its
            expansion), whose folders are searched for package.xml files;
            None for none.
        text_format: ``text``'s format, urdf or sdf.
        found_packages: the packages a xacro file's ``$(find …)`` named,
            whose folders the model may read in (rr_arm.model_includes).
    """

    name: str
    filename: str | None
    text: str | None
    digest: str
    packages: tuple = ()
    origin: str | None = None
    text_format: str = "urdf"
    found_packages: tuple = ()

    def package_map(self):
        """The PackageMap of the model's package:// URLs (rr_arm.model_packages)."""
        return make_package_map(self.packages, self.origin)

    @property
    def expanded(self):
        """Whether the text is a xacro file's expansion, whose lines are not the file's."""
        return self.text is not None and Path(self.origin or "").suffix.lower() == ".xacro"


def text_source(name, text):
    """The ModelSource of a URDF given as text."""
    return ModelSource(name, None, text, hashlib.sha1(text.encode()).hexdigest())


def file_source(name, *, packages=()):
    """Finds and reads a model file or package URL once; expands a xacro file.

    Args:
        name: the scenario's ``arm.model``.
        packages: the scenario's arm.packages, as (name, folder) pairs.

    Raises:
        RrArmError: the file is missing or unreadable, a package is unknown
            (or only downloadable), or a xacro file is not trusted or does
            not expand (rr_arm.model_xacro.expand_xacro).
    """
    packages = tuple(packages)
    filename = name
    if name.startswith("package://"):
        filename = resolve_url(make_package_map(packages), name)
    path = Path(filename)
    if path.suffix.lower() not in MODEL_SUFFIXES:
        raise RrArmError(f"arm.model: must be a .urdf, .sdf or .xacro file, got {shown_text(name)}")
    if not os.path.lexists(path):
        raise RrArmError(
            f"arm.model: the model file {shown_text(name)} cannot be read (No such file or "
            f"directory): {where_missing(path)}"
        )
    content = read_bounded(
        path, bound=MAX_MODEL_BYTES, field_name="arm.model", what="the model file"
    )
    origin = str(path.resolve())
    if path.suffix.lower() == ".xacro":
        text, found = expand_xacro(path, name=name, package_map=make_package_map(packages, origin))
        digest = hashlib.sha1(text.encode()).hexdigest()
        return ModelSource(name, None, text, digest, packages, origin, found_packages=found)
    return ModelSource(name, origin, None, hashlib.sha1(content).hexdigest(), packages, origin)


def where_missing(path):
    """Where a missing file was looked for, for a message: "the working folder /w holds no f".

    A scenario file's relative paths are made absolute from its folder
    (rr_arm.scenario); any other relative path is from the working folder.
    """
    path = Path(path)
    folder = shown_text(os.path.normpath(Path.cwd() / path.parent))
    missing = f"{folder} holds no {shown_text(path.name)}"
    if path.is_absolute():
        return missing
    return f"{missing} (a relative path is from the working folder)"


def AddArm(*, plant, source, base_frame, model_name=None, messages=None, actuators=True):
    """Adds the arm's model to ``plant`` (not yet finalized), welds its base, and returns it.

    Drake parses rr_arm.plant_source.plant_source: the model, its links of
    mass 0 without inertia, and without its transmissions unless
    ``actuators``.

    Args:
        plant: a MultibodyPlant that is not finalized.
        source: the ModelSource (see ArmModel.source).
        base_frame: the name of the model's frame to weld to the world; if
            the model already welds it to the world, it is left as it is.
        model_name: the model instance's name, to add more than one arm;
            None keeps the model's own name.
        messages: a list that takes Drake's warnings about the model
            (rr_arm.model_messages.ModelWarning), for the caller to show or
            refuse (rr_arm.arm.ArmModel.show_warnings); None prints each
            once per process.
        actuators: whether the model's actuators (a URDF's transmissions)
            are added; a plant for kinematics or a drawing needs none.

    Returns:
        The model instance.

    Raises:
        RrArmError: the model or a file it includes is refused
            (rr_arm.model_includes.check_model_xml) or does not parse, holds
            other than one model, or has no such base frame.
    """
    check_model_xml(source)
    parsed = plant_source(source, actuators=actuators)
    parser = Parser(plant, model_name) if model_name else Parser(plant)
    use_package_map(parser.package_map(), source.package_map())
    try:
        with DrakeWarnings(parsed) as warnings:
            if parsed.text is not None:
                models = parser.AddModelsFromString(parsed.text, parsed.text_format)
            else:
                models = parser.AddModels(file_name=parsed.filename)
    except (Exception, SystemExit) as e:
        # SystemExit: an assertion inside Drake that the checks above missed.
        raise model_error(e, name=source.name, source=parsed) from None
    if messages is None:
        show_model_warnings(warnings.messages, name=source.name)
    else:
        messages.extend(warnings.messages)
    if len(models) != 1:
        raise RrArmError(
            f"arm.model: {shown_text(source.name)} holds {len(models)} models; "
            f"it must hold exactly one arm"
        )
    (model,) = models
    if base_frame == "world":
        # The model's own joints to its link named world attach it.
        return model
    if not plant.HasFrameNamed(base_frame, model):
        raise RrArmError(
            f"arm.base_frame: {shown_text(source.name)} has no frame {shown(base_frame)}; "
            f"its frames are {_frame_names(plant, model)}"
        )
    base = plant.GetFrameByName(base_frame, model)
    if base.body().index() == plant.world_body().index():
        # A frame on the world: the model is attached where it says.
        return model
    parents = [
        plant.get_joint(index)
        for index in plant.GetJointIndices(model)
        if plant.get_joint(index).child_body().index() == base.body().index()
    ]
    if not parents:
        plant.WeldFrames(plant.world_frame(), base)
    elif not (parents[0].type_name() == "weld" and parents[0].parent_body().index() == 0):
        raise RrArmError(
            f"arm.base_frame: {shown(base_frame)} is moved by joint {parents[0].name()!r} of "
            f"{shown_text(source.name)}; the base must be the root of the arm"
        )
    return model


def lock_joints(plant, model, locked, *, source):
    """Welds each joint ``name`` of ``model`` at its ``position`` in ``locked`` (rad or m).

    In place of the joints, before the plant is finalized (arm.locked_joints).
    Then the joints that a ``<mimic>`` couples (check_mimics).

    Raises:
        RrArmError: a joint unknown, of an unsupported type, or locked outside
            its limits, every moving joint locked, or a coupling left moving
            or locked where the mimic does not put it.
    """
    for name, position in locked.items():
        _lock_joint(plant, model, name, position, source=source)
    if locked and not any(
        plant.get_joint(index).num_positions() for index in plant.GetJointIndices(model)
    ):
        raise RrArmError(
            f"arm.locked_joints: locks every moving joint of {shown_text(source.name)}; "
            f"at least one must move"
        )
    check_mimics(plant, model, locked, source=source)


def check_mimics(plant, model, locked, *, source):
    """Raises unless every ``<mimic>`` of the model couples two locked joints, as it says.

    rr_arm's kinematics do not model the coupling, so a joint that mimics
    another (a gripper's second finger) must be locked, and so must the one
    it follows if that is a joint of the arm, at positions the coupling
    allows (Mimic.follower_position, within 1e-9).

    Raises:
        RrArmError: naming the joints and the position the mimic gives.
    """
    name = shown_text(source.name)
    for mimic in files_of(source).mimics:
        follower = _locked_name(mimic.joint, locked)
        leader = _locked_name(mimic.leader, locked)
        if follower is None:
            raise RrArmError(
                f"arm.model: joint {mimic.joint!r} of {name} mimics joint {mimic.leader!r}, a "
                f"coupling rr_arm's kinematics do not model; lock both (arm.locked_joints) or "
                f"remove the <mimic>"
            )
        if leader is None:
            if plant.HasJointNamed(mimic.leader, model):
                raise RrArmError(
                    f"arm.locked_joints: locks joint {mimic.joint!r} of {name}, which mimics "
                    f"joint {mimic.leader!r}, and leaves {mimic.leader!r} moving, a coupling "
                    f"rr_arm's kinematics do not model; lock {mimic.leader!r} too"
                )
            continue
        expected = mimic.follower_position(locked[leader])
        if not abs(locked[follower] - expected) <= 1e-9 * max(1.0, abs(expected)):
            raise RrArmError(
                f"arm.locked_joints.{follower}: must be {expected:.9g}, where joint "
                f"{mimic.joint!r} of {name} mimics {mimic.leader!r} locked at "
                f"{locked[leader]:.9g}, got {locked[follower]!r}"
            )


def _locked_name(joint, locked):
    """The arm.locked_joints key that locks ``joint`` (a name of the file), or None.

    A joint of a model an SDF file nests in another has its scope before its name.
    """
    for name in locked:
        if name == joint or name.endswith(f"::{joint}"):
            return name
    return None


def add_tool_frame(plant, model, *, parent, offset, source):
    """Adds TOOL_FRAME at ``offset`` (an EndEffectorOffset) in ``model``'s frame ``parent``."""
    if not plant.HasFrameNamed(parent, model):
        raise RrArmError(
            f"arm.end_effector_frame: {shown_text(source.name)} has no frame "
            f"{shown(parent)}; its frames are {_frame_names(plant, model)}"
        )
    plant.AddFrame(
        FixedOffsetFrame(
            TOOL_FRAME,
            plant.GetFrameByName(parent, model),
            RigidTransform(RollPitchYaw(offset.rpy), offset.xyz),
        )
    )


def _lock_joint(plant, model, name, position, *, source):
    """Welds joint ``name`` of ``model`` at ``position`` (rad or m), in place of the joint."""
    if not plant.HasJointNamed(name, model):
        names = [
            plant.get_joint(index).name()
            for index in plant.GetJointIndices(model)
            if plant.get_joint(index).num_positions()
        ]
        raise RrArmError(
            f"arm.locked_joints: {shown_text(source.name)} has no joint {shown(name)}; its "
            f"moving joints are {', '.join(names)}"
        )
    joint = plant.GetJointByName(name, model)
    if joint.type_name() not in SUPPORTED_JOINT_TYPES:
        raise RrArmError(
            f"arm.locked_joints.{name}: is a {joint.type_name()} joint; only "
            f"{' and '.join(SUPPORTED_JOINT_TYPES)} joints can be locked"
        )
    lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
    if not lower <= position <= upper:
        raise RrArmError(
            f"arm.locked_joints.{name}: must lie within the joint's limits "
            f"[{lower:.6g}, {upper:.6g}], got {position!r}"
        )
    if joint.type_name() == "revolute":
        X_FM = RigidTransform(AngleAxis(position, joint.revolute_axis()), np.zeros(3))
    else:
        X_FM = RigidTransform(position * joint.translation_axis())
    parent, child = joint.frame_on_parent(), joint.frame_on_child()
    # A joint's actuator (a URDF <transmission>) goes with it; the per-model
    # query lists none before the plant is finalized.
    for index in plant.GetJointActuatorIndices():
        if plant.get_joint_actuator(index).joint().index() == joint.index():
            plant.RemoveJointActuator(plant.get_joint_actuator(index))
    plant.RemoveJoint(joint)
    plant.WeldFrames(parent, child, X_FM)


def _frame_names(plant, model, limit=12):
    names = [plant.get_frame(index).name() for index in plant.GetFrameIndices(model)]
    shown = ", ".join(names[:limit])
    return shown + (f", … ({len(names)} in all)" if len(names) > limit else "")


def finalize(plant, *, source):
    """plant.Finalize(), its errors about the model (a closed kinematic loop) in one line."""
    try:
        plant.Finalize()
    except (RuntimeError, SystemExit) as e:
        raise model_error(e, name=source.name, doing="cannot be an arm", source=source) from None


def check_arm_plant(plant, *, source):
    """Raises unless the finalized plant is an arm: revolute or prismatic joints only, n ≥ 1."""
    if plant.GetFloatingBaseBodies():
        raise RrArmError(
            f"arm.model: {shown_text(source.name)} has bodies that are not attached to the base; "
            f"every link must hang from arm.base_frame"
        )
    joints = [plant.get_joint(index) for index in plant.GetJointIndices()]
    for joint in joints:
        if joint.num_positions() and joint.type_name() not in SUPPORTED_JOINT_TYPES:
            raise RrArmError(
                f"arm.model: joint {joint.name()!r} of {shown_text(source.name)} is a "
                f"{joint.type_name()} "
                f"joint; only {' and '.join(SUPPORTED_JOINT_TYPES)} joints are supported"
            )
    if plant.num_positions() == 0:
        raise RrArmError(f"arm.model: {shown_text(source.name)} has no moving joints")


def joint_damping(plant):
    """Each velocity's viscous damping coefficient in ``plant`` (N·m·s/rad, or N·s/m)."""
    damping = np.zeros(plant.num_velocities())
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities():
            start = joint.velocity_start()
            damping[start : start + joint.num_velocities()] = joint.default_damping_vector()
    return damping
