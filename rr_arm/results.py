"""The logged result of a run: its samples, its metrics and its CSV."""

import dataclasses
import io

import numpy as np

from rr_arm.files import write_text_atomically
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
# The orientation metrics a pose task's run adds (degrees).
ORIENTATION_METRIC_NAMES = (
    "rms_orientation_error_to_path",
    "max_orientation_error_to_path",
    "final_orientation_error",
)
# How close to the goal a run must end to have converged: its tracked
# position (m) and, for a pose task, its tracked rotation components (°).
POSITION_TOLERANCE = 0.01
ORIENTATION_TOLERANCE = 1.0


def csv_columns(task_coordinates=("x", "y"), num_joints=2):
    """The CSV header: time, the tool's signal, with _ref and _path, θ_i, u_i.

    The signal is the tracked positions (m, world frame) and, for a pose
    task, ``qw, qx, qy, qz``: the unit quaternion (w first) of the tool
    frame's orientation in the world (R_WT; the reference's for ``_ref`` and
    ``_path``). A quaternion and its negative are the same orientation; the
    tool's is written on the reference's hemisphere (a positive dot product).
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
    )


# The header of the shipped 2R's CSV.
CSV_COLUMNS = csv_columns()


@dataclasses.dataclass(frozen=True)
class _Miss:
    """A part of the goal a run ended outside its tolerance of.

    Attributes:
        what: position or orientation.
        errors: the error to that part of the goal at each sample (m or °).
        tolerance: its tolerance (m or °).
        scale: what the error is multiplied by to be shown in ``unit``.
        unit: the unit it is shown in, with the space before it if any.
    """

    what: str
    errors: np.ndarray
    tolerance: float
    scale: float
    unit: str

    @property
    def final(self):
        return float(self.errors[-1])

    def show(self, value, spec=".1f"):
        """``value`` (m or °) in the miss's unit: "12.3 mm", "57.3°"."""
        return f"{value * self.scale:{spec}}{self.unit}"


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
        joint_velocity_commands: u = θ_dot (rad/s or m/s), N×n.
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
        joint_torques: the dynamic arm's joint torques at the sample times
            (N·m), after any torque limit, N×n; None on the kinematic plant.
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
    joint_names: tuple | None = None
    velocity_limits: np.ndarray | None = None
    margins: object = None
    controller: object = None
    singular_time: float | None = None
    limits_time: float | None = None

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
        (to the goal's orientation, at the last sample).
        """
        to_reference = self.task.distance(self.ee_position, self.reference)
        to_path = self.task.distance(self.ee_position, self.path)
        u_squared = np.sum(self.joint_velocity_commands**2, axis=1)
        return {
            "rms_error_to_reference": float(np.sqrt(np.mean(to_reference**2))),
            "rms_error_to_path": float(np.sqrt(np.mean(to_path**2))),
            "max_error_to_path": float(to_path.max()),
            "final_error": float(self.task.distance(self.ee_position[-1], self.goal)),
            "peak_command_norm": float(np.sqrt(u_squared.max())),
            "peak_joint_speed": float(np.abs(self.joint_velocity_commands).max()),
            "control_effort": float(np.trapezoid(u_squared, self.time)),
        } | self._orientation_metrics()

    def _orientation_metrics(self):
        if not self.task.has_orientation:
            return {}
        to_path = np.degrees(self.task.angle(self.ee_position, self.path))
        final = np.degrees(self.task.angle(self.ee_position[-1], self.goal))
        return {
            "rms_orientation_error_to_path": float(np.sqrt(np.mean(to_path**2))),
            "max_orientation_error_to_path": float(to_path.max()),
            "final_orientation_error": float(final),
        }

    def outcome(self, *, tolerance=POSITION_TOLERANCE, orientation_tolerance=ORIENTATION_TOLERANCE):
        """What happened, in a few words that a sweep counts: converged or not, and why.

        - ``converged``: within ``tolerance`` (m) of the goal's position at
          the end and, for a pose task, within ``orientation_tolerance`` (°)
          of its orientation (the angle of final_orientation_error);
        - ``converged after a singularity``: so, after the arm met or crossed
          a singularity on the way (an elbow that flipped);
        - ``not converged: joint limits`` / ``: singularity`` /
          ``: predicted unstable`` / ``: too slow``: the first that applies,
          followed by `` (orientation)`` when the position converged and the
          orientation did not.
        """
        miss = self._miss(tolerance, orientation_tolerance)
        if miss is None:
            if self.singular_time is None:
                return "converged"
            return "converged after a singularity"
        if self.limits_time is not None:
            reason = "joint limits"
        elif self.singular_time is not None:
            reason = "singularity"
        elif self.margins is not None and self.margins.goal_stable is False:
            reason = "predicted unstable"
        else:
            reason = "too slow"
        return f"not converged: {reason}{' (orientation)' if miss.what == 'orientation' else ''}"

    def _miss(self, tolerance, orientation_tolerance):
        """The first part of the goal the run ended outside its tolerance of, a _Miss; or None."""
        misses = [
            _Miss(
                "position", self.task.distance(self.ee_position, self.goal), tolerance, 1e3, " mm"
            )
        ]
        if self.task.has_orientation:
            angles = np.degrees(self.task.angle(self.ee_position, self.goal))
            misses.append(_Miss("orientation", angles, orientation_tolerance, 1.0, "°"))
        return next((miss for miss in misses if miss.final > miss.tolerance), None)

    def event_note(
        self, *, tolerance=POSITION_TOLERANCE, orientation_tolerance=ORIENTATION_TOLERANCE
    ):
        """None unless a run that converged met a singularity or a joint limit on the way."""
        outcome = self.outcome(tolerance=tolerance, orientation_tolerance=orientation_tolerance)
        if outcome != "converged after a singularity":
            return None
        limits = (
            ""
            if self.limits_time is None
            else f", and a joint left its limits at t = {self.limits_time:.3g} s"
        )
        within = f"{tolerance * 1e3:g} mm"
        if self.task.has_orientation:
            within += f" and {orientation_tolerance:g}°"
        return (
            f"the arm met or crossed a singularity at t = {self.singular_time:.3g} s (an elbow "
            f"that flipped, or a start out of the simulated arm's reach){limits}, though it "
            f"ended within {within} of the goal"
        )

    def speed_note(self):
        """None unless a command exceeds a joint speed limit the model declares: one line then."""
        if self.velocity_limits is None:
            return None
        peaks = np.abs(self.joint_velocity_commands).max(axis=0)
        over = np.flatnonzero(peaks > np.asarray(self.velocity_limits) * (1 + 1e-9))
        if not over.size:
            return None
        worst = over[np.argmax(peaks[over] / np.asarray(self.velocity_limits)[over])]
        name = self.joint_names[worst] if self.joint_names else f"joint {worst + 1}"
        joints = "1 joint was" if over.size == 1 else f"{over.size} joints were"
        return (
            f"{joints} commanded faster than the model's velocity limits, "
            f"{name} at {peaks[worst]:.3g} against {self.velocity_limits[worst]:.3g}; "
            f"controller.max_joint_speed: urdf saturates the command at them"
        )

    def convergence_note(
        self, *, tolerance=POSITION_TOLERANCE, orientation_tolerance=ORIENTATION_TOLERANCE
    ):
        """None when the run converged (see ``outcome``), else one line on why not.

        The line is about the position, or the orientation when only that
        missed. After the path ends the controller holds the goal with its
        last gain, so the error left then shrinks by about exp(−λ T) over the
        T seconds that remain, λ being ``goal_convergence_rate``.
        """
        miss = self._miss(tolerance, orientation_tolerance)
        if miss is None:
            return None
        final, show = miss.final, miss.show
        ended = self.time >= self.path_duration
        hold = float(self.time[-1] - self.path_duration) if ended.any() else 0.0
        left = float(miss.errors[ended][0]) if ended.any() else final
        what = "final error" if miss.what == "position" else "final orientation error"
        why = f"{what} {show(final)} > {show(miss.tolerance, 'g')}"
        if self.limits_time is not None:
            return (
                f"{why}: a joint left its limits at t = {self.limits_time:.3g} s (the "
                f"kinematic plant does not stop it), where the designed gains no longer hold"
            )
        if self.singular_time is not None:
            return (
                f"{why}: the arm met or crossed a singularity at t = {self.singular_time:.3g} s "
                f"(a goal or start out of the simulated arm's reach, or an elbow that flipped), "
                f"where the designed gains no longer hold"
            )
        if self.margins is not None and self.margins.goal_stable is False:
            return f"{why}: {self.margins.note()}"
        if self._saturated():
            return (
                f"{why}: the joint speed limit (controller.max_joint_speed) held the "
                f"command back, so the tip could not keep up; raise the limit or lengthen "
                f"trajectory.duration"
            )
        if self.goal_convergence_rate is None or hold <= 0.0:
            return f"{why}: the simulation ends before the path does; lengthen simulation.duration"
        rate = self.goal_convergence_rate
        weights = ("raise controller.Q's rotation weights",) if miss.what == "orientation" else ()
        if final > left:
            return (
                f"{why}: the error grew from {show(left)} to {show(final)} while "
                f"the goal was held: the tip is too far from the goal for the last gain, designed "
                f"at the goal's linearization, to bring it back; "
                + self._remedies("lower controller.R", "report", "feedforward")
            )
        expected = left * np.exp(-rate * hold)
        if final > 2.0 * expected + 0.1 * miss.tolerance:
            return (
                f"{why}: {show(left)} were left when the path ended, and at the goal's "
                f"designed rate {rate:.3g} /s the {hold:g} s hold would leave "
                f"{show(expected, '.2g')}: the loop is slower than its design (a measurement "
                f"delay or noise, torque limits, the dynamic arm's joint loop or a mismatched "
                f"arm; see rr-arm margins for a sampled controller)"
            )
        return (
            f"{why}: {show(left)} were left when the path ended and the loop closes on "
            f"the goal at {rate:.3g} /s, so the {hold:g} s hold removes only a factor "
            f"exp(−{rate:.3g} · {hold:g}) = {np.exp(-rate * hold):.2g}; "
            + self._remedies(
                "lengthen simulation.duration", *weights, "lower controller.R", "feedforward"
            )
        )

    def _saturated(self):
        """Whether a joint speed limit the controller applies held some command at its bound."""
        limit = getattr(self.controller, "max_joint_speed", None)
        if limit is None or isinstance(limit, str):
            return False
        limits = np.broadcast_to(np.asarray(limit, dtype=float), self.joint_positions.shape[1:])
        return bool((np.abs(self.joint_velocity_commands) >= limits * (1 - 1e-9)).any())

    def _remedies(self, *remedies):
        """The remedies that would change something, as "a, b or c"."""
        controller = self.controller
        words = {
            "report": "use the report design model",
            "feedforward": "use feedforward so the tip keeps up with the path",
        }
        kept = [
            words.get(remedy, remedy)
            for remedy in remedies
            if not (
                controller is not None
                and (
                    (remedy == "report" and controller.design_model == "report")
                    or (remedy == "feedforward" and controller.feedforward)
                )
            )
        ]
        return ", ".join(kept[:-1]) + (" or " if len(kept) > 1 else "") + kept[-1]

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
                *extra.values(),
            ]
        )
        buffer = io.StringIO()
        header = [*csv_columns(self.task, self.joint_positions.shape[1]), *extra]
        np.savetxt(buffer, table, delimiter=",", fmt="%.12g", header=",".join(header), comments="")
        write_text_atomically(path, buffer.getvalue())
