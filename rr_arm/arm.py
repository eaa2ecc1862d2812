"""The arm: a URDF or SDF model in a MultibodyPlant, its config, and the shipped models.

Any model whose joints are revolute or prismatic works: its ``base_frame`` is
welded to the world and the origin of its ``end_effector_frame`` is the
tracked point. The shipped 2R of the report (``RR_ARM_MODEL``) is the default;
for it alone, ``link_lengths`` and ``home_bend`` rewrite and place the arm.

This module must not use ``from __future__ import annotations``: the scenario
loader reads ArmConfig's field types at run time.
"""

import dataclasses
import functools
import hashlib
import math
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser

from rr_arm.caches import Cache
from rr_arm.errors import RrArmError
from rr_arm.limits import shown, shown_text

RR_ARM_MODEL = "package://rr_arm/models/rr_arm.urdf"
PLANAR_3R_MODEL = "package://rr_arm/models/planar_3r.urdf"
SPATIAL_3R_MODEL = "package://rr_arm/models/spatial_3r.urdf"
# The report's arm: 0.5 m links, home θ1 = θ2 = δθ = 0.1 rad.
RR_ARM_LINK_LENGTHS = (0.5, 0.5)
RR_ARM_HOME_BEND = 0.1
# Each link's mass in the 2R's URDF (kg); the inertia is that of a uniform rod.
LINK_MASS = 1.0
# The world coordinates a task may track, in the order they must be listed.
TASK_AXES = ("x", "y", "z")
SUPPORTED_JOINT_TYPES = ("revolute", "prismatic")


@dataclasses.dataclass
class ArmConfig:
    # The arm's model: a URDF or SDF file path, or a package:// URL
    # (package://rr_arm/models/... for the shipped arms, package://drake/...
    # for Drake's own models).
    model: str = RR_ARM_MODEL
    # The model's frame that is welded to the world (unless the model welds it
    # already).
    base_frame: str = "base"
    # The model's frame whose origin is the tracked point.
    end_effector_frame: str = "ee"
    # Which world coordinates of that point are tracked: any of x, y, z, in
    # that order. There must be no more than the arm has joints.
    task_coordinates: list[str] = dataclasses.field(default_factory=lambda: ["x", "y"])
    # The joint positions where the arm starts (rad or m, one per joint, in
    # the plant's order), inside the joint limits; null means [home_bend,
    # home_bend] for the shipped 2R and the model's default positions
    # otherwise.
    home: list[float] | None = None
    # The smallest singular value the task Jacobian may have anywhere along
    # the nominal joint path (m/rad for revolute joints): the margin that
    # keeps the path away from singularities. Allowed range (0, 1e3].
    min_singular_value: float = 0.01
    # [L1, L2] (m) of the shipped 2R only; null means [0.5, 0.5].
    link_lengths: list[float] | None = None
    # δθ (rad) of the shipped 2R only: its home pose θ1 = θ2 = δθ and its
    # workspace, where the elbow angle stays in [δθ, π − δθ]. Allowed range
    # (0, π/2); null means 0.1.
    home_bend: float | None = None


def is_rr_arm(config):
    """Whether ``config`` is the shipped 2R, for which the analytic IK and the ring apply."""
    return config.model == RR_ARM_MODEL


def rr_link_lengths(config):
    """[L1, L2] (m) of the shipped 2R."""
    return tuple(config.link_lengths) if config.link_lengths is not None else RR_ARM_LINK_LENGTHS


def rr_home_bend(config):
    """δθ (rad) of the shipped 2R."""
    return config.home_bend if config.home_bend is not None else RR_ARM_HOME_BEND


def simulated_arm_config(config, *, plant_model=None, plant_link_lengths=None):
    """The ArmConfig of the simulated arm: ``config`` with another model or other 2R lengths."""
    if plant_model is not None:
        return dataclasses.replace(config, model=plant_model, link_lengths=None)
    if plant_link_lengths is not None:
        return dataclasses.replace(config, link_lengths=list(plant_link_lengths))
    return config


def models_directory():
    """The folder holding the shipped URDFs."""
    return resources.files("rr_arm") / "models"


def _package_xml():
    # The package rr_arm is the Python package's folder, so that
    # package://rr_arm/models/... names the shipped models.
    return str(resources.files("rr_arm") / "package.xml")


def arm_urdf(*, link_lengths):
    """Returns the URDF text of the shipped 2R with the given link lengths (m).

    The shipped URDF is for 0.5 m links; this rewrites joint2's origin, the
    ``ee`` joint and each link's visual and inertial so that one file
    describes every such arm.
    """
    lengths = [float(length) for length in link_lengths]
    if len(lengths) != 2 or not all(0 < length < math.inf for length in lengths):
        raise RrArmError(
            f"arm.link_lengths: need two positive lengths in metres, got {list(link_lengths)}"
        )
    return _rewritten_urdf(tuple(lengths))


@functools.lru_cache(maxsize=64)
def _rewritten_urdf(lengths):
    robot = ET.fromstring((models_directory() / "rr_arm.urdf").read_text())
    for name, length in zip(("link1", "link2"), lengths, strict=True):
        link = robot.find(f"link[@name='{name}']")
        link.find("inertial/origin").set("xyz", f"{length / 2!r} 0 0")
        inertia = link.find("inertial/inertia")
        rod = LINK_MASS * length**2 / 12.0
        inertia.set("iyy", repr(rod))
        inertia.set("izz", repr(rod))
        # The moment about the link's own axis may not exceed the other two's
        # sum (the triangle inequality), which a short link's would.
        inertia.set("ixx", repr(min(float(inertia.get("ixx")), rod)))
        for visual in link.findall("visual"):
            cylinder = visual.find("geometry/cylinder")
            origin = visual.find("origin")
            if cylinder is not None:
                cylinder.set("length", repr(length))
                origin.set("xyz", f"{length / 2!r} 0 0")
            elif origin is not None:
                # The sphere that marks the tip of the link.
                origin.set("xyz", f"{length!r} 0 0")
    robot.find("joint[@name='joint2']/origin").set("xyz", f"{lengths[0]!r} 0 0")
    robot.find("joint[@name='ee_joint']/origin").set("xyz", f"{lengths[1]!r} 0 0")
    return ET.tostring(robot, encoding="unicode")


def _package_map():
    package_map = PackageMap()
    package_map.AddPackageXml(_package_xml())
    return package_map


@dataclasses.dataclass(frozen=True)
class ModelSource:
    """Where a model comes from: a file, or the 2R's rewritten URDF text.

    Attributes:
        name: the scenario's ``model`` string, for messages.
        filename: the model file, or None for ``text``.
        text: the 2R's URDF text, or None for ``filename``.
        digest: a hash of the model's content, so that a cache keyed by it
            never reuses an entry for a changed file.
    """

    name: str
    filename: str | None
    text: str | None
    digest: str


def model_source(config):
    """Finds ``config``'s model: the 2R's URDF with its lengths, or a file or package URL.

    Raises:
        RrArmError: the file is missing or unreadable, or a package is unknown.
    """
    if is_rr_arm(config):
        text = arm_urdf(link_lengths=rr_link_lengths(config))
        return ModelSource(config.model, None, text, hashlib.sha1(text.encode()).hexdigest())
    name = config.model
    if name.startswith("package://"):
        try:
            filename = _package_map().ResolveUrl(name)
        except RuntimeError as e:
            raise RrArmError(
                f"arm.model: {shown_text(name)} cannot be found: {_first_line(e)}"
            ) from None
    else:
        filename = name
    path = Path(filename)
    if path.suffix.lower() not in (".urdf", ".sdf"):
        raise RrArmError(f"arm.model: must be a .urdf or .sdf file, got {shown_text(name)}")
    try:
        content = path.read_bytes()
    except OSError as e:
        raise RrArmError(f"arm.model: {shown_text(name)} cannot be read ({e.strerror})") from None
    return ModelSource(name, str(path.resolve()), None, hashlib.sha1(content).hexdigest())


def _first_line(error):
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def AddArm(*, plant, source, base_frame, model_name=None):
    """Adds the arm's model to ``plant`` (not yet finalized), welds its base, and returns it.

    Args:
        plant: a MultibodyPlant that is not finalized.
        source: the ModelSource (see model_source).
        base_frame: the name of the model's frame to weld to the world; if
            the model already welds it to the world, it is left as it is.
        model_name: the model instance's name, to add more than one arm;
            None keeps the model's own name.

    Returns:
        The model instance.

    Raises:
        RrArmError: the model does not parse, holds other than one model, or
            has no such base frame.
    """
    parser = Parser(plant, model_name) if model_name else Parser(plant)
    parser.package_map().AddPackageXml(_package_xml())
    try:
        if source.text is not None:
            models = parser.AddModelsFromString(source.text, "urdf")
        else:
            models = parser.AddModels(file_name=source.filename)
    except Exception as e:
        raise RrArmError(
            f"arm.model: {shown_text(source.name)} does not parse: {_first_line(e)}"
        ) from None
    if len(models) != 1:
        raise RrArmError(
            f"arm.model: {shown_text(source.name)} holds {len(models)} models; "
            f"it must hold exactly one arm"
        )
    (model,) = models
    if not plant.HasFrameNamed(base_frame, model):
        raise RrArmError(
            f"arm.base_frame: {shown_text(source.name)} has no frame {shown(base_frame)}; "
            f"its frames are {_frame_names(plant, model)}"
        )
    base = plant.GetFrameByName(base_frame, model)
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


def _frame_names(plant, model, limit=12):
    names = [plant.get_frame(index).name() for index in plant.GetFrameIndices(model)]
    shown = ", ".join(names[:limit])
    return shown + (f", … ({len(names)} in all)" if len(names) > limit else "")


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


_plants = Cache("plants", size=32)


def _plant(source, base_frame):
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(time_step=0.0)
    AddArm(plant=plant, source=source, base_frame=base_frame)
    plant.Finalize()
    check_arm_plant(plant, source=source)
    return plant


def kinematic_plant(config):
    """A finalized MultibodyPlant of ``config``'s arm, for kinematics; shared per process.

    The plant is cached by the model's content and the base frame, so every
    caller must treat it as read-only (contexts are per caller).
    """
    source = model_source(config)
    return _plants.get((source, config.base_frame), lambda: _plant(source, config.base_frame))
