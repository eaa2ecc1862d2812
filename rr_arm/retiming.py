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

On the dynamic plant the nominal torques obey the same law in part: the
joint accelerations scale as 1/c² and C(θ, θ̇)θ̇ is quadratic in θ̇, so
τ(c) = (M(θ̄)θ̄̈ + C(θ̄, θ̄̇)θ̄̇)/c² + D θ̄̇/c − τ_g(θ̄), D the joints' viscous
damping, whose gravity part does not shrink. Each joint's torque limit
(``dynamics.torque_limits`` or the model's effort limit, the smaller) then
bounds 1/c at every point of the path in closed form (the first root of a
quadratic), and the path takes the larger of the two factors. A
path whose gravity torque alone exceeds a limit cannot be timed to it.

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
import typing

import numpy as np
from pydrake.multibody.tree import MultibodyForces

from rr_arm.arm_plant import joint_damping
from rr_arm.errors import RrArmError
from rr_arm.gains import NominalJointVelocity
from rr_arm.trajectory import check_times, knot_times


@dataclasses.dataclass(frozen=True)
class Retiming:
    """How a path was timed to its joints' limits.

    Attributes:
        duration: the duration the scenario asked for (s).
        retimed_duration: the path's duration once retimed (s): a whole
            number of knot periods, ``duration`` itself when the path was
            within its limits.
        joint: the joint whose limit set the factor.
        limit_name: which of its limits: "speed limit" or "torque limit".
        peak: that joint's largest nominal speed or torque at ``duration``
            (rad/s or m/s; N·m or N).
        limit: the limit (same units).
        unit: their unit, as a note writes it.
    """

    duration: float
    retimed_duration: float
    joint: str
    limit_name: str
    peak: float
    limit: float
    unit: str = ""

    @property
    def delay(self):
        """How much later the path reaches its goal (s)."""
        return self.retimed_duration - self.duration

    def note(self):
        """None unless the path was slowed: one line then, on how much and why."""
        if self.delay <= 0.0:
            return None
        unit = f" {self.unit}" if self.unit else ""
        return (
            f"retimed: the path takes {self.retimed_duration:.4g} s instead of "
            f"{self.duration:.4g} s and reaches the goal {self.delay:.4g} s late, so that "
            f"{self.joint} keeps within its {self.limit_name} of {self.limit:.3g}{unit} (its "
            f"nominal peak was {self.peak:.3g}{unit})"
        )


class _Nominal(typing.NamedTuple):
    design_path: object
    kinematics: object
    joint_path: object


def _grid(duration, knot_period):
    return check_times(
        duration=duration, knots=knot_times(duration=duration, knot_period=knot_period)
    )


def nominal_joint_velocity(nominal, *, knot_period):
    """θ̄̇(t), the nominal joint velocity J⁺ξ̇ as a spline (rr_arm.gains.NominalJointVelocity).

    ``nominal`` has the path's ``design_path``, the nominal ``kinematics`` and
    its ``joint_path`` (an rr_arm.laws.Nominal, or a NominalGeometry's parts).
    """
    return NominalJointVelocity(
        path=nominal.design_path, kinematics=nominal.kinematics, joint_path=nominal.joint_path
    ).spline(knot_period)


class NominalMotion(typing.NamedTuple):
    """θ̄, θ̄̇ and θ̄̈ along the path check's grid (every millisecond and every knot), each N×n."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


def nominal_motion(nominal, *, knot_period):
    """The NominalMotion along ``nominal`` (as nominal_joint_velocity takes it), made once."""
    times = _grid(nominal.design_path.end_time(), knot_period)
    velocity = nominal_joint_velocity(nominal, knot_period=knot_period)
    return NominalMotion(
        times=times,
        positions=nominal.joint_path.values(times),
        velocities=velocity.vector_values(times).T,
        accelerations=velocity.derivative(1).vector_values(times).T,
    )


def nominal_torque_terms(nominal, *, plant, knot_period):
    """The nominal torques' three parts along the path's check grid, each N×n (N·m, or N).

    M(θ̄)θ̄̈ + C(θ̄, θ̄̇)θ̄̇ (Drake's CalcInverseDynamics with no applied
    force), the joints' viscous damping D θ̄̇ (which CalcInverseDynamics
    leaves out) and the gravity torque τ_g(θ̄) (CalcGravityGeneralizedForces)
    of ``plant``, the nominal arm's dynamic plant, along ``nominal`` (as
    nominal_joint_velocity takes it); the nominal torque is the first plus
    the second minus the third. Slowed by a factor c they scale as 1/c²,
    1/c and 1.
    """
    return torque_terms(nominal_motion(nominal, knot_period=knot_period), plant=plant)


def torque_terms(motion, *, plant):
    """nominal_torque_terms of a NominalMotion already made."""
    positions, velocities = motion.positions, motion.velocities
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    inertial, gravity = np.empty_like(positions), np.empty_like(positions)
    for i in range(len(motion.times)):
        plant.SetPositions(context, positions[i])
        plant.SetVelocities(context, velocities[i])
        inertial[i] = plant.CalcInverseDynamics(context, motion.accelerations[i], forces)
        gravity[i] = plant.CalcGravityGeneralizedForces(context)
    return inertial, joint_damping(plant) * velocities, gravity


def _first_positive_root(a, b, c):
    """The smallest root s > 0 of a s² + b s + c, elementwise; inf where there is none."""
    with np.errstate(divide="ignore", invalid="ignore"):
        discriminant = b * b - 4.0 * a * c
        root = np.sqrt(np.where(discriminant >= 0.0, discriminant, np.nan))
        quadratic = np.stack([(-b - root) / (2.0 * a), (-b + root) / (2.0 * a)])
        linear = np.where(b != 0.0, -c / b, np.nan)
        roots = np.where(np.abs(a) > 1e-300, quadratic, np.stack([linear, linear]))
    return np.where(roots > 0.0, roots, np.inf).min(axis=0)


def _torque_factor(inertial, damping, gravity, limits, names):
    """The least stretch c ≥ 1 with |inertial/c² + damping/c − gravity| ≤ limits, and its joint."""
    if (np.abs(gravity) > limits).any():
        sample, joint = np.argwhere(np.abs(gravity) > limits)[0]
        raise RrArmError(
            f"trajectory.retime: {names[joint]} needs {abs(gravity[sample, joint]):.3g} N·m "
            f"against gravity alone on the path, above its torque limit of "
            f"{limits[joint]:.3g} N·m; no timing keeps it within",
            field="trajectory.retime",
        )
    # With s = 1/c the torque is a s² + b s − g, within ±L at s = 0; it
    # stays there up to the first s > 0 at which it reaches +L or −L.
    first = np.minimum(
        _first_positive_root(inertial, damping, -gravity - limits),
        _first_positive_root(inertial, damping, -gravity + limits),
    )
    sample, joint = np.unravel_index(np.argmin(first), first.shape)
    return 1.0 / min(1.0, first[sample, joint]), int(joint)


def retime(*, geometry, duration, knot_period, speed_limits, torque=None):
    """The Retiming of a NominalGeometry's path to per-joint speed and torque limits.

    Args:
        geometry: the rr_arm.arm_models.NominalGeometry along the path as
            the scenario times it.
        duration: that path's duration (s).
        knot_period: the knot period h (s), of which the new duration is a
            whole number.
        speed_limits: one speed limit per joint (rad/s, or m/s), or None.
        torque: (plant, limits) on the dynamic plant: the nominal arm's
            dynamic plant and one torque limit per joint (inf for none);
            None on the kinematic plant.

    Raises:
        RrArmError: naming trajectory.retime, when there are no limits, or
            when gravity alone needs more than a torque limit.
    """
    kinematics = geometry.arm.kinematics()
    names = kinematics.joint_names
    # The nominal joint motion, once for both limits.
    motion = nominal_motion(
        _Nominal(geometry.design_path, kinematics, geometry.joint_path), knot_period=knot_period
    )
    limited = torque is not None and np.isfinite(torque[1]).any()
    if speed_limits is None and not limited:
        raise RrArmError(
            "trajectory.retime: needs controller.max_joint_speed (numbers, or urdf for the "
            "model's velocity limits) or, on the dynamic plant, torque limits, the limits it "
            "times the path to",
            field="trajectory.retime",
        )
    candidates = []  # (factor, joint, limit name, peak, limit, unit)
    if speed_limits is not None:
        limits = np.broadcast_to(np.asarray(speed_limits, dtype=float), (kinematics.num_joints,))
        peaks = np.abs(motion.velocities).max(axis=0)
        joint = int(np.argmax(peaks / limits))
        candidates.append(
            (peaks[joint] / limits[joint], joint, "speed limit", peaks[joint], limits[joint], "")
        )
    if limited:
        plant, limits = torque
        inertial, damping, gravity = torque_terms(motion, plant=plant)
        limits = np.asarray(limits, dtype=float)
        factor, joint = _torque_factor(inertial, damping, gravity, limits, names)
        peak = np.abs(inertial + damping - gravity)[:, joint].max()
        candidates.append((factor, joint, "torque limit", peak, limits[joint], "N·m"))
    factor, joint, limit_name, peak, limit, unit = max(candidates, key=lambda c: c[0])
    retimed = duration
    if factor > 1.0:
        # The least whole number of knot periods at least factor · duration.
        retimed = round(math.ceil(factor * duration / knot_period - 1e-9) * knot_period, 12)
    return Retiming(
        duration=duration,
        retimed_duration=retimed,
        joint=names[joint],
        limit_name=limit_name,
        peak=float(peak),
        limit=float(limit),
        unit=unit,
    )
