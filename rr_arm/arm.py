"""The arm: its config, and what rr_arm knows of it beyond its plant (an ArmModel).

Any model whose joints are revolute or prismatic works: its ``base_frame`` is
welded to the world and the origin of its ``end_effector_frame`` is the
tracked point. An ``ArmModel`` is such an arm: where its model comes from, its
plant, its kinematics and how its nominal joint path is found. The shipped 2R
of the report is an ArmModel that knows more in closed form
(rr_arm.planar_2r.Planar2R); ``rr_arm.planar_2r.make_arm_model`` is the one
place that tells the two apart.

How a model is read and added to a plant is rr_arm.arm_plant's.
"""

import dataclasses
import re
from importlib import resources

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FrameIndex

from rr_arm.arm_plant import (
    TOOL_FRAME,
    AddArm,
    add_tool_frame,
    check_arm_plant,
    file_source,
    finalize,
    lock_joints,
)
from rr_arm.errors import RrArmError
from rr_arm.joint_path import solve_joint_path
from rr_arm.kinematics import ArmKinematics, moving_joints
from rr_arm.limits import MAX_POINT_COORDINATE, shown, shown_text
from rr_arm.model_messages import show_model_warnings
from rr_arm.model_packages import check_packages
from rr_arm.plant_source import declared_efforts, element_at
from rr_arm.task import TaskSpace

RR_ARM_MODEL = "package://rr_arm/models/rr_arm.urdf"


@dataclasses.dataclass
class EndEffectorOffset:
    # Where the tool frame's origin is in arm.end_effector_frame (m).
    xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    # How the tool frame is turned in it: [roll, pitch, yaw] (rad, Drake's RollPitchYaw).
    rpy: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclasses.dataclass
class ArmConfig:
    # The arm's model: a URDF, SDF or xacro file path, or a package:// URL
    # (package://rr_arm/models/... for the shipped arms, package://drake/...
    # for Drake's own models). Expanding a xacro file runs the code it holds:
    # it is expanded only if the user trusts it (--trust-xacro, or
    # RR_ARM_TRUST_XACRO=1), with the extra rr_arm[models].
    model: str = RR_ARM_MODEL
    # Packages that package:// URLs and $(find …) in the model name, beyond
    # those found on their own ({name: folder}): the package.xml files in the
    # model's folder and above it, and ROS_PACKAGE_PATH (rr_arm.model_packages).
    packages: dict[str, str] = dataclasses.field(default_factory=dict)
    # The model's frame that is welded to the world (unless the model welds it
    # already); `world` for a model whose joints hang from a link named world.
    base_frame: str = "base"
    # The model's frame that carries the tool; its origin is the tracked
    # point unless end_effector_offset moves it.
    end_effector_frame: str = "ee"
    # The tool frame in end_effector_frame, for a model that has no frame at
    # the tool's point (a gripper's TCP); null means end_effector_frame itself.
    end_effector_offset: EndEffectorOffset | None = None
    # What is tracked (rr_arm.task): any of the tool's world position x, y, z
    # (m) and rotation rx, ry, rz (rad, the world components of its rotation
    # vector against the reference orientation), in that order, at least one
    # position. There must be no more than the arm has joints.
    task_coordinates: list[str] = dataclasses.field(default_factory=lambda: ["x", "y"])
    # Joints held at a position, out of the task ({joint name: position},
    # rad or m, within the joint's limits): a gripper's fingers, say.
    # They are welded at that position; home and R leave them out.
    locked_joints: dict[str, float] = dataclasses.field(default_factory=dict)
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


def check_arm_config(config):
    """Raises RrArmError naming the ArmConfig field that is out of range (no model is read)."""
    TaskSpace(config.task_coordinates)
    check_packages(config.packages)
    offset = config.end_effector_offset
    if offset is not None:
        for name, values, bound, unit in (
            ("xyz", offset.xyz, 10.0, "m"),
            ("rpy", offset.rpy, 2 * np.pi, "rad"),
        ):
            if len(values) != 3 or not all(abs(v) <= bound for v in values):
                raise RrArmError(
                    f"arm.end_effector_offset.{name}: must be 3 numbers within ±{bound:.4g} "
                    f"{unit}, got {shown(values)}"
                )
    if not 0.0 < config.min_singular_value <= 1e3:
        raise RrArmError(
            f"arm.min_singular_value: must lie in (0, 1000], got {config.min_singular_value}"
        )


def models_directory():
    """The folder holding the shipped URDFs."""
    return resources.files("rr_arm") / "models"


class ArmModel:
    """An arm of a URDF or SDF model file, and what rr_arm knows of it beyond the plant.

    The model file is found and read once, when the ArmModel is made; its
    kinematic plant is parsed when first asked for. What a subclass may
    change (rr_arm.planar_2r.Planar2R does): where the model's text comes
    from (``_make_source``), the home pose when ``home`` is null
    (``default_home``), a workspace to draw (``workspace``), how the nominal
    joint path is found (``solve_joint_path``), the config keys it accepts
    (``check_config``) and how ``rr-arm compare`` mismatches it
    (``mismatched``).

    Args:
        config: the arm's ArmConfig, checked (check_arm_config).

    Raises:
        RrArmError: the model file cannot be found or read.
    """

    # The model's workspace for figures (a Workspace ring), or None.
    workspace = None

    def __init__(self, config):
        self.config = config
        self.source = self._make_source()
        self._plant = None
        self._kinematics = None
        self._model_warnings = []

    def _make_source(self):
        return file_source(self.config.model, packages=sorted(self.config.packages.items()))

    @property
    def name(self):
        """The model as the scenario names it, for messages."""
        return self.config.model

    @classmethod
    def check_config(cls, config, *, plant_link_lengths=None):
        """Raises RrArmError for keys of the shipped 2R's given for another model."""
        for field_name, value in (
            ("arm.link_lengths", config.link_lengths),
            ("arm.home_bend", config.home_bend),
            ("plant_link_lengths", plant_link_lengths),
        ):
            if value is not None:
                hint = " and use plant_model" if field_name == "plant_link_lengths" else ""
                raise RrArmError(
                    f"{field_name}: parameterizes the shipped 2R (arm.model: "
                    f"{RR_ARM_MODEL}) only; with arm.model {config.model} leave it null{hint}"
                )

    def add_to(self, plant, *, source=None, messages=None, actuators=True):
        """Adds the arm to ``plant`` (not finalized): its model, welded base, locks and tool frame.

        ``source`` is the ModelSource to parse (rr_arm.model_drawing.drawing_source
        for a drawing); None for the model's own. ``actuators``: whether the
        model's transmissions are added (AddArm).

        Returns:
            The model instance.

        Raises:
            RrArmError: the model does not load (AddArm), or a locked joint is
                unknown, of an unsupported type, or locked outside its limits.
        """
        config = self.config
        model = AddArm(
            plant=plant,
            source=source or self.source,
            base_frame=config.base_frame,
            messages=messages,
            actuators=actuators,
        )
        lock_joints(plant, model, config.locked_joints, source=self.source)
        if config.end_effector_offset is not None:
            add_tool_frame(
                plant,
                model,
                parent=config.end_effector_frame,
                offset=config.end_effector_offset,
                source=self.source,
            )
        return model

    @property
    def tool_frame_name(self):
        """The name of the tracked frame: end_effector_frame, or the offset's tool frame."""
        if self.config.end_effector_offset is None:
            return self.config.end_effector_frame
        return TOOL_FRAME

    def plant(self):
        """The arm's finalized MultibodyPlant for kinematics, parsed once; read-only."""
        if self._plant is None:
            plant = MultibodyPlant(time_step=0.0)
            self.add_to(plant, messages=self._model_warnings, actuators=False)
            finalize(plant, source=self.source)
            check_arm_plant(plant, source=self.source)
            self._plant = plant
        return self._plant

    def show_warnings(self, *, needs_inertias=False):
        """Prints Drake's warnings about the model once per process, or refuses its inertias.

        The kinematic plant makes no use of inertias, so one that Drake finds
        invalid is only a warning there; a dynamic plant cannot be made of it,
        unless it is a link's that cannot move (welded to the world, directly
        or through welds and locked joints), which makes no dynamics. The
        plant keeps its warnings until this is called (make_design does last),
        so that a refused input is one line with no warning before it.

        Raises:
            RrArmError: ``needs_inertias``, and Drake finds an inertia of a
                link that can move not physically valid.
        """
        plant = self.plant()
        for warning in self._model_warnings if needs_inertias else ():
            if "inertia" not in warning.text.lower():
                continue
            link = element_at(self.source, warning.line, "link") if warning.in_model else None
            if link is not None and _welded_to_world(plant, link):
                continue
            whose = f"that of link {link!r}" if link is not None else "one"
            raise RrArmError(
                f"plant: dynamic needs physically valid inertias, and Drake finds {whose} of "
                f"{shown_text(self.source.name)} is not: {warning}"
            )
        show_model_warnings(self._model_warnings, name=self.source.name)

    def dynamic_plant(self, *, gravity, initial_joint_positions=None):
        """A finalized continuous-time MultibodyPlant of the arm, with dynamics and actuators.

        A model without actuators gets one per joint; a model with some must
        actuate every joint, in the order of the joints.

        Args:
            gravity: the gravity vector (m/s², world frame).
            initial_joint_positions: the plant's default θ, if given.

        Raises:
            RrArmError: the model has an inertia that is not physically valid,
                a joint without an actuator, or a joint that moves no mass
                or inertia (a singular mass matrix), naming it and its link.
        """
        self.show_warnings(needs_inertias=True)
        source = self.source
        plant = MultibodyPlant(time_step=0.0)
        model = self.add_to(plant)
        if plant.num_actuators() == 0:
            efforts = declared_efforts(source)
            # Before Finalize a joint's place in the positions is unknown; the
            # joints' own order is the file's, which the actuators then follow.
            for index in plant.GetJointIndices(model):
                joint = plant.get_joint(index)
                if joint.num_positions():
                    # The effort limit the file declares for the joint, if any.
                    plant.AddJointActuator(
                        f"{joint.name()}_actuator",
                        joint,
                        efforts.get(joint.name(), np.inf),
                    )
        plant.mutable_gravity_field().set_gravity_vector(gravity)
        finalize(plant, source=source)
        check_arm_plant(plant, source=source)
        n = plant.num_velocities()
        if plant.num_actuated_dofs() != n or not np.array_equal(
            plant.MakeActuationMatrix(), np.eye(n)
        ):
            raise RrArmError(
                f"plant: dynamic needs one actuator per joint of {source.name}, in the joints' "
                f"order; it has {plant.num_actuated_dofs()} for {n} joints"
            )
        context = plant.CreateDefaultContext()
        if initial_joint_positions is not None:
            plant.SetDefaultPositions(np.asarray(initial_joint_positions, dtype=float))
            plant.SetPositions(context, np.asarray(initial_joint_positions, dtype=float))
        values, vectors = np.linalg.eigh(plant.CalcMassMatrix(context))
        if values[0] <= 1e-12:
            raise _massless_error(plant, vectors[:, 0], name=source.name)
        return plant

    def torque_limits(self, limits, plant):
        """The torque limits (one per joint of ``plant``) that ``dynamics.torque_limits`` gives.

        Args:
            limits: the checked field: None (no limits), one limit per joint
                (N·m or N), or "urdf" for the model's effort limits.
            plant: the arm's dynamic plant (dynamic_plant).

        Raises:
            RrArmError: limits of the wrong count, or "urdf" for a model
                whose joints give no effort limit.
        """
        if limits is None:
            return None
        n = plant.num_velocities()
        if limits != "urdf":
            if len(limits) != n:
                raise RrArmError(
                    f"dynamics.torque_limits: must hold one limit per joint ({n}), "
                    f"got {len(limits)}"
                )
            return np.array(limits, dtype=float)
        efforts = plant.GetEffortUpperLimits()
        if not np.isfinite(efforts).all():
            names = [joint.name() for joint in moving_joints(plant)]
            missing = [
                name for name, value in zip(names, efforts, strict=True) if not value < np.inf
            ]
            raise RrArmError(
                f"dynamics.torque_limits: urdf needs an effort limit on every joint of the "
                f"model; {', '.join(missing)} have none"
            )
        return np.asarray(efforts, dtype=float)

    def default_home(self):
        """The home pose when ``home`` is null: None, the plant's default positions."""
        return None

    def kinematics(self):
        """The arm's ArmKinematics for its task, with its home pose checked; made once.

        Raises:
            RrArmError: naming the arm field at fault: a model that does not
                load, an unknown frame, more task coordinates than joints, a
                home of the wrong length or outside the joint limits.
        """
        if self._kinematics is None:
            self._kinematics = self._make_kinematics()
        return self._kinematics

    def _make_kinematics(self):
        config = self.config
        task = TaskSpace(config.task_coordinates)
        plant = self.plant()
        if not plant.HasFrameNamed(self.tool_frame_name):
            names = sorted(
                {plant.get_frame(FrameIndex(i)).name() for i in range(plant.num_frames())}
            )
            raise RrArmError(
                f"arm.end_effector_frame: {shown_text(config.model)} has no frame "
                f"{shown(config.end_effector_frame)}; its frames are {', '.join(names[:20])}"
            )
        n, m = plant.num_positions(), task.size
        if m > n:
            raise RrArmError(
                f"arm.task_coordinates: {m} coordinates {shown(list(task.coordinates))} are "
                f"more than the {n} joints of {shown_text(config.model)} can track"
            )
        home = self.default_home() if config.home is None else config.home
        if home is not None and len(home) != n:
            names = ", ".join(joint.name() for joint in moving_joints(plant))
            raise RrArmError(
                f"arm.home: must hold one position per joint, {n} for "
                f"{shown_text(config.model)} in this order: {names}; got {len(home)}"
            )
        if home is not None and not np.isfinite(np.asarray(home, dtype=float)).all():
            raise RrArmError(f"arm.home: must be finite, got {shown(list(home))}")
        kinematics = ArmKinematics(
            plant=plant,
            end_effector_frame=plant.GetFrameByName(self.tool_frame_name),
            task_coordinates=task,
            home=home,
            symbolic=self._symbolic_kinematics(),
        )
        joint = kinematics.limits_violation(kinematics.home_joint_positions)
        if joint is not None:
            raise RrArmError(
                f"arm.home[{joint}]: {kinematics.home_joint_positions[joint]:.6g} lies outside "
                f"{kinematics.joint_names[joint]}'s limits "
                f"[{kinematics.lower_limits[joint]:.6g}, {kinematics.upper_limits[joint]:.6g}]"
            )
        tool = kinematics.world_position(kinematics.home_joint_positions)
        if not (np.abs(tool) <= MAX_POINT_COORDINATE).all():
            raise RrArmError(
                f"arm.model: the tool of {shown_text(config.model)} at the home pose is at "
                f"{shown(tool.tolist())} m; every point must lie within ±"
                f"{MAX_POINT_COORDINATE:g} m of the world origin"
            )
        return kinematics

    def _symbolic_kinematics(self):
        """The arm's SymbolicKinematics if it is known without its plant; None to derive it."""
        return None

    def solve_joint_path(self, *, path, trajectory, design_path=None):
        """The nominal joint path along ``path`` (from the home pose's tracked point), checked.

        The minimum-motion solution at every millisecond and every knot
        (rr_arm.joint_path). ``trajectory`` is the TrajectoryConfig the path
        was made from; ``design_path`` the path's ξ(t) (None: the path).

        Raises:
            RrArmError: IK fails, or the path leaves the joint limits or the
                singularity margin (naming the time and the point).
        """
        return solve_joint_path(
            kinematics=self.kinematics(),
            path=path,
            knot_period=trajectory.knot_period,
            min_singular_value=self.config.min_singular_value,
            analytic=self._analytic_joint_path(path, trajectory),
            design_path=design_path,
        )

    def _analytic_joint_path(self, path, trajectory):
        """A closed-form joint path along ``path``, checked, if the arm has one; None to solve."""
        return None

    def simulated(self, *, plant_model=None, plant_link_lengths=None):
        """The simulated arm: this one, or ``plant_model``'s with the same joints.

        Raises:
            RrArmError: the keys are given for an arm that takes neither, or
                the simulated arm's joints are not this one's.
        """
        self.check_config(self.config, plant_link_lengths=plant_link_lengths)
        if plant_model is None:
            return self
        # The simulated arm starts where this one's home is (the shipped
        # 2R's comes from arm.home_bend, which another model does not take).
        home = list(self.kinematics().home_joint_positions)
        try:
            simulated = ArmModel(
                dataclasses.replace(
                    self.config, model=plant_model, link_lengths=None, home_bend=None, home=home
                )
            )
            names = tuple(joint.name() for joint in moving_joints(simulated.plant()))
        except RrArmError as e:
            # What is wrong with the simulated arm's file is plant_model's.
            raise RrArmError(re.sub(r"^arm\.model:", "plant_model:", str(e))) from None
        expected = self.kinematics().joint_names
        if names != expected:
            raise RrArmError(
                f"plant_model: must have the joints of arm.model {list(expected)}, "
                f"got {list(names)}"
            )
        return simulated

    def mismatched(self, scenario):
        """Scenario keys that run this arm's model mismatched (``rr-arm compare``), or None.

        A model file's arm: the scenario's own ``plant_model``, if it has one.
        """
        if scenario.plant_model is None:
            return None
        return {"plant_model": scenario.plant_model}

    def null_values(self):
        """What each of this arm's config keys left null means, for keys that a sweep varies."""
        return {}


def _welded_to_world(plant, link):
    """Whether the finalized ``plant``'s body named ``link`` cannot move (welded to the world)."""
    if not plant.HasBodyNamed(link):
        return False
    index = plant.GetBodyByName(link).index()
    return any(body.index() == index for body in plant.GetBodiesWeldedTo(plant.world_body()))


def _massless_error(plant, direction, *, name):
    """The RrArmError for a dynamic plant whose mass matrix is singular along ``direction``.

    The joint that moves most along the singular direction moves no mass
    or inertia: a link of mass 0 on a joint of its own (its inertia left
    out: rr_arm.plant_source.plant_source), carrying nothing that has any.
    """
    joint = moving_joints(plant)[int(np.argmax(np.abs(direction)))]
    moved = plant.GetBodiesKinematicallyAffectedBy([joint.index()])
    if sum(plant.get_body(index).default_mass() for index in moved) == 0.0:
        cause = "which has no mass, nor has anything it carries"
    else:
        cause = "which, with what it carries, has no inertia about the joint's axis"
    return RrArmError(
        f"plant: dynamic needs inertia in what each joint moves, and joint {joint.name()!r} of "
        f"{shown_text(name)} moves link {joint.child_body().name()!r}, {cause} (the mass "
        f"matrix is singular); give the link an <inertial>, or lock the joint (arm.locked_joints)"
    )
