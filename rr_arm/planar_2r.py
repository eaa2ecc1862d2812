"""The shipped 2R of the report: its model, its ring of a workspace and its inverse in closed form.

The report's arm is two revolute links in the x–y plane, 0.5 m each, starting
at θ1 = θ2 = δθ = 0.1 rad. ``Planar2R`` is that arm as an ArmModel: its URDF
is the shipped one rewritten for ``arm.link_lengths``, its home pose is
[δθ, δθ], its workspace is the ring where the elbow angle stays in
[δθ, π − δθ], and its nominal joint path is the law of cosines on the home
pose's elbow branch. rr_arm.arm_models.make_arm_model is the one place that
tells it from any other model file.
"""

import dataclasses
import functools
import math
import xml.etree.ElementTree as ET

import numpy as np

from rr_arm.arm import (
    RR_ARM_MODEL,
    ArmConfig,
    ArmModel,
    models_directory,
)
from rr_arm.arm_plant import text_source
from rr_arm.errors import RrArmError
from rr_arm.kinematics import SymbolicKinematics
from rr_arm.limits import MAX_LINK_LENGTH, MIN_LINK_LENGTH, shown
from rr_arm.trajectory import PATH_CHECK_SPACING

# The report's arm: 0.5 m links, home θ1 = θ2 = δθ = 0.1 rad.
RR_ARM_LINK_LENGTHS = (0.5, 0.5)
RR_ARM_HOME_BEND = 0.1
# The report's mismatched arm, which ``rr-arm compare`` runs the 2R on (m).
RR_MISMATCHED_LINK_LENGTHS = (0.55, 0.45)
# Each link's mass in the 2R's URDF (kg); the inertia is that of a uniform rod.
LINK_MASS = 1.0
# Points on a workspace boundary (the home pose's tip is one) pass this slack (m).
_BOUNDARY_TOLERANCE = 1e-9


def rr_link_lengths(config):
    """[L1, L2] (m) of the shipped 2R."""
    return tuple(config.link_lengths) if config.link_lengths is not None else RR_ARM_LINK_LENGTHS


def rr_home_bend(config):
    """δθ (rad) of the shipped 2R."""
    return config.home_bend if config.home_bend is not None else RR_ARM_HOME_BEND


class Planar2R(ArmModel):
    """The shipped 2R as an ArmModel; see the module's docstring.

    Attributes:
        link_lengths: [L1, L2] (m).
        home_bend: δθ (rad).
        workspace: its Workspace ring.
    """

    def __init__(self, config):
        self.link_lengths = rr_link_lengths(config)
        self.home_bend = rr_home_bend(config)
        self.workspace = Workspace(
            inner_radius=reach(self.link_lengths, math.pi - self.home_bend),
            outer_radius=reach(self.link_lengths, self.home_bend),
        )
        super().__init__(config)

    def _make_source(self):
        return text_source(self.config.model, arm_urdf(link_lengths=self.link_lengths))

    @classmethod
    def check_config(cls, config, *, plant_link_lengths=None):
        """Raises RrArmError for link lengths or a home bend out of range, or keys it cannot take.

        Its closed-form inverse and its ring are those of the tip ``ee`` in
        x and y, of both joints: it tracks [x, y], without a tool offset or a
        locked joint (a model file of your own takes those).
        """
        # More coordinates than its two joints is any arm's refusal (ArmModel.kinematics).
        if len(config.task_coordinates) <= 2 and list(config.task_coordinates) != ["x", "y"]:
            raise RrArmError(
                f"arm.task_coordinates: the shipped 2R ({RR_ARM_MODEL}) tracks [x, y], "
                f"got {shown(config.task_coordinates)}; for another task use a model file of "
                f"your own"
            )
        for field_name, value in (
            ("arm.end_effector_offset", config.end_effector_offset),
            ("arm.locked_joints", config.locked_joints),
        ):
            if value:
                raise RrArmError(
                    f"{field_name}: the shipped 2R ({RR_ARM_MODEL}) takes none (its inverse "
                    f"is of its tip ee, with both joints); leave it null, or use a model file "
                    f"of your own"
                )
        if config.link_lengths is not None:
            _check_lengths("arm.link_lengths", config.link_lengths)
        if plant_link_lengths is not None:
            _check_lengths("plant_link_lengths", plant_link_lengths)
        if config.home_bend is not None and not 0.0 < config.home_bend < math.pi / 2:
            raise RrArmError(
                f"arm.home_bend: must lie in (0, π/2) = (0, 1.5708) rad, got {config.home_bend}"
            )

    def default_home(self):
        """θ1 = θ2 = δθ."""
        return np.full(2, self.home_bend)

    def _symbolic_kinematics(self):
        """The shipped 2R's kinematics with symbolic link lengths, bound to this arm's.

        Derived once per process and task: every 2R of a sweep shares them.
        """
        config = self.config
        structure = _symbolic_structure(
            config.base_frame, config.end_effector_frame, tuple(config.task_coordinates)
        )
        return structure.with_values(self.link_lengths)

    def _analytic_joint_path(self, path, trajectory):
        """The analytic joint path, once the goal, the waypoints and the path are in the ring.

        Raises:
            RrArmError: a goal or waypoint outside the ring, or a path that
                leaves it (naming the time and the point).
        """
        analytic = AnalyticJointPath(
            path=path, link_lengths=self.link_lengths, home_bend=self.home_bend
        )
        named_points = [("trajectory.goal", trajectory.goal)] + [
            (f"trajectory.waypoints[{i}]", p) for i, p in enumerate(trajectory.waypoints)
        ]
        for field_name, p in named_points:
            if not self.workspace.contains(p):
                raise RrArmError(
                    f"{field_name}: ({p[0]:.6g}, {p[1]:.6g}) has radius {math.hypot(*p):.6g} m, "
                    f"outside the constrained workspace: allowed radius "
                    f"{self.workspace.describe()}"
                )
        check_path_in_workspace(path=path, workspace=self.workspace)
        return analytic

    def simulated(self, *, plant_model=None, plant_link_lengths=None):
        """The simulated arm: this 2R with ``plant_link_lengths``, or ``plant_model``'s arm."""
        if plant_link_lengths is None:
            return super().simulated(plant_model=plant_model)
        self.check_config(self.config, plant_link_lengths=plant_link_lengths)
        return Planar2R(dataclasses.replace(self.config, link_lengths=list(plant_link_lengths)))

    def mismatched(self, scenario):
        """The report's model uncertainty: 0.55/0.45 m links."""
        return {"plant_link_lengths": list(RR_MISMATCHED_LINK_LENGTHS)}

    def null_values(self):
        return {
            "arm.link_lengths": list(self.link_lengths),
            "arm.home_bend": self.home_bend,
            "plant_link_lengths": list(self.link_lengths),
        }


# The FixedOffsetFrames whose x offsets are the link lengths: where joint2
# and the ee frame sit on link1 and link2.
LENGTH_FRAMES = (("joint2_parent", 0), ("ee_joint_parent", 0))


@functools.cache
def _symbolic_structure(base_frame, end_effector_frame, task_coordinates):
    """The SymbolicKinematics of the shipped 2R with its link lengths as parameters."""
    config = ArmConfig(
        base_frame=base_frame,
        end_effector_frame=end_effector_frame,
        task_coordinates=list(task_coordinates),
    )
    # The shipped file itself, read as any model file's arm (its 0.5 m links
    # are the parameters' values there).
    shipped = ArmModel(config).kinematics()
    return SymbolicKinematics(shipped, parameters=LENGTH_FRAMES)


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


def _rewritten_urdf(lengths):
    template, shipped_ixx = _urdf_template()
    values = {}
    for i, length in enumerate(lengths):
        rod = LINK_MASS * length**2 / 12.0
        values.update(
            {
                f"length{i}": repr(length),
                f"half{i}": repr(length / 2),
                f"rod{i}": repr(rod),
                # The moment about the link's own axis may not exceed the other
                # two's sum (the triangle inequality), which a short link's would.
                f"ixx{i}": repr(min(shipped_ixx[i], rod)),
            }
        )
    return template.format(**values)


@functools.cache
def _urdf_template():
    """The shipped URDF with a format field for each value that follows from the lengths.

    Made once: formatting it for each pair of lengths costs microseconds
    where parsing and writing the XML again costs a millisecond (a sweep's
    cases each have their own).

    Returns:
        (template, the shipped links' ixx).
    """
    robot = ET.fromstring((models_directory() / "rr_arm.urdf").read_text())
    shipped_ixx = []
    for i, name in enumerate(("link1", "link2")):
        link = robot.find(f"link[@name='{name}']")
        link.find("inertial/origin").set("xyz", f"{{half{i}}} 0 0")
        inertia = link.find("inertial/inertia")
        shipped_ixx.append(float(inertia.get("ixx")))
        for axis in ("iyy", "izz"):
            inertia.set(axis, f"{{rod{i}}}")
        inertia.set("ixx", f"{{ixx{i}}}")
        for visual in link.findall("visual"):
            cylinder = visual.find("geometry/cylinder")
            origin = visual.find("origin")
            if cylinder is not None:
                cylinder.set("length", f"{{length{i}}}")
                origin.set("xyz", f"{{half{i}}} 0 0")
            elif origin is not None:
                # The sphere that marks the tip of the link.
                origin.set("xyz", f"{{length{i}}} 0 0")
    robot.find("joint[@name='joint2']/origin").set("xyz", "{length0} 0 0")
    robot.find("joint[@name='ee_joint']/origin").set("xyz", "{length1} 0 0")
    return ET.tostring(robot, encoding="unicode"), shipped_ixx


def _check_lengths(field_name, lengths):
    if len(lengths) != 2:
        raise RrArmError(f"{field_name}: must hold two link lengths [L1, L2], got {shown(lengths)}")
    for i, length in enumerate(lengths):
        if not length > 0.0:
            raise RrArmError(f"{field_name}[{i}]: must be positive (> 0 m), got {length}")
        if not MIN_LINK_LENGTH <= length <= MAX_LINK_LENGTH:
            raise RrArmError(
                f"{field_name}[{i}]: must lie in [{MIN_LINK_LENGTH:g}, {MAX_LINK_LENGTH:g}] m, "
                f"got {float(length)!r}"
            )


@dataclasses.dataclass(frozen=True)
class Workspace:
    """The shipped 2R's ring, where the elbow angle stays in [δθ, π − δθ].

    Attributes:
        inner_radius: r(π − δθ), the radius of the hole around the base (m).
        outer_radius: r(δθ), the reach of the almost straight arm (m).
    """

    inner_radius: float
    outer_radius: float

    def contains(self, p):
        """Whether the point (m, x–y) lies in the ring, boundaries included."""
        radius = math.hypot(p[0], p[1])
        return (
            self.inner_radius - _BOUNDARY_TOLERANCE
            <= radius
            <= self.outer_radius + _BOUNDARY_TOLERANCE
        )

    def describe(self):
        return f"[{self.inner_radius:.6g}, {self.outer_radius:.6g}] m"


def reach(link_lengths, elbow_angle):
    """Distance from the 2R's base to its tip at the elbow angle θ2 (m)."""
    l1, l2 = link_lengths
    return math.sqrt(l1**2 + l2**2 + 2.0 * l1 * l2 * math.cos(elbow_angle))


def rr_inverse(p, *, link_lengths, home_bend):
    """The shipped 2R's joint angles (rad) that put its tip at p (m), elbow branch θ2 > 0.

    The law of cosines, with the elbow kept within [δθ, π − δθ] so that points
    on the ring's boundary stay on it rather than a rounding beyond it.
    """
    x, y = float(p[0]), float(p[1])
    l1, l2 = link_lengths
    cos_elbow = (x**2 + y**2 - l1**2 - l2**2) / (2.0 * l1 * l2)
    elbow = math.acos(min(1.0, max(-1.0, cos_elbow)))
    elbow = min(max(elbow, home_bend), math.pi - home_bend)
    shoulder = math.atan2(y, x) - math.atan2(l2 * math.sin(elbow), l1 + l2 * math.cos(elbow))
    return np.array([shoulder, elbow])


def rr_inverse_many(points, *, link_lengths, home_bend):
    """rr_inverse of each row of ``points`` (N×2, m): N×2 joint angles (rad)."""
    points = np.asarray(points, dtype=float)
    x, y = points[:, 0], points[:, 1]
    l1, l2 = link_lengths
    cos_elbow = (x**2 + y**2 - l1**2 - l2**2) / (2.0 * l1 * l2)
    elbow = np.clip(np.arccos(np.clip(cos_elbow, -1.0, 1.0)), home_bend, math.pi - home_bend)
    shoulder = np.arctan2(y, x) - np.arctan2(l2 * np.sin(elbow), l1 + l2 * np.cos(elbow))
    return np.column_stack([shoulder, elbow])


class AnalyticJointPath:
    """θ̄(t) = IK(p(t)) for the shipped 2R, in closed form at any time.

    Args:
        path: p(t), a 2×1 trajectory (m).
        link_lengths: [L1, L2] (m).
        home_bend: δθ (rad), which bounds the elbow angle.
    """

    def __init__(self, *, path, link_lengths, home_bend):
        self._path = path
        self._link_lengths = tuple(link_lengths)
        self._home_bend = home_bend

    def value(self, time):
        """θ̄(t) (rad)."""
        return rr_inverse(
            self._path.value(time)[:, 0],
            link_lengths=self._link_lengths,
            home_bend=self._home_bend,
        )

    def values(self, times):
        """θ̄ at each of ``times`` (N×2, rad)."""
        return rr_inverse_many(
            self._path.vector_values(np.asarray(times, dtype=float)).T,
            link_lengths=self._link_lengths,
            home_bend=self._home_bend,
        )


def check_path_in_workspace(*, path, workspace):
    """Raises if the shipped 2R's path leaves its ring, checked every millisecond.

    Raises:
        RrArmError: naming the first time and point where the path leaves the
            ring, and whether it crosses the hole or leaves the outer boundary.
    """
    count = max(2, math.ceil(path.end_time() / PATH_CHECK_SPACING) + 1)
    times = np.linspace(path.start_time(), path.end_time(), count)
    p = path.vector_values(times)
    radius = np.hypot(p[0], p[1])
    inside = workspace.inner_radius - 1e-9 <= radius
    within = radius <= workspace.outer_radius + 1e-9
    for ok, what in ((inside, "crosses the inner hole"), (within, "leaves the outer ring")):
        if not ok.all():
            i = int(np.argmin(ok))
            breaks = path.get_segment_times()
            segment = min(int(np.searchsorted(breaks, times[i], side="right")) - 1, len(breaks) - 2)
            a, b = path.value(breaks[segment]).ravel(), path.value(breaks[segment + 1]).ravel()
            raise RrArmError(
                f"trajectory: the straight segment from ({a[0]:.4g}, {a[1]:.4g}) to "
                f"({b[0]:.4g}, {b[1]:.4g}) {what} at t = {times[i]:.3f} s, "
                f"point ({p[0, i]:.4g}, {p[1, i]:.4g}) with radius {radius[i]:.4g} m; "
                f"allowed radius {workspace.describe()}"
            )
