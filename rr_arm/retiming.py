"""Paths timed to the limits: the whole path slowed by one factor until its joints keep up.

A path's quintic time scaling fixes its shape in space; its duration only
sets how fast it is followed. The nominal joint velocity along a path of
duration T is θ̄'(s)·ṡ, and ṡ scales as 1/T: stretching every segment of the
path by one factor c divides every nominal joint speed by c, exactly, and
leaves the path itself, point for point, where it was. So a path whose
nominal joint speeds exceed ``controller.max_joint_speed`` by at most a
factor c is followed within the limits when it takes c times as long: the
tool stays on its line and arrives late, where a command saturated joint by
joint (the controller's Saturation) would bend the tool off it.

``trajectory.retime: true`` asks for this; rr_arm.design.make_design applies
it, rounding the new duration up to a whole number of knot periods, and
lengthens ``simulation.duration`` by the same time, so that the arm has as
long at the goal as the scenario gave it. A uniform stretch is not the
fastest timing within the limits (that is a time-optimal retiming such as
Drake's Toppra, which slows the path only where it must); it keeps the
path's quintic time scaling, whose rest-to-rest ends the knot laws are
designed on.
"""

import dataclasses
import math

import numpy as np

from rr_arm.errors import RrArmError
from rr_arm.gains import NominalJointVelocity
from rr_arm.trajectory import check_times, knot_times


@dataclasses.dataclass(frozen=True)
class Retiming:
    """How a path was timed to its joints' speed limits.

    Attributes:
        duration: the duration the scenario asked for (s).
        retimed_duration: the path's duration once retimed (s): a whole
            number of knot periods, ``duration`` itself when the path was
            within its limits.
        joint: the joint whose nominal speed set the factor.
        peak_speed: its largest nominal speed at ``duration`` (rad/s, or m/s).
        limit: its speed limit (rad/s, or m/s).
    """

    duration: float
    retimed_duration: float
    joint: str
    peak_speed: float
    limit: float

    @property
    def delay(self):
        """How much later the path reaches its goal (s)."""
        return self.retimed_duration - self.duration

    def note(self):
        """None unless the path was slowed: one line then, on how much and why."""
        if self.delay <= 0.0:
            return None
        return (
            f"retimed: the path takes {self.retimed_duration:.4g} s instead of "
            f"{self.duration:.4g} s and reaches the goal {self.delay:.4g} s late, so that "
            f"{self.joint} keeps within its speed limit of {self.limit:.3g} (its nominal "
            f"peak was {self.peak_speed:.3g}, {self.peak_speed / self.limit:.3g}×)"
        )


def peak_joint_speeds(*, design_path, kinematics, joint_path, knot_period):
    """Each joint's largest nominal speed |θ̄̇_i| along the path (rad/s, or m/s).

    Over the path check's grid (every millisecond and every knot,
    rr_arm.trajectory.check_times), of the nominal joint velocity J⁺ξ̇
    (rr_arm.gains.NominalJointVelocity).
    """
    duration = design_path.end_time()
    times = check_times(
        duration=duration, knots=knot_times(duration=duration, knot_period=knot_period)
    )
    velocity = NominalJointVelocity(
        path=design_path, kinematics=kinematics, joint_path=joint_path
    ).spline(knot_period)
    return np.abs(velocity.vector_values(times)).max(axis=1)


def retime(*, geometry, duration, knot_period, limits):
    """The Retiming of a NominalGeometry's path to per-joint speed ``limits``.

    Args:
        geometry: the rr_arm.arm_models.NominalGeometry along the path as
            the scenario times it.
        duration: that path's duration (s).
        knot_period: the knot period h (s), of which the new duration is a
            whole number.
        limits: one speed limit per joint (rad/s, or m/s).

    Raises:
        RrArmError: naming trajectory.retime, when there are no limits.
    """
    if limits is None:
        raise RrArmError(
            "trajectory.retime: needs controller.max_joint_speed (numbers, or urdf for the "
            "model's velocity limits), the speeds it times the path to",
            field="trajectory.retime",
        )
    kinematics = geometry.arm.kinematics()
    limits = np.broadcast_to(np.asarray(limits, dtype=float), (kinematics.num_joints,))
    peaks = peak_joint_speeds(
        design_path=geometry.design_path,
        kinematics=kinematics,
        joint_path=geometry.joint_path,
        knot_period=knot_period,
    )
    worst = int(np.argmax(peaks / limits))
    factor = peaks[worst] / limits[worst]
    retimed = duration
    if factor > 1.0:
        # The least whole number of knot periods at least factor · duration.
        retimed = round(math.ceil(factor * duration / knot_period - 1e-9) * knot_period, 12)
    return Retiming(
        duration=duration,
        retimed_duration=retimed,
        joint=kinematics.joint_names[worst],
        peak_speed=float(peaks[worst]),
        limit=float(limits[worst]),
    )
