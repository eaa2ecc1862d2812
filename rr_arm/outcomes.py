"""How a run ended, from its record: converged or not, why, and the notes that advise.

Each function takes a run's record (rr_arm.results.SimulationResult) and
reads only its data: the tool's signal, the goal and the path's duration,
the commands, the times of the events on the way (``singular_time``,
``limits_time``), the sampled controller's margins and the controller that
ran.
"""

import dataclasses

import numpy as np

# How close to the goal a run must end to have converged: its tracked
# position (m) and, for a pose task, its tracked rotation components (°).
POSITION_TOLERANCE = 0.01
ORIENTATION_TOLERANCE = 1.0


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


def outcome(result, *, tolerance=POSITION_TOLERANCE, orientation_tolerance=ORIENTATION_TOLERANCE):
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
    miss = _miss(result, tolerance, orientation_tolerance)
    if miss is None:
        if result.singular_time is None:
            return "converged"
        return "converged after a singularity"
    if result.limits_time is not None:
        reason = "joint limits"
    elif result.singular_time is not None:
        reason = "singularity"
    elif result.margins is not None and result.margins.goal_stable is False:
        reason = "predicted unstable"
    else:
        reason = "too slow"
    return f"not converged: {reason}{' (orientation)' if miss.what == 'orientation' else ''}"


def _miss(result, tolerance, orientation_tolerance):
    """The first part of the goal the run ended outside its tolerance of, a _Miss; or None."""
    task = result.task
    misses = [
        _Miss("position", task.distance(result.ee_position, result.goal), tolerance, 1e3, " mm")
    ]
    misses += [
        _Miss(name, np.degrees(angles), orientation_tolerance, 1.0, "°")
        for name, angles in task.angles(result.ee_position, result.goal).items()
    ]
    return next((miss for miss in misses if miss.final > miss.tolerance), None)


def event_note(
    result, *, tolerance=POSITION_TOLERANCE, orientation_tolerance=ORIENTATION_TOLERANCE
):
    """None unless a run that converged met a singularity or a joint limit on the way."""
    ended = outcome(result, tolerance=tolerance, orientation_tolerance=orientation_tolerance)
    if ended != "converged after a singularity":
        return None
    limits = (
        ""
        if result.limits_time is None
        else f", and a joint left its limits at t = {result.limits_time:.3g} s"
    )
    within = f"{tolerance * 1e3:g} mm"
    for _ in result.task.angle_names:
        within += f" and {orientation_tolerance:g}°"
    return (
        f"the arm met or crossed a singularity at t = {result.singular_time:.3g} s (an elbow "
        f"that flipped, or a start out of the simulated arm's reach){limits}, though it "
        f"ended within {within} of the goal"
    )


def speed_note(result):
    """None unless a command exceeds a joint speed limit the model declares: one line then."""
    if result.velocity_limits is None or _commands_torques(result):
        return None
    limits = np.asarray(result.velocity_limits)
    peaks = np.abs(result.joint_velocity_commands).max(axis=0)
    over = np.flatnonzero(peaks > limits * (1 + 1e-9))
    if not over.size:
        return None
    worst = over[np.argmax(peaks[over] / limits[over])]
    name = result.joint_names[worst] if result.joint_names else f"joint {worst + 1}"
    joints = "1 joint was" if over.size == 1 else f"{over.size} joints were"
    return (
        f"{joints} commanded faster than the model's velocity limits, "
        f"{name} at {peaks[worst]:.3g} against {limits[worst]:.3g}; "
        f"controller.max_joint_speed: urdf saturates the command at them"
    )


def torque_note(result):
    """None unless a dynamic run's controller commanded more torque than a joint could receive.

    One line then: how many joints were held at their torque limit, and the
    first of them, when and by how much.
    """
    if result.commanded_joint_torques is None:
        return None
    limits = result.torque_limits
    over = np.abs(result.commanded_joint_torques) > limits * (1 + 1e-9)
    if not over.any():
        return None
    first_sample = np.flatnonzero(over.any(axis=1))[0]
    first = np.flatnonzero(over[first_sample])[0]
    peak = np.abs(result.commanded_joint_torques[:, first]).max()
    name = result.joint_names[first] if result.joint_names else f"joint {first + 1}"
    count = int(over.any(axis=0).sum())
    joints = "1 joint was" if count == 1 else f"{count} joints were"
    return (
        f"{joints} held at the torque limit, {name} first at t = "
        f"{result.time[first_sample]:.3g} s (commanded up to {peak:.3g} against "
        f"{limits[first]:.3g} N·m: dynamics.torque_limits or the model's effort limit)"
    )


def convergence_note(
    result, *, tolerance=POSITION_TOLERANCE, orientation_tolerance=ORIENTATION_TOLERANCE
):
    """None when the run converged (see ``outcome``), else one line on why not.

    The line is about the position, or the orientation when only that
    missed. After the path ends the controller holds the goal with its
    last gain, so the error left then shrinks by about exp(−λ T) over the
    T seconds that remain, λ being ``goal_convergence_rate``.
    """
    miss = _miss(result, tolerance, orientation_tolerance)
    if miss is None:
        return None
    final, show = miss.final, miss.show
    ended = result.time >= result.path_duration
    hold = float(result.time[-1] - result.path_duration) if ended.any() else 0.0
    left = float(miss.errors[ended][0]) if ended.any() else final
    what = "final error" if miss.what == "position" else "final orientation error"
    why = f"{what} {show(final)} > {show(miss.tolerance, 'g')}"
    if result.limits_time is not None:
        return (
            f"{why}: a joint left its limits at t = {result.limits_time:.3g} s (the "
            f"kinematic plant does not stop it), where the designed gains no longer hold"
        )
    if result.singular_time is not None:
        return (
            f"{why}: the arm met or crossed a singularity at t = {result.singular_time:.3g} s "
            f"(a goal or start out of the simulated arm's reach, or an elbow that flipped), "
            f"where the designed gains no longer hold"
        )
    if result.margins is not None and result.margins.goal_stable is False:
        return f"{why}: {result.margins.note()}"
    if _saturated(result):
        return (
            f"{why}: the joint speed limit (controller.max_joint_speed) held the "
            f"command back, so the tip could not keep up; raise the limit, lengthen "
            f"trajectory.duration or set trajectory.retime: true"
        )
    if result.goal_convergence_rate is None or hold <= 0.0:
        return f"{why}: the simulation ends before the path does; lengthen simulation.duration"
    rate = result.goal_convergence_rate
    weights = ("raise controller.Q's rotation weights",) if miss.what == "orientation" else ()
    if final > left:
        return (
            f"{why}: the error grew from {show(left)} to {show(final)} while "
            f"the goal was held: the tip is too far from the goal for the last gain, designed "
            f"at the goal's linearization, to bring it back; "
            + _remedies(result.controller, "lower controller.R", "report", "feedforward")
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
        + _remedies(
            result.controller,
            "lengthen simulation.duration",
            *weights,
            "lower controller.R",
            "feedforward",
        )
    )


def notes(result):
    """Every note on a run, each one line: why it did not converge, its margins, its events.

    The margins' note is left out when the convergence note already says it.
    """
    found = [convergence_note(result), result.margins and result.margins.note()]
    if found[0] and found[1] and found[1] in found[0]:
        found.pop()
    found += [event_note(result), speed_note(result), torque_note(result)]
    if found[0] is None:
        found.append(saturation_note(result))
    found.append(result.retiming and result.retiming.note())
    return [note for note in found if note]


def saturation_note(result):
    """None unless the joint speed limit held a command at its bound: one line then.

    Which joint first, when, and how far the tool left its path; unless
    the path was retimed, the advice to retime it, which keeps the tool on
    its path and arrives late instead.
    """
    if not _saturated(result):
        return None
    limits = np.broadcast_to(
        np.asarray(result.controller.max_joint_speed, dtype=float),
        result.joint_positions.shape[1:],
    )
    held = np.abs(result.joint_velocity_commands) >= limits * (1 - 1e-9)
    sample = np.flatnonzero(held.any(axis=1))[0]
    joint = np.flatnonzero(held[sample])[0]
    name = result.joint_names[joint] if result.joint_names else f"joint {joint + 1}"
    off = result.task.distance(result.ee_position, result.path).max()
    advice = "; trajectory.retime: true slows the path instead" if result.retiming is None else ""
    return (
        f"the joint speed limit held {name} at {limits[joint]:.3g} from t = "
        f"{result.time[sample]:.3g} s; the tool left its path by up to {off * 1e3:.3g} mm{advice}"
    )


def _commands_torques(result):
    """Whether the run's law commanded torques, its joint velocities then being measured."""
    return getattr(result.controller, "command", "joint_velocity") == "joint_torque"


def _saturated(result):
    """Whether a joint speed limit the controller applies held some command at its bound."""
    limit = getattr(result.controller, "max_joint_speed", None)
    if limit is None or isinstance(limit, str):
        return False
    limits = np.broadcast_to(np.asarray(limit, dtype=float), result.joint_positions.shape[1:])
    return bool((np.abs(result.joint_velocity_commands) >= limits * (1 - 1e-9)).any())


def _remedies(controller, *remedies):
    """The remedies that would change something for ``controller``, as "a, b or c"."""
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
