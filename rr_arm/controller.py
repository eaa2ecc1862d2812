"""The TVLQR controller: its config, one LeafSystem per control law, and the block around them.

The laws, each a small system built from gains made once (rr_arm.gains):

- ``HeldKnotLaw``, the report's: over [t_k, t_{k+1}) it holds the next knot's
  point x̄_{k+1} = p(t_{k+1}) and its LQR gain K_{k+1}, and commands
  u = −K_{k+1} (x − x̄_{k+1});
- ``PathLaw``: the same held gains, tracking the path itself,
  u = u_ff(t) − K_{k+1} (x − p(t)), with u_ff the nominal joint velocity or 0;
- ``FiniteHorizonLaw``: Drake's finite-horizon LQR,
  u = u0(t) − K(t) (x − x0(t)) − k0(t), x0 = p.

``LAWS`` says which law each valid (reference, feedforward, synthesis)
combination of ControllerConfig is, and is the one place that says so.
``TvlqrController`` is the Diagram a user adds: the law, and Drake's
Saturation when joint speeds are limited.

Naming, across rr_arm: ``Add…`` adds to a DiagramBuilder and returns what it
added; ``Make…`` returns a new system or diagram; plain snake_case names are
functions on data (gains, paths, results).

This module must not use ``from __future__ import annotations``: the scenario
loader reads ControllerConfig's field types at run time.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Saturation

from rr_arm.errors import RrArmError, SimulationError
from rr_arm.gains import (
    NominalJointVelocity,
    check_design,
    finite_horizon_lqr,
    held_trajectories,
    make_finite_horizon_schedule,
    make_knot_schedule,
)

# What the law drives the tip towards: the held knot (the report), or p(t).
REFERENCES = ("knots", "continuous")
# How the gains are made: Drake's LQR per knot, or Drake's finite-horizon LQR.
SYNTHESES = ("knot_lqr", "finite_horizon")


@dataclasses.dataclass
class ControllerConfig:
    # The m×m state weight (1/m²), m the number of task coordinates; symmetric
    # positive definite. null means I. The report does not give Q; I is our
    # choice.
    Q: list[list[float]] | None = None
    # The n×n command weight (s²/rad²), n the number of joints; symmetric
    # positive definite. null means I.
    R: list[list[float]] | None = None
    # The linear model the gains design for: report, kinematic or discrete
    # (see rr_arm.gains.knot_lqr).
    design_model: str = "report"
    # What the controller tracks: knots (hold the next knot, the report) or
    # continuous (the path p(t) itself).
    reference: str = "knots"
    # Add the nominal joint velocity u_ff(t) = J(θ̄(t))⁺ ṗ(t); needs
    # reference: continuous.
    feedforward: bool = False
    # How the gains are made: knot_lqr (Drake's LQR at every knot, held over
    # each knot interval) or finite_horizon (Drake's finite-horizon LQR along
    # p(t); needs reference: continuous).
    synthesis: str = "knot_lqr"
    # The finite-horizon final cost, m×m symmetric positive semidefinite
    # (1/m²); null means the goal's infinite-horizon cost-to-go.
    Qf: list[list[float]] | None = None
    # The largest joint speed |u_i| the arm accepts (rad/s or m/s), applied by
    # a Drake Saturation block; null means unlimited.
    max_joint_speed: float | None = None


def _check_matrix(name, matrix, size, what, *, definite):
    try:
        M = np.array(matrix, dtype=float)
    except (TypeError, ValueError):
        raise RrArmError(f"{name}: must be a {size}×{size} matrix of numbers") from None
    if M.shape != (size, size):
        raise RrArmError(f"{name}: must be {size}×{size} ({what}), got shape {M.shape}")
    if not np.isfinite(M).all():
        raise RrArmError(f"{name}: must be finite")
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise RrArmError(f"{name}: must be symmetric, got {M.tolist()}")
    smallest = np.linalg.eigvalsh(M).min()
    if definite and smallest <= 0.0:
        raise RrArmError(
            f"{name}: must be positive definite (smallest eigenvalue > 0), "
            f"smallest eigenvalue is {smallest:.6g}"
        )
    if not definite and smallest < -1e-12 * max(1.0, np.abs(M).max()):
        raise RrArmError(
            f"{name}: must be positive semidefinite (eigenvalues ≥ 0), "
            f"smallest eigenvalue is {smallest:.6g}"
        )
    return M


def weights(config, *, num_task_coordinates, num_joints):
    """Q (m×m) and R (n×n) of a checked ControllerConfig, as arrays (I where null)."""
    Q = np.eye(num_task_coordinates) if config.Q is None else np.array(config.Q, dtype=float)
    R = np.eye(num_joints) if config.R is None else np.array(config.R, dtype=float)
    return Q, R


def check_controller_config(config, *, num_task_coordinates, num_joints):
    """Raises RrArmError naming the first controller field that is out of range.

    Q and Qf must be m×m and R n×n for an arm with m task coordinates and n
    joints; the combination of reference, feedforward and synthesis must be
    one of LAWS.
    """
    m, n = num_task_coordinates, num_joints
    tracked = f"one row and column per task coordinate, {m} here"
    Q = np.eye(m)
    if config.Q is not None:
        Q = _check_matrix("controller.Q", config.Q, m, tracked, definite=False)
    if config.R is not None:
        _check_matrix(
            "controller.R", config.R, n, f"one row and column per joint, {n} here", definite=True
        )
    if config.Qf is not None:
        _check_matrix("controller.Qf", config.Qf, m, tracked, definite=False)
    check_design(Q=Q, design_model=config.design_model)
    check_combination(config)
    if config.max_joint_speed is not None and not 0.0 < config.max_joint_speed < math.inf:
        raise RrArmError(
            f"controller.max_joint_speed: must be positive and finite, got {config.max_joint_speed}"
        )


def check_combination(config):
    """Raises unless reference, feedforward and synthesis name one of LAWS."""
    if config.reference not in REFERENCES:
        raise RrArmError(
            f"controller.reference: must be one of {', '.join(REFERENCES)}, "
            f"got {config.reference!r}"
        )
    if config.synthesis not in SYNTHESES:
        raise RrArmError(
            f"controller.synthesis: must be one of {', '.join(SYNTHESES)}, got {config.synthesis!r}"
        )
    if not isinstance(config.feedforward, bool):
        raise RrArmError(
            f"controller.feedforward: must be true or false, got {config.feedforward!r}"
        )
    if (config.reference, config.feedforward, config.synthesis) in LAWS:
        return
    if config.feedforward:
        raise RrArmError(
            "controller.feedforward: true needs controller.reference: continuous "
            "(a held knot has no nominal velocity to feed forward), got reference: knots"
        )
    raise RrArmError(
        "controller.synthesis: finite_horizon tracks x0(t) = p(t) and needs "
        "controller.reference: continuous, got reference: knots"
    )


class _HeldGainLaw(LeafSystem):
    """What the per-knot laws share: the held knot as discrete state, switched at knot times.

    The held knot is discrete state: the point x̄ (m) then the gain K (n·m,
    row-major). A periodic discrete update at the knot times (and an
    initialization event from the start time) switches it, so a switch lands
    exactly on a step boundary rather than inside an integrator step. As with
    any Drake discrete update, a logger that publishes at t_k itself sees the
    value held just before the switch.
    """

    def __init__(self, *, schedule):
        super().__init__()
        self.schedule = schedule
        m = schedule.points.shape[1]
        n = schedule.gains.shape[1]
        self._m, self._n = m, n
        self._ee_position_input_port = self.DeclareVectorInputPort("ee_position", m)
        self._held_index = self.DeclareDiscreteState(self._HeldKnotState(1))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=schedule.knot_period, offset_sec=0.0, update=self._HoldNextKnot
        )
        self.DeclareInitializationDiscreteUpdateEvent(update=self._HoldNextKnot)
        self._joint_velocity_command_output_port = self.DeclareVectorOutputPort(
            "joint_velocity_command",
            n,
            self._CalcJointVelocityCommand,
            prerequisites_of_calc={
                self.input_port_ticket(self._ee_position_input_port.get_index()),
                self.xd_ticket(),
                self.time_ticket(),
            },
        )
        self._reference_output_port = self.DeclareVectorOutputPort(
            "reference", m, self._CalcReference, prerequisites_of_calc={self._reference_ticket()}
        )

    def get_ee_position_input_port(self):
        return self._ee_position_input_port

    def get_joint_velocity_command_output_port(self):
        return self._joint_velocity_command_output_port

    def get_reference_output_port(self):
        return self._reference_output_port

    def _HeldKnotState(self, index):
        return np.concatenate([self.schedule.points[index], self.schedule.gains[index].ravel()])

    def _HoldNextKnot(self, context, discrete_state):
        index = self.schedule.held_index(context.get_time())
        discrete_state.set_value(self._held_index, self._HeldKnotState(index))

    def _held(self, context):
        held = context.get_discrete_state(self._held_index).value()
        return held[: self._m], held[self._m :].reshape(self._n, self._m)

    def _measured(self, context):
        x = self._ee_position_input_port.Eval(context)
        if not np.isfinite(x).all():
            # Drake's error control would shrink its step forever on NaN.
            raise SimulationError(
                f"simulation failed at t = {context.get_time():.6g} s: "
                f"the ee_position input is not finite ({x})"
            )
        return x


class HeldKnotLaw(_HeldGainLaw):
    """The report's law: u = −K_{k+1} (x − x̄_{k+1}) over [t_k, t_{k+1}).

    .. pydrake_system::

        name: HeldKnotLaw
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference

    The gains are Drake's ``LinearQuadraticRegulator`` at every knot
    (rr_arm.gains.make_knot_schedule), linearized at the knot's nominal joint
    positions; after the last knot the block holds the goal with the last
    gain.

    - ``ee_position``: the measured tracked point x (m, the task coordinates).
    - ``joint_velocity_command``: u (rad/s or m/s, one per joint); direct
      feedthrough of ``ee_position``.
    - ``reference``: the held knot's point x̄_{k+1} (m); not direct feedthrough.

    Args:
        schedule: the KnotSchedule.
    """

    def _reference_ticket(self):
        return self.xd_ticket()

    def _CalcJointVelocityCommand(self, context, output):
        x = self._measured(context)
        x_bar, K = self._held(context)
        output.SetFromVector(-K @ (x - x_bar))

    def _CalcReference(self, context, output):
        output.SetFromVector(self._held(context)[0])


class PathLaw(_HeldGainLaw):
    """The path itself with the held knot's gain: u = u_ff(t) − K_{k+1} (x − p(t)).

    .. pydrake_system::

        name: PathLaw
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference

    The gain is held per knot as in HeldKnotLaw, not interpolated.

    - ``reference``: p(t) (m); not direct feedthrough.

    Args:
        schedule: the KnotSchedule.
        path: p(t) (m).
        feedforward: u_ff, with ``value(t)`` in rad/s (e.g. the
            NominalJointVelocity); None for none.
    """

    def __init__(self, *, schedule, path, feedforward):
        self._path = path
        self._feedforward = feedforward
        super().__init__(schedule=schedule)

    def _reference_ticket(self):
        return self.time_ticket()

    def _CalcJointVelocityCommand(self, context, output):
        x = self._measured(context)
        t = context.get_time()
        _, K = self._held(context)
        u = -K @ (x - self._path.value(t)[:, 0])
        if self._feedforward is not None:
            u = u + self._feedforward.value(t)
        output.SetFromVector(u)

    def _CalcReference(self, context, output):
        output.SetFromVector(self._path.value(context.get_time())[:, 0])


class FiniteHorizonLaw(LeafSystem):
    """Drake's finite-horizon LQR: u = u0(t) − K(t) (x − x0(t)) − k0(t), with x0 = p.

    .. pydrake_system::

        name: FiniteHorizonLaw
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference

    The block holds no state. See rr_arm.gains.finite_horizon_lqr.

    - ``reference``: x0(t) = p(t) (m); not direct feedthrough.

    Args:
        result: Drake's FiniteHorizonLinearQuadraticRegulatorResult.
        schedule: the KnotSchedule of K(t) sampled at the knots (for the
            closed-loop rates).
    """

    def __init__(self, *, result, schedule):
        super().__init__()
        self.result = result
        self.schedule = schedule
        self._K, self._k0 = held_trajectories(result)
        m, n = schedule.points.shape[1], schedule.gains.shape[1]
        self._ee_position_input_port = self.DeclareVectorInputPort("ee_position", m)
        self._joint_velocity_command_output_port = self.DeclareVectorOutputPort(
            "joint_velocity_command",
            n,
            self._CalcJointVelocityCommand,
            prerequisites_of_calc={
                self.input_port_ticket(self._ee_position_input_port.get_index()),
                self.time_ticket(),
            },
        )
        self._reference_output_port = self.DeclareVectorOutputPort(
            "reference", m, self._CalcReference, prerequisites_of_calc={self.time_ticket()}
        )

    def get_ee_position_input_port(self):
        return self._ee_position_input_port

    def get_joint_velocity_command_output_port(self):
        return self._joint_velocity_command_output_port

    def get_reference_output_port(self):
        return self._reference_output_port

    def _CalcJointVelocityCommand(self, context, output):
        x = self._ee_position_input_port.Eval(context)
        t = context.get_time()
        if not np.isfinite(x).all():
            raise SimulationError(
                f"simulation failed at t = {t:.6g} s: the ee_position input is not finite ({x})"
            )
        result = self.result
        u = (
            result.u0.value(t)[:, 0]
            - self._K.value(t) @ (x - result.x0.value(t)[:, 0])
            - self._k0.value(t)[:, 0]
        )
        output.SetFromVector(u)

    def _CalcReference(self, context, output):
        output.SetFromVector(self.result.x0.value(context.get_time())[:, 0])


def _held_knot_law(config, design):
    return HeldKnotLaw(schedule=make_knot_schedule(**design, design_model=config.design_model))


def _path_law(config, design):
    feedforward = None
    if config.feedforward:
        feedforward = NominalJointVelocity(
            path=design["path"], kinematics=design["kinematics"], joint_path=design["joint_path"]
        )
    return PathLaw(
        schedule=make_knot_schedule(**design, design_model=config.design_model),
        path=design["path"],
        feedforward=feedforward,
    )


def _finite_horizon_law(config, design):
    result = finite_horizon_lqr(
        **design,
        Qf=None if config.Qf is None else np.array(config.Qf, dtype=float),
        design_model=config.design_model,
        feedforward=config.feedforward,
    )
    schedule = make_finite_horizon_schedule(
        result=result,
        path=design["path"],
        kinematics=design["kinematics"],
        joint_path=design["joint_path"],
        knot_period=design["knot_period"],
    )
    return FiniteHorizonLaw(result=result, schedule=schedule)


# (reference, feedforward, synthesis) → the function that builds the law:
# the valid combinations, defined once.
LAWS = {
    ("knots", False, "knot_lqr"): _held_knot_law,
    ("continuous", False, "knot_lqr"): _path_law,
    ("continuous", True, "knot_lqr"): _path_law,
    ("continuous", False, "finite_horizon"): _finite_horizon_law,
    ("continuous", True, "finite_horizon"): _finite_horizon_law,
}


def MakeTvlqrLaw(*, config, kinematics, path, joint_path, knot_period):
    """The law that ``config``'s reference, feedforward and synthesis name, with its gains.

    ``config`` must be checked (check_controller_config); this trusts it.
    """
    Q, R = weights(
        config,
        num_task_coordinates=kinematics.num_task_coordinates,
        num_joints=kinematics.num_joints,
    )
    design = dict(
        path=path,
        kinematics=kinematics,
        joint_path=joint_path,
        Q=Q,
        R=R,
        knot_period=knot_period,
    )
    make = LAWS[(config.reference, config.feedforward, config.synthesis)]
    return make(config, design)


class TvlqrController(Diagram):
    """The TVLQR block: the law that the config names, then the joint speed limit if any.

    .. pydrake_system::

        name: TvlqrController
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference

    - ``ee_position``: the measured tracked point x (m, the task coordinates).
    - ``joint_velocity_command``: u (rad/s or m/s, one per joint), after
      Drake's Saturation at ``config.max_joint_speed`` when one is set; direct
      feedthrough of ``ee_position``.
    - ``reference``: what the law drives x towards (m): the held knot's point
      or p(t); not direct feedthrough.

    Args:
        config: a ControllerConfig, checked (check_controller_config).
        kinematics: the *nominal* ArmKinematics, whose Jacobian designs the
            gains (it may differ from the arm being controlled).
        path: the path p(t), an m×1 trajectory starting at t = 0 (m).
        joint_path: the nominal joint path θ̄(t) along it (rr_arm.joint_path).
        knot_period: time between knots (s); divides the path's duration.

    Attributes:
        law: the law's LeafSystem (HeldKnotLaw, PathLaw or FiniteHorizonLaw).
        schedule: its KnotSchedule (knot times, points, gains).
    """

    def __init__(self, *, config, kinematics, path, joint_path, knot_period):
        super().__init__()
        builder = DiagramBuilder()
        self.law = builder.AddNamedSystem(
            "law",
            MakeTvlqrLaw(
                config=config,
                kinematics=kinematics,
                path=path,
                joint_path=joint_path,
                knot_period=knot_period,
            ),
        )
        self.schedule = self.law.schedule
        command = self.law.get_joint_velocity_command_output_port()
        self.saturation = None
        if config.max_joint_speed is not None:
            limit = np.full(kinematics.num_joints, config.max_joint_speed)
            self.saturation = builder.AddNamedSystem("joint_speed_limit", Saturation(-limit, limit))
            builder.Connect(command, self.saturation.get_input_port())
            command = self.saturation.get_output_port()
        builder.ExportInput(self.law.get_ee_position_input_port(), "ee_position")
        builder.ExportOutput(command, "joint_velocity_command")
        builder.ExportOutput(self.law.get_reference_output_port(), "reference")
        builder.BuildInto(self)

    @property
    def knot_times(self):
        return self.schedule.times

    def get_ee_position_input_port(self):
        return self.GetInputPort("ee_position")

    def get_joint_velocity_command_output_port(self):
        return self.GetOutputPort("joint_velocity_command")

    def get_reference_output_port(self):
        return self.GetOutputPort("reference")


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
    name="tvlqr_controller",
):
    """Adds a TvlqrController for your own arm to your DiagramBuilder and returns it.

    Connect its ports; nothing else of rr_arm is needed in the diagram:

    - input ``ee_position``: the measured task coordinates of the tracked
      point (m), from your arm;
    - output ``joint_velocity_command``: u (rad/s), for an Integrator, a
      velocity-controlled arm, or a joint-level controller's desired state;
    - output ``reference``: what the law drives the point towards (m), for
      logging.

    The nominal joint path θ̄(t) along ``path`` comes from Drake's
    InverseKinematics on ``plant``, starting at ``home`` (see
    rr_arm.joint_path), and is checked against the joint limits and the
    singularity margin ``min_singular_value``.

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
        name: the name of the added system.

    Raises:
        RrArmError: naming what is wrong with the arguments.
    """
    from rr_arm.joint_path import solve_joint_path
    from rr_arm.kinematics import ArmKinematics, check_task_coordinates

    check_task_coordinates(task_coordinates)
    kinematics = ArmKinematics(
        plant=plant,
        end_effector_frame=end_effector_frame,
        task_coordinates=task_coordinates,
        home=home,
    )
    check_controller_config(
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
    return builder.AddNamedSystem(
        name,
        TvlqrController(
            config=config,
            kinematics=kinematics,
            path=path,
            joint_path=joint_path,
            knot_period=knot_period,
        ),
    )
