"""An arm's model in a MultibodyPlant: where it comes from, how it is added, and its checks.

A ``ModelSource`` is a model file (or a model's text) found and read once.
``AddArm`` parses it into a plant and welds its base; ``lock_joints`` and
``add_tool_frame`` apply the arm's config before the plant is finalized;
``finalize`` and ``check_arm_plant`` refuse what is not an arm. The files
themselves (packages, includes, xacro, bounded reads, where a model may
read, drawings) are rr_arm.model_files'; what rr_arm knows of an arm beyond
its plant is rr_arm.arm.ArmModel's.
"""

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.tree import FixedOffsetFrame

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_MODEL_BYTES, shown, shown_text
from rr_arm.model_files import (
    MODEL_SUFFIXES,
    DrakeWarnings,
    check_model_xml,
    expand_xacro,
    make_package_map,
    model_error,
    read_bounded,
    resolve_url,
    show_model_warnings,
    use_package_map,
)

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
            whose folders the model may read in (rr_arm.model_files).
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
        """The PackageMap of the model's package:// URLs (rr_arm.model_files)."""
        return make_package_map(self.packages, self.origin)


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
            not expand (rr_arm.model_files.expand_xacro).
    """
    packages = tuple(packages)
    filename = name
    if name.startswith("package://"):
        filename = resolve_url(make_package_map(packages), name)
    path = Path(filename)
    if path.suffix.lower() not in MODEL_SUFFIXES:
        raise RrArmError(f"arm.model: must be a .urdf, .sdf or .xacro file, got {shown_text(name)}")
    content = read_bounded(
        path, bound=MAX_MODEL_BYTES, field_name="arm.model", what="the model file"
    )
    origin = str(path.resolve())
    if path.suffix.lower() == ".xacro":
        text, found = expand_xacro(path, name=name, package_map=make_package_map(packages, origin))
        digest = hashlib.sha1(text.encode()).hexdigest()
        return ModelSource(name, None, text, digest, packages, origin, found_packages=found)
    return ModelSource(name, origin, None, hashlib.sha1(content).hexdigest(), packages, origin)


def AddArm(*, plant, source, base_frame, model_name=None, messages=None):
    """Adds the arm's model to ``plant`` (not yet finalized), welds its base, and returns it.

    Args:
        plant: a MultibodyPlant that is not finalized.
        source: the ModelSource (see ArmModel.source).
        base_frame: the name of the model's frame to weld to the world; if
            the model already welds it to the world, it is left as it is.
        model_name: the model instance's name, to add more than one arm;
            None keeps the model's own name.
        messages: a list that takes Drake's warnings about the model, one
            line each, for the caller to show or refuse
            (rr_arm.arm.ArmModel.show_warnings); None prints each once per
            process.

    Returns:
        The model instance.

    Raises:
        RrArmError: the model or a file it includes is refused
            (rr_arm.model_files.check_model_xml) or does not parse, holds
            other than one model, or has no such base frame.
    """
    check_model_xml(source)
    parser = Parser(plant, model_name) if model_name else Parser(plant)
    use_package_map(parser.package_map(), source.package_map())
    try:
        with DrakeWarnings() as warnings:
            if source.text is not None:
                models = parser.AddModelsFromString(source.text, source.text_format)
            else:
                models = parser.AddModels(file_name=source.filename)
    except (Exception, SystemExit) as e:
        # SystemExit: an assertion inside Drake that the checks above missed.
        raise model_error(e, name=source.name) from None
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

    Raises:
        RrArmError: a joint unknown, of an unsupported type, or locked outside
            its limits, or every moving joint locked.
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
        raise model_error(e, name=source.name, doing="cannot be an arm") from None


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
