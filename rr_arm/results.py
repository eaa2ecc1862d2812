"""The logged result of a run: its samples, its metrics and its CSV."""

import dataclasses
import io

import numpy as np

from rr_arm import outcomes
from rr_arm.files import write_text_atomically
from rr_arm.joint_checks import outside_limits, smallest_singular_values
from rr_arm.margins import sampling_margins
from rr_arm.task import TaskSpace

# The keys of SimulationResult.metrics(), in the order tables show them.
METRIC_NAMES = (
    "rms_error_to_reference",
    "rms_error_to_path",
    "max_error_to_path",
    "final_error",
    "peak_command_norm",
    "peak_joint_speed",
    "control_effort",
)
# The torque metrics a dynamic run adds (N·m, and a ratio to the limit).
TORQUE_METRIC_NAMES = ("peak_joint_torque", "peak_torque_to_limit")
# The orientation metrics a pose task's run adds (degrees).
ORIENTATION_METRIC_NAMES = (
    "rms_orientation_error_to_path",
    "max_orientation_error_to_path",
    "final_orientation_error",
)


def csv_columns(task_coordinates=("x", "y"), num_joints=2, *, torques=False):
    """The CSV header: time, the tool's signal, with _ref and _path, θ_i, u_i, and τ_i.

    The signal is the tracked positions (m, world frame) and, for a pose
    task, ``qw, qx, qy, qz``: the unit quaternion (w first) of the tool
    frame's orientation in the world (R_WT; the reference's for ``_ref`` and
    ``_path``). A quaternion and its negative are the same orientation; the
    tool's is written on the reference's hemisphere (a positive dot product).
    ``theta<i>`` is joint i's position (rad, or m for a prismatic joint),
    ``u<i>`` its commanded velocity (rad/s or m/s; its velocity itself under
    a law that commands torques, ``controller.command: joint_torque``). With
    ``torques`` (a
    dynamic run), ``tau<i>_cmd`` is the torque its controller commanded and
    ``tau<i>`` the torque the plant received, within its torque limit (N·m,
    or N for a prismatic joint).
    """
    task = (
        task_coordinates if isinstance(task_coordinates, TaskSpace) else TaskSpace(task_coordinates)
    )
    return (
        "time",
        *task.columns(),
        *task.columns("_ref"),
        *task.columns("_path"),
        *(f"theta{i + 1}" for i in range(num_joints)),
        *(f"u{i + 1}" for i in range(num_joints)),
        *(f"tau{i + 1}_cmd" for i in range(num_joints if torques else 0)),
        *(f"tau{i + 1}" for i in range(num_joints if torques else 0)),
    )


# The header of the shipped 2R's CSV.
CSV_COLUMNS = csv_columns()


@dataclasses.dataclass
class SimulationResult:
    """The logged signals of one run, one row per sample.

    Attributes:
        time: sample times (s), every ``log_period`` from 0 to the duration.
        ee_position: the simulated arm's tool signal x (rr_arm.task.TaskSpace:
            the tracked positions in m, then a pose task's quaternion), one
            row per sample.
        reference: what the controller drives x towards, as signals: the
            held knot's x̄_{k+1}, or p(t). At a knot time t_k it is the newly
            held x̄_{k+1}: held over [t_k, t_{k+1}).
        path: p(t), held at the goal after the trajectory ends, as signals.
        joint_positions: θ (rad or m), N×n.
        joint_velocity_commands: u = θ_dot (rad/s or m/s), N×n; the joint
            velocities themselves under a law that commands torques.
        goal: the path's last point (m).
        path_duration: the time the path takes to reach the goal (s).
        num_steps: integrator steps taken.
        num_derivative_evaluations: derivative evaluations of the integrator.
        synthesis_wall_time: seconds spent making the controller's gains.
        simulation_wall_time: seconds spent in the Simulator.
        goal_convergence_rate: the slowest rate (1/s) at which the nominal
            closed loop closes on the goal with the last gain, or None.
        task: the TaskSpace of x: its coordinates, errors, names and units.
        measurement_times: a sampled controller's sample times t_n (s), or None.
        measurements: the measurements y_n it read then (m), one row per
            t_n, or None.
        joint_torques: the torques the dynamic arm's joints received at the
            sample times (N·m, or N for a prismatic joint), within
            ``torque_limits``, N×n; None on the kinematic plant.
        commanded_joint_torques: the torques its controller commanded, N×n,
            or None.
        torque_limits: the largest torque each joint could receive: the
            smaller of ``dynamics.torque_limits`` and the model's effort
            limit (inf where neither), or None.
        joint_names: the simulated arm's joints, in order, or None.
        velocity_limits: the joint speed limits its model declares (inf where
            none), or None.
        margins: rr_arm.margins.SamplingMargins of a sampled controller: the
            stability its control period and delay are predicted to have.
        controller: the ControllerConfig that ran, for the notes' advice, or None.
        singular_time: the first sample time at which the simulated arm met a
            singularity (its task Jacobian's smallest singular value below a
            tenth of arm.min_singular_value) or crossed one (a square
            Jacobian's determinant changed sign: an elbow that flipped), or
            None.
        limits_time: the first sample time at which a joint was outside its
            limits, or None.
        retiming: how ``trajectory.retime`` timed the path (rr_arm.retiming),
            or None.
    """

    time: np.ndarray
    ee_position: np.ndarray
    reference: np.ndarray
    path: np.ndarray
    joint_positions: np.ndarray
    joint_velocity_commands: np.ndarray
    goal: np.ndarray
    path_duration: float
    num_steps: int
    num_derivative_evaluations: int
    synthesis_wall_time: float
    simulation_wall_time: float
    goal_convergence_rate: float | None = None
    task: TaskSpace = TaskSpace(("x", "y"))
    measurement_times: np.ndarray | None = None
    measurements: np.ndarray | None = None
    joint_torques: np.ndarray | None = None
    commanded_joint_torques: np.ndarray | None = None
    torque_limits: np.ndarray | None = None
    joint_names: tuple | None = None
    velocity_limits: np.ndarray | None = None
    margins: object = None
    controller: object = None
    singular_time: float | None = None
    limits_time: float | None = None
    retiming: object = None

    @classmethod
    def from_design(
        cls,
        design,
        *,
        time,
        ee_position,
        reference,
        joint_positions,
        joint_velocity_commands,
        num_steps,
        simulation_wall_time,
        num_derivative_evaluations=0,
        synthesis_wall_time=None,
        measurement_times=None,
        measurements=None,
        joint_torques=None,
        commanded_joint_torques=None,
        torque_limits=None,
        by_law=True,
    ):
        """The record of a run of ``design``, from the signals it logged.

        The design gives the rest: p(t) at the sample times, the goal and
        the path's duration, the task, the simulated arm's joint names and
        speed limits, and when its joints first met a singularity or left
        their limits (``singular_time``, ``limits_time``); and, when its law
        made the commands, the law's goal rate, the controller and a sampled
        controller's margins.

        Args:
            design: the rr_arm.design.Design that ran.
            time: the sample times (s).
            ee_position: the tool signal x at them, one row per sample.
            reference: what the controller drove x towards, one row per sample.
            joint_positions: the simulated arm's θ, N×n.
            joint_velocity_commands: the commands u, N×n.
            num_steps: integrator steps taken.
            simulation_wall_time: seconds the run took.
            num_derivative_evaluations: derivative evaluations of the integrator.
            synthesis_wall_time: seconds spent making what made the commands;
                None for the design's own.
            measurement_times: a sampled controller's sample times t_n (s), or None.
            measurements: the measurements y_n read then, or None.
            joint_torques: the torques the dynamic arm's joints received, or None.
            commanded_joint_torques: the torques its controller commanded, or None.
            torque_limits: the largest torque each joint could receive, or None.
            by_law: whether the design's law made the commands; False for an
                open-loop run (Drake's differential IK), whose record has no
                goal rate, controller or margins.
        """
        path, law, controller = design.path, design.law, design.controller
        kinematics = design.simulated_kinematics
        margins = (
            sampling_margins(
                law.schedule,
                control_period=controller.control_period,
                delay=design.scenario.sensor.delay,
            )
            # The margins are of a law on the tool (rr_arm.margins), not of one on
            # the arm's dynamics.
            if by_law
            and controller.control_period is not None
            and law.command_name == "joint_velocity_command"
            else None
        )
        singular_time, limits_time = _first_events(design, time, joint_positions)
        return cls(
            time=time,
            ee_position=ee_position,
            reference=reference,
            path=path.vector_values(time).T,
            joint_positions=joint_positions,
            joint_velocity_commands=joint_velocity_commands,
            goal=np.asarray(path.value(path.end_time())).ravel(),
            path_duration=path.end_time(),
            num_steps=num_steps,
            num_derivative_evaluations=num_derivative_evaluations,
            synthesis_wall_time=design.synthesis_wall_time
            if synthesis_wall_time is None
            else synthesis_wall_time,
            simulation_wall_time=simulation_wall_time,
            goal_convergence_rate=law.schedule.goal_rate() if by_law else None,
            task=design.task,
            measurement_times=measurement_times,
            measurements=measurements,
            joint_torques=joint_torques,
            commanded_joint_torques=commanded_joint_torques,
            torque_limits=torque_limits,
            joint_names=kinematics.joint_names,
            velocity_limits=kinematics.velocity_limits,
            margins=margins,
            controller=controller if by_law else None,
            singular_time=singular_time,
            limits_time=limits_time,
            retiming=design.retiming,
        )

    @property
    def task_coordinates(self):
        """The names of x's coordinates, e.g. ("x", "y")."""
        return self.task.coordinates

    def metrics(self):
        """Tracking and effort metrics of the run, a dict of floats.

        - ``rms_error_to_reference``: RMS of |x − x̄| over the samples (m).
        - ``rms_error_to_path``: RMS of |x − p(t)| (m).
        - ``max_error_to_path``: the largest |x − p(t)| (m).
        - ``final_error``: |x − goal| at the last sample (m).
        - ``peak_command_norm``: the largest |u| (rad/s).
        - ``peak_joint_speed``: the largest |u_i|, over all joints (rad/s).
        - ``control_effort``: ∫ |u|² dt, trapezoidal over the samples (rad²/s).

        The distances are of the tracked positions. A pose task's run adds
        ORIENTATION_METRIC_NAMES, the angle |r| of the tracked rotation
        components (degrees): ``rms_orientation_error_to_path``,
        ``max_orientation_error_to_path`` and ``final_orientation_error``
        (to the goal's orientation, at the last sample). A dynamic run adds
        ``peak_joint_torque``, the largest |τ_i| the joints received (N·m, or
        N), and, where a joint has a torque limit, ``peak_torque_to_limit``:
        the largest |τ_i| / limit_i (1 at the limit).
        """
        to_reference = self.task.distance(self.ee_position, self.reference)
        to_path = self.task.distance(self.ee_position, self.path)
        u_squared = np.sum(self.joint_velocity_commands**2, axis=1)
        return (
            {
                "rms_error_to_reference": float(np.sqrt(np.mean(to_reference**2))),
                "rms_error_to_path": float(np.sqrt(np.mean(to_path**2))),
                "max_error_to_path": float(to_path.max()),
                "final_error": float(self.task.distance(self.ee_position[-1], self.goal)),
                "peak_command_norm": float(np.sqrt(u_squared.max())),
                "peak_joint_speed": float(np.abs(self.joint_velocity_commands).max()),
                "control_effort": float(np.trapezoid(u_squared, self.time)),
            }
            | self.task.angle_metrics(self.ee_position, self.path, self.goal)
            | self._torque_metrics()
        )

    def _torque_metrics(self):
        """A dynamic run's peak torque, and its peak against the torque limits where set."""
        if self.joint_torques is None:
            return {}
        peaks = np.abs(self.joint_torques).max(axis=0)
        metrics = {"peak_joint_torque": float(peaks.max())}
        limited = np.isfinite(self.torque_limits)
        if limited.any():
            metrics["peak_torque_to_limit"] = float(
                (peaks[limited] / self.torque_limits[limited]).max()
            )
        return metrics

    # The tolerances of each: ``tolerance`` (m) and ``orientation_tolerance``
    # (degrees), by default rr_arm.outcomes's POSITION_TOLERANCE and
    # ORIENTATION_TOLERANCE.

    def outcome(self, **tolerances):
        """What happened, in a few words that a sweep counts: rr_arm.outcomes.outcome."""
        return outcomes.outcome(self, **tolerances)

    def event_note(self, **tolerances):
        """None unless a run that converged met a singularity or a joint limit on the way."""
        return outcomes.event_note(self, **tolerances)

    def speed_note(self):
        """None unless a command exceeds a joint speed limit the model declares: one line then."""
        return outcomes.speed_note(self)

    def torque_note(self):
        """None unless the controller commanded more torque than a joint could receive."""
        return outcomes.torque_note(self)

    def convergence_note(self, **tolerances):
        """None when the run converged, else one line on why not: rr_arm.outcomes."""
        return outcomes.convergence_note(self, **tolerances)

    def notes(self):
        """Every note on the run, each one line (rr_arm.outcomes.notes)."""
        return outcomes.notes(self)

    def to_csv(self, path, *, extra=None):
        """Writes the samples as CSV (header ``csv_columns``), atomically.

        ``extra``: more columns after those, {name: one value per sample}.
        """
        extra = extra or {}
        table = np.column_stack(
            [
                self.time,
                self.ee_position,
                self.reference,
                self.path,
                self.joint_positions,
                self.joint_velocity_commands,
                *(
                    ()
                    if self.joint_torques is None
                    else (self.commanded_joint_torques, self.joint_torques)
                ),
                *extra.values(),
            ]
        )
        buffer = io.StringIO()
        torques = self.joint_torques is not None
        header = [*csv_columns(self.task, self.joint_positions.shape[1], torques=torques), *extra]
        np.savetxt(buffer, table, delimiter=",", fmt="%.12g", header=",".join(header), comments="")
        write_text_atomically(path, buffer.getvalue())


def _first_events(design, times, joint_positions):
    """When the simulated arm first met or crossed a singularity, and first left a joint limit.

    A singularity: the task Jacobian's smallest singular value below a tenth
    of arm.min_singular_value, or a square Jacobian's determinant of the
    other sign than at the start (an elbow that flipped between samples).
    Each is a sample time (s), or None.
    """
    kinematics = design.simulated_kinematics
    jacobians = kinematics.jacobians(joint_positions)
    singular = (
        smallest_singular_values(jacobians) < 0.1 * design.simulated_arm.config.min_singular_value
    )
    if jacobians.shape[1] == jacobians.shape[2]:
        determinants = np.linalg.det(jacobians)
        singular |= np.sign(determinants) != np.sign(determinants[0])
    outside = outside_limits(kinematics, joint_positions).any(axis=1)
    return tuple(
        float(times[np.argmax(flags)]) if flags.any() else None for flags in (singular, outside)
    )
