"""The TVLQR controller: its config, the systems that evaluate a tracking law, and the block.

A law is data (rr_arm.laws.TrackingLaw: u = u0(t) − K(t) (x − x0(t)) − k0(t));
one builder, ``AddTrackingLaw``, turns it into Drake systems in either
implementation of rr_arm.law_systems (``controller.implementation``):
``leaf_system``, the TvlqrLaw LeafSystem, or ``compiled``, the same
trajectories in Drake's C++ systems. ``TvlqrController`` is those systems as
one Diagram. A fixed control rate is the same
wrapping for both: the law evaluated by time with its held parts switching
SWITCH_DELAY/2 *before* each knot (a sample at t_k sees the new knot even if
its time is an ulp early), followed by Drake's ZeroOrderHold on the command,
the reference and the measurement. Drake's Saturation after all of it
applies a joint speed limit.

Naming, across rr_arm: ``Add…`` adds to a DiagramBuilder and returns what it
added; ``Make…`` returns a new system or diagram; plain snake_case names are
functions on data (gains, paths, results).
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import Saturation, ZeroOrderHold

from rr_arm.errors import RrArmError
from rr_arm.law_systems import AddCompiledLaw, JointErrorIntegral, TvlqrLaw
from rr_arm.laws import TrackingLaw, check_law_config, synthesize
from rr_arm.limits import MIN_CONTROL_PERIOD, shown

# How a law is computed: a Python LeafSystem, or Drake's C++ systems of the
# same trajectories.
IMPLEMENTATIONS = ("leaf_system", "compiled")
# The name AddTvlqrController gives its block unless told.
DEFAULT_CONTROLLER_NAME = "tvlqr_controller"
# What controller.implementation: null means, by where the law runs.
DEFAULT_IMPLEMENTATION = {"single run": "leaf_system", "sweep": "compiled"}


@dataclasses.dataclass
class ControllerConfig:
    # The m×m state weight, m the number of task coordinates (arm.
    # task_coordinates, in their order): 1/m² on positions, 1/rad² on
    # rotations; symmetric positive definite. null means I, which weighs an
    # error of 1 m like one of 1 rad (1 mm like 0.057°). The report does not
    # give Q; I is our choice.
    Q: list[list[float]] | None = None
    # The n×n command weight (s²/rad²; for command: joint_torque 1/(N·m)²),
    # n the number of joints; symmetric positive definite. null means I.
    R: list[list[float]] | None = None
    # What the law commands: joint_velocity (the joint velocities, to the
    # integrator whose θ_d the arm follows; on the dynamic plant through
    # Drake's inverse-dynamics servo) or joint_torque (the joint torques
    # themselves, to the dynamic plant's actuation: TVLQR on the arm's
    # dynamics from the joint state [θ, θ̇], rr_arm.torque_law; needs
    # plant: dynamic and reference: continuous, and no max_joint_speed).
    command: str = "joint_velocity"
    # A torque law's weight on each joint's velocity error (s²/rad²); its
    # weight on the joint positions is Q carried into joint space, Jᵀ Q J.
    # Allowed range [1e-12, 1e12].
    velocity_weight: float = 0.01
    # A torque law's integral action: the weight (1/(rad·s)²) on each joint's
    # z = ∫(θ − θ̄) dt, which the law then feeds back too, so that it holds a
    # mismatched arm against gravity; integration stops while a torque limit
    # binds (anti-windup); with synthesis: knot_lqr. null means none.
    # Allowed range [1e-12, 1e12].
    integral_weight: float | None = None
    # The linear model the gains design for: report, kinematic or discrete
    # (see rr_arm.gains.knot_lqr).
    design_model: str = "report"
    # What the controller tracks: knots (hold the next knot, the report) or
    # continuous (the path p(t) itself). rr_arm.laws.LAWS holds the valid
    # combinations of reference, feedforward and synthesis.
    reference: str = "knots"
    # Add the nominal joint velocity u_ff(t) = J(θ̄(t))⁺ ṗ(t); needs
    # reference: continuous.
    feedforward: bool = False
    # How the gains are made, one of rr_arm.laws.SYNTHESES: knot_lqr (Drake's
    # LQR at every knot, held over each knot interval) or finite_horizon
    # (Drake's finite-horizon LQR along p(t); needs reference: continuous).
    synthesis: str = "knot_lqr"
    # The finite-horizon final cost, m×m symmetric positive semidefinite
    # (1/m²); null means the goal's infinite-horizon cost-to-go.
    Qf: list[list[float]] | None = None
    # The largest joint speed |u_i| the arm accepts (rad/s or m/s), applied by
    # a Drake Saturation block: one number for every joint, one per joint, or
    # urdf for the velocity limits the model's joints declare. null means
    # unlimited.
    max_joint_speed: list[float] | float | str | None = None
    # How the law is computed: leaf_system (the law's Python LeafSystem) or
    # compiled (the same law from the same gains in Drake's C++ systems, with
    # Python only at knot switches). null means leaf_system for a single run
    # and compiled inside a sweep.
    implementation: str | None = None
    # The controller's sample period T (s): at each t_n = n·T it reads the
    # measurement and sets a command held until t_{n+1}; it must divide
    # trajectory.knot_period. null means the law acts continuously (the
    # report).
    control_period: float | None = None


def check_controller_config(config, *, knot_period):
    """Raises RrArmError naming the first of the block's fields that is out of range.

    The block's own fields: the implementation, the joint speed limit, a
    control period that divides ``knot_period``. The law's (the weights, the
    design model, the combination of reference, feedforward and synthesis)
    are rr_arm.laws.check_law_config's, which the synthesis calls.
    """
    if config.implementation is not None and config.implementation not in IMPLEMENTATIONS:
        raise RrArmError(
            f"controller.implementation: must be null or one of {', '.join(IMPLEMENTATIONS)}, "
            f"got {shown(config.implementation)}"
        )
    check_max_joint_speed(config.max_joint_speed)
    check_control_period(config.control_period, knot_period=knot_period)


def check_max_joint_speed(limit, *, num_joints=None):
    """Raises unless the joint speed limit is None, urdf, or positive and finite (one per joint)."""
    if limit is None or limit == "urdf":
        return
    if isinstance(limit, str):
        raise RrArmError(
            f"controller.max_joint_speed: must be a number, a list of numbers or urdf, "
            f"got {shown(limit)}"
        )
    values = limit if isinstance(limit, list) else [limit]
    for value in values:
        if not 0.0 < value < math.inf:
            raise RrArmError(
                f"controller.max_joint_speed: must be positive and finite, got {shown(limit)}"
            )
    if isinstance(limit, list) and num_joints is not None and len(limit) != num_joints:
        raise RrArmError(
            f"controller.max_joint_speed: must hold one limit per joint ({num_joints}), "
            f"got {len(limit)}"
        )


def joint_speed_limits(limit, num_joints):
    """The checked, resolved max_joint_speed as one limit per joint, or None."""
    if limit is None:
        return None
    return np.broadcast_to(np.asarray(limit, dtype=float), (num_joints,)).copy()


def check_control_period(period, *, knot_period):
    """Raises unless ``period`` is None or at least MIN_CONTROL_PERIOD and divides ``knot_period``.

    Dividing the knot period puts a control sample on every knot, where the
    held gain changes.
    """
    if period is None:
        return
    if isinstance(period, bool) or not isinstance(period, (int, float)):
        raise RrArmError(
            f"controller.control_period: must be null or a number of seconds, got {shown(period)}"
        )
    if not (math.isfinite(period) and period > 0.0):
        raise RrArmError(
            f"controller.control_period: must be null or positive and finite (s), got {period}"
        )
    if period < MIN_CONTROL_PERIOD:
        raise RrArmError(
            f"controller.control_period: must be at least {MIN_CONTROL_PERIOD:g} s, "
            f"got {float(period)!r}"
        )
    count = knot_period / period
    if count < 1.0 - 1e-9 or abs(count - round(count)) > 1e-9 * count:
        raise RrArmError(
            f"controller.control_period: must divide trajectory.knot_period ({knot_period:g} s) "
            f"a whole number of times, got {float(period)!r} s ({count:.12g} per knot period)",
            field=("controller.control_period", "trajectory.knot_period"),
        )


def resolved_implementation(config, *, where="single run"):
    """The implementation a ControllerConfig asks for, null resolved for ``where`` it runs.

    The one place that says what ``implementation: null`` means: leaf_system
    for a single run, compiled inside a sweep (DEFAULT_IMPLEMENTATION).
    """
    return config.implementation or DEFAULT_IMPLEMENTATION[where]


@dataclasses.dataclass
class TrackingLawPorts:
    """The ports of a tracking law's systems in a builder, as AddTrackingLaw returns them.

    Attributes:
        law: the TrackingLaw.
        implementation: leaf_system or compiled.
        control_period: T (s), or None for a law applied continuously.
        ee_position: the input ports that read the measured x (the law's,
            and a sampled law's measurement hold): connect each.
        joint_velocity_command: the output port of u.
        reference: the output port of what the law drives x towards.
        measurement: a sampled law's output port of y_n, or None.
        joint_torque_applied: a torque law with integral action's input
            port of the torque the plant received (its anti-windup,
            JointErrorIntegral), or None: connect it.
        error_integral: that law's JointErrorIntegral, or None.
    """

    law: TrackingLaw
    implementation: str
    control_period: float | None
    ee_position: list
    joint_velocity_command: OutputPort
    reference: OutputPort
    measurement: OutputPort | None = None
    joint_torque_applied: object = None
    error_integral: object = None

    @property
    def schedule(self):
        """The law's KnotSchedule (knot times, points, gains)."""
        return self.law.schedule


def AddTrackingLaw(*, builder, law, config, name):
    """Adds a tracking law's systems to ``builder``: the one builder of the block.

    The law is the TvlqrLaw LeafSystem, or with ``implementation: compiled``
    the C++ systems of AddCompiledLaw, of the same TrackingLaw. With a
    ``control_period`` T the law is sampled: at each t_n = n·T Drake's
    ZeroOrderHold samples the command u_n = law(t_n, y_n) for the
    measurement y_n, the reference and y_n itself, and holds them until
    t_{n+1}. Drake's Saturation after it applies ``max_joint_speed``. The
    systems go straight into ``builder``: each level of diagram nesting
    costs time at every derivative evaluation. TvlqrController is the same
    systems as one Diagram.

    Args:
        builder: a DiagramBuilder.
        law: the TrackingLaw (rr_arm.laws.synthesize makes one).
        config: the ControllerConfig, checked (check_controller_config): its
            implementation, control period and joint speed limit.
        name: the name of the law's system, and the prefix of the others'.

    Returns:
        The TrackingLawPorts.
    """
    implementation = resolved_implementation(config)
    period = config.control_period
    m, n = law.task.signal_size, law.num_joints
    if implementation == "compiled":
        ee_position, command, reference = AddCompiledLaw(
            builder=builder, law=law, name=name, sampled=period is not None
        )
    else:
        # Sampled, the law is evaluated by time (its held parts switching
        # just before each knot); else its knot interval is discrete state.
        system = builder.AddNamedSystem(
            name, TvlqrLaw(law=law if period is None else law.sampled())
        )
        ee_position = system.get_ee_position_input_port()
        command = system.get_joint_velocity_command_output_port()
        reference = system.get_reference_output_port()
    ports = TrackingLawPorts(law, implementation, period, [ee_position], command, reference)
    integral = None
    if getattr(law.task, "integral", False):
        # The law reads [θ, θ̇, z]; the block reads [θ, θ̇] and integrates,
        # continuously or, sampled, at each sample.
        integral = builder.AddNamedSystem(
            f"{name}_error_integral",
            JointErrorIntegral(
                joint_path=law.x0.Block(0, 0, law.num_joints, 1), time_period=period
            ),
        )
        builder.Connect(integral.GetOutputPort("joint_state_and_integral"), ee_position)
        ports.ee_position = [integral.GetInputPort("joint_state")]
        ports.joint_torque_applied = integral.GetInputPort("joint_torque_applied")
        ports.error_integral = integral
    if period is not None:
        holds = {}
        for held, size in (("command", n), ("reference", m), ("measurement", m)):
            holds[held] = builder.AddNamedSystem(f"{name}_{held}_hold", ZeroOrderHold(period, size))
        builder.Connect(command, holds["command"].get_input_port())
        builder.Connect(reference, holds["reference"].get_input_port())
        if integral is None:
            ports.ee_position.append(holds["measurement"].get_input_port())
        else:
            # y_n is what the law read: [θ, θ̇] and the sum z_n.
            builder.Connect(
                integral.GetOutputPort("joint_state_and_integral"),
                holds["measurement"].get_input_port(),
            )
        ports.joint_velocity_command = holds["command"].get_output_port()
        ports.reference = holds["reference"].get_output_port()
        ports.measurement = holds["measurement"].get_output_port()
    if integral is not None:
        # The command the plant is sent, for the integral's anti-windup.
        builder.Connect(ports.joint_velocity_command, integral.GetInputPort("joint_torque_command"))
    if config.max_joint_speed is not None:
        limit = joint_speed_limits(config.max_joint_speed, n)
        saturation = builder.AddNamedSystem(f"{name}_joint_speed_limit", Saturation(-limit, limit))
        builder.Connect(ports.joint_velocity_command, saturation.get_input_port())
        ports.joint_velocity_command = saturation.get_output_port()
    return ports


class TvlqrController(Diagram):
    """The TVLQR block: a tracking law, sampled if asked, then the joint speed limit if any.

    The systems of AddTrackingLaw, as one Diagram: the TvlqrLaw LeafSystem,
    or with ``implementation: compiled`` Drake's C++ systems, of the same
    TrackingLaw; sampled at ``control_period`` by Drake's ZeroOrderHold if
    asked, and limited by Drake's Saturation.

    .. pydrake_system::

        name: TvlqrController
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference
        - measurement

    - ``ee_position``: the tool's measured signal x (rr_arm.task.TaskSpace:
      the tracked positions in m, then a pose task's quaternion).
    - ``joint_velocity_command``: u (rad/s or m/s, one per joint), after
      Drake's Saturation at ``config.max_joint_speed`` when one is set; direct
      feedthrough of ``ee_position`` unless sampled.
    - ``reference``: the signal the law drives x towards: the held knot's
      or p(t)'s (at t_n, when sampled); not direct feedthrough.
    - ``measurement``: only when sampled: y_n, the input the command was
      computed from.

    A law on the arm's dynamics (``command: joint_torque``, rr_arm.torque_law)
    reads ``joint_state`` [θ, θ̇] and commands ``joint_torque_command``; with
    integral action it also reads ``joint_torque_applied``, the torque the
    plant received, which stops the integral while a limit binds.

    Args:
        law: the TrackingLaw (rr_arm.laws.synthesize makes one).
        config: the ControllerConfig, checked (check_controller_config): its
            implementation, control period and joint speed limit.

    Raises:
        TypeError: ``law`` is not a TrackingLaw or ``config`` not a
            ControllerConfig.

    Attributes:
        law: the TrackingLaw.
        implementation: leaf_system or compiled.
        control_period: T (s), or None for a law applied continuously.
    """

    def __init__(self, *, law, config):
        for argument, value, expected, example in (
            ("law", law, TrackingLaw, "design.law"),
            ("config", config, ControllerConfig, "design.controller"),
        ):
            if not isinstance(value, expected):
                raise TypeError(
                    f"TvlqrController: {argument} must be a {expected.__name__} (e.g. "
                    f"{example} of rr_arm.make_design), got {type(value).__name__}"
                )
        super().__init__()
        builder = DiagramBuilder()
        ports = AddTrackingLaw(builder=builder, law=law, config=config, name="law")
        self.law = law
        self.implementation = ports.implementation
        self.control_period = ports.control_period
        first, *others = ports.ee_position
        # A law with integral action reads [θ, θ̇] and integrates the rest.
        signal = law.signal_name if ports.error_integral is None else "joint_state"
        builder.ExportInput(first, signal)
        for port in others:
            builder.ConnectInput(signal, port)
        if ports.joint_torque_applied is not None:
            builder.ExportInput(ports.joint_torque_applied, "joint_torque_applied")
        builder.ExportOutput(ports.joint_velocity_command, law.command_name)
        builder.ExportOutput(ports.reference, "reference")
        if ports.measurement is not None:
            builder.ExportOutput(ports.measurement, "measurement")
        builder.BuildInto(self)

    @property
    def schedule(self):
        """The law's KnotSchedule (knot times, points, gains)."""
        return self.law.schedule

    @property
    def knot_times(self):
        return self.law.schedule.times

    def get_ee_position_input_port(self):
        return self.GetInputPort("ee_position")

    def get_joint_velocity_command_output_port(self):
        return self.GetOutputPort("joint_velocity_command")

    def get_reference_output_port(self):
        return self.GetOutputPort("reference")

    def get_measurement_output_port(self):
        """y_n, the measurement of the last sample; only for a sampled controller."""
        return self.GetOutputPort("measurement")


def AddTvlqrController(
    *,
    builder,
    plant,
    end_effector_frame,
    task_coordinates,
    path,
    config,
    knot_period,
    home=None,
    min_singular_value=0.01,
    name=None,
):
    """Adds a TvlqrController for your own arm to your DiagramBuilder and returns it.

    Connect its ports; nothing else of rr_arm is needed in the diagram:

    - input ``ee_position``: the measured task coordinates of the tracked
      point (m), from your arm;
    - output ``joint_velocity_command``: u (rad/s), for an Integrator, a
      velocity-controlled arm, or a joint-level controller's desired state;
    - output ``reference``: what the law drives the point towards (m), for
      logging.

    The nominal joint path θ̄(t) along ``path`` follows the minimum-norm
    joint velocity on ``plant`` from ``home`` (see rr_arm.joint_path), and is
    checked against the joint limits and the singularity margin
    ``min_singular_value``; the config and the gains are checked as a
    scenario's are.

    Args:
        builder: a DiagramBuilder.
        plant: a finalized MultibodyPlant of the arm alone: the controller's
            model (it need not be, and usually is not, in ``builder``).
        end_effector_frame: the Frame of ``plant`` whose origin is tracked.
        task_coordinates: which world coordinates of it, e.g. ["x", "z"].
        path: p(t), an m×1 trajectory from t = 0 that starts at the tracked
            point of ``home``.
        config: a ControllerConfig; it is checked here.
        knot_period: time between knots (s); must divide the path's duration.
        home: the joint positions at which ``path`` starts; None for the
            plant's default positions.
        min_singular_value: the smallest singular value the task Jacobian may
            have along the nominal joint path.
        name: the name of the added system; None for DEFAULT_CONTROLLER_NAME,
            numbered (``_2``, ``_3`` …) when the builder has one already.

    Raises:
        RrArmError: naming what is wrong with the arguments: bounds as a
            scenario's (the path's duration, the knot period and count), a
            home that is not finite, a margin outside (0, 1000], a name the
            builder has.
    """
    from rr_arm.joint_path import solve_joint_path
    from rr_arm.kinematics import ArmKinematics
    from rr_arm.task import TaskSpace

    _check_arguments(builder, plant, end_effector_frame, path, config, knot_period, home)
    _check_bounds(path, knot_period, home, min_singular_value)
    name = _free_name(builder, name or DEFAULT_CONTROLLER_NAME)
    if not TaskSpace(task_coordinates).tracks_point_only:
        raise RrArmError(
            f"task_coordinates: AddTvlqrController tracks positions, got "
            f"{shown(list(task_coordinates))}; for a pose task make a Design "
            f"(rr_arm.make_design) and add TvlqrController(law=design.law, "
            f"config=design.controller)"
        )
    kinematics = ArmKinematics(
        plant=plant,
        end_effector_frame=end_effector_frame,
        task_coordinates=TaskSpace(task_coordinates),
        home=home,
    )
    check_controller_config(config, knot_period=knot_period)
    # Before the joint path, which for a spatial arm takes seconds.
    check_law_config(
        config,
        num_task_coordinates=kinematics.num_task_coordinates,
        num_joints=kinematics.num_joints,
    )
    joint_path = solve_joint_path(
        kinematics=kinematics,
        path=path,
        knot_period=knot_period,
        min_singular_value=min_singular_value,
    )
    law = synthesize(
        config, path=path, kinematics=kinematics, joint_path=joint_path, knot_period=knot_period
    )
    return builder.AddNamedSystem(name, TvlqrController(law=law, config=config))


def _free_name(builder, name):
    """``name``, or for the default one a numbered one no system of ``builder`` has yet."""
    taken = {system.get_name() for system in builder.GetSystems()}
    if name not in taken:
        return name
    if name != DEFAULT_CONTROLLER_NAME:
        raise RrArmError(
            f"name: the builder already has a system named {shown(name)}; pass another name="
        )
    count = 2
    while f"{name}_{count}" in taken:
        count += 1
    return f"{name}_{count}"


def _check_bounds(path, knot_period, home, min_singular_value):
    """Raises unless the path, knots, home and margin are within a scenario's bounds."""
    from rr_arm.trajectory import check_timing

    if home is not None and not np.isfinite(np.asarray(home, dtype=float)).all():
        raise RrArmError(f"home: must be finite, got {shown(list(home))}")
    if not 0.0 < min_singular_value <= 1e3:
        raise RrArmError(f"min_singular_value: must lie in (0, 1000], got {min_singular_value!r}")
    if path.start_time() != 0.0:
        raise RrArmError(f"path: must start at t = 0, got {path.start_time():g} s")
    check_timing(
        float(path.end_time()), float(knot_period), names=("path's duration", "knot_period")
    )


def _check_arguments(builder, plant, end_effector_frame, path, config, knot_period, home):
    """Raises TypeError naming the first of AddTvlqrController's arguments of the wrong kind."""
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import Frame
    from pydrake.trajectories import Trajectory

    def refuse(argument, expected, value):
        raise TypeError(
            f"AddTvlqrController: {argument} must be {expected}, got {type(value).__name__}"
        )

    if not isinstance(builder, DiagramBuilder):
        refuse("builder", "a DiagramBuilder", builder)
    if not isinstance(plant, MultibodyPlant):
        refuse("plant", "a finalized MultibodyPlant of the arm", plant)
    if not isinstance(end_effector_frame, Frame):
        refuse(
            "end_effector_frame",
            "a Frame of plant (e.g. plant.GetFrameByName(...))",
            end_effector_frame,
        )
    if not isinstance(path, Trajectory):
        refuse("path", "a Drake Trajectory, e.g. a PiecewisePolynomial", path)
    if not isinstance(config, ControllerConfig):
        refuse("config", "a ControllerConfig", config)
    if isinstance(knot_period, bool) or not isinstance(knot_period, (int, float)):
        refuse("knot_period", "a number of seconds", knot_period)
    if home is not None and (isinstance(home, str) or not np.iterable(home)):
        refuse("home", "None or one position per joint", home)
    if not plant.is_finalized():
        raise RrArmError(
            "plant: must be finalized (plant.Finalize()) before the controller is added"
        )
    if end_effector_frame.GetParentPlant() is not plant:
        raise RrArmError(
            f"end_effector_frame: {shown(end_effector_frame.name())} is a frame of another plant"
        )
    if home is not None and len(home) != plant.num_positions():
        raise RrArmError(
            f"home: must hold one position per joint of plant ({plant.num_positions()}), "
            f"got {len(home)}"
        )
    if not (math.isfinite(knot_period) and knot_period > 0.0):
        raise RrArmError(f"knot_period: must be positive and finite (s), got {knot_period!r}")
