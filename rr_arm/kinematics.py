"""Kinematics of an arm from its MultibodyPlant, and the shipped 2R's ring and analytic IK.

``ArmKinematics`` evaluates the plant point by point. ``SymbolicKinematics``
takes the plant's own forward kinematics as Drake symbolic expressions
(``MultibodyPlant.ToSymbolic``), once per model, and evaluates them in C++
(``EndEffectorPosition``, a SymbolicVectorSystem) or vectorized over many
joint positions at once in numpy (the path checks, the logs).
"""

import dataclasses
import math
import operator

import numpy as np
from pydrake.multibody.tree import FrameIndex, JacobianWrtVariable
from pydrake.symbolic import Expression, ExpressionKind, Jacobian, MakeVectorVariable, Variable
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import SymbolicVectorSystem

from rr_arm.arm import (
    TASK_AXES,
    is_rr_arm,
    kinematic_plant,
    rr_home_bend,
    rr_link_lengths,
)
from rr_arm.caches import Cache
from rr_arm.errors import RrArmError
from rr_arm.limits import shown, shown_text

# Points on a workspace boundary (the home pose's tip is one) pass this slack (m).
_BOUNDARY_TOLERANCE = 1e-9


def task_rows(task_coordinates):
    """The rows of a world position that ``task_coordinates`` (e.g. ["x", "z"]) pick."""
    return [TASK_AXES.index(axis) for axis in task_coordinates]


class ArmKinematics:
    """Forward kinematics and the task Jacobian of an arm, from its MultibodyPlant.

    The tracked point is the origin of ``end_effector_frame``; the task is the
    world coordinates ``task_coordinates`` of it (m of x, y, z). The plant's
    positions are the n joint positions θ (rad or m). ``forward`` is
    ``CalcPointsPositions`` and ``jacobian`` is
    ``CalcJacobianTranslationalVelocity`` (with respect to q̇), each
    restricted to the task's rows.

    Args:
        plant: a finalized MultibodyPlant of the arm alone (only its joints
            have positions). It is not changed; this object keeps a context.
        end_effector_frame: a Frame of ``plant``.
        task_coordinates: a subset of ``("x", "y", "z")``, in that order.
        home: the joint positions where the arm starts; None for the plant's
            default positions.
    """

    def __init__(self, *, plant, end_effector_frame, task_coordinates, home=None):
        self.plant = plant
        self.task_coordinates = tuple(task_coordinates)
        self._rows = task_rows(self.task_coordinates)
        self._context = plant.CreateDefaultContext()
        self._ee_frame = end_effector_frame
        self._world_frame = plant.world_frame()
        self._origin = np.zeros(3)
        self.num_joints = plant.num_positions()
        self.num_task_coordinates = len(self._rows)
        self._joints = moving_joints(plant)
        self.joint_names = tuple(joint.name() for joint in self._joints)
        self.lower_limits = plant.GetPositionLowerLimits()
        self.upper_limits = plant.GetPositionUpperLimits()
        self.home_joint_positions = (
            plant.GetDefaultPositions() if home is None else np.asarray(home, dtype=float)
        )

    @property
    def end_effector_frame(self):
        return self._ee_frame

    def forward(self, joint_positions):
        """The tracked point's task coordinates p (m) at the joint positions."""
        return self.world_position(joint_positions)[self._rows]

    def world_position(self, joint_positions):
        """The tracked point p_WE in the world (m, x–y–z) at the joint positions."""
        self.plant.SetPositions(self._context, joint_positions)
        return self.plant.CalcPointsPositions(
            self._context, self._ee_frame, self._origin, self._world_frame
        )[:, 0]

    def jacobian(self, joint_positions):
        """The m×n task Jacobian ∂p/∂θ (m/rad or m/m) at the joint positions."""
        self.plant.SetPositions(self._context, joint_positions)
        J = self.plant.CalcJacobianTranslationalVelocity(
            self._context,
            JacobianWrtVariable.kQDot,
            self._ee_frame,
            self._origin,
            self._world_frame,
            self._world_frame,
        )
        return J[self._rows, :]

    def link_points(self, joint_positions):
        """Where the arm's joints and the tracked point are, in the world (m), k×3.

        Each joint's origin in order (those that coincide with the point before
        them left out) and the tracked point: the polyline that draws the arm.
        """
        self.plant.SetPositions(self._context, joint_positions)
        frames = [joint.frame_on_child() for joint in self._joints] + [self._ee_frame]
        points = []
        for frame in frames:
            p = self.plant.CalcPointsPositions(
                self._context, frame, self._origin, self._world_frame
            )[:, 0]
            if not points or np.linalg.norm(p - points[-1]) > 1e-12:
                points.append(p)
        return np.array(points)

    def limits_violation(self, joint_positions, *, tolerance=1e-9):
        """The index of the first joint outside its limits, or None."""
        q = np.asarray(joint_positions, dtype=float)
        outside = (q < self.lower_limits - tolerance) | (q > self.upper_limits + tolerance)
        return int(np.argmax(outside)) if outside.any() else None


def moving_joints(plant):
    """The plant's joints that have positions, in the order of the plant's positions."""
    joints = [plant.get_joint(index) for index in plant.GetJointIndices()]
    return sorted(
        (joint for joint in joints if joint.num_positions()), key=lambda j: j.position_start()
    )


def make_arm_kinematics(config):
    """The ArmKinematics of an ArmConfig, with its home pose checked.

    Raises:
        RrArmError: naming the arm field at fault: a model that does not load,
            an unknown frame, task coordinates that are not a subset of x, y,
            z in order or are more than the joints, a home of the wrong
            length or outside the joint limits.
    """
    check_task_coordinates(config.task_coordinates)
    plant = kinematic_plant(config)
    if not plant.HasFrameNamed(config.end_effector_frame):
        names = sorted({plant.get_frame(FrameIndex(i)).name() for i in range(plant.num_frames())})
        raise RrArmError(
            f"arm.end_effector_frame: {shown_text(config.model)} has no frame "
            f"{shown(config.end_effector_frame)}; its frames are {', '.join(names[:20])}"
        )
    n, m = plant.num_positions(), len(config.task_coordinates)
    if m > n:
        raise RrArmError(
            f"arm.task_coordinates: {m} coordinates "
            f"{shown(list(config.task_coordinates))} are more "
            f"than the {n} joints of {shown_text(config.model)} can track"
        )
    kinematics = ArmKinematics(
        plant=plant,
        end_effector_frame=plant.GetFrameByName(config.end_effector_frame),
        task_coordinates=config.task_coordinates,
        home=_home(config, n),
    )
    joint = kinematics.limits_violation(kinematics.home_joint_positions)
    if joint is not None:
        raise RrArmError(
            f"arm.home[{joint}]: {kinematics.home_joint_positions[joint]:.6g} lies outside "
            f"{kinematics.joint_names[joint]}'s limits "
            f"[{kinematics.lower_limits[joint]:.6g}, {kinematics.upper_limits[joint]:.6g}]"
        )
    return kinematics


def check_task_coordinates(task_coordinates):
    """Raises unless the task coordinates are a non-empty subset of x, y, z, in that order."""
    coordinates = list(task_coordinates)
    if (
        not coordinates
        or any(axis not in TASK_AXES for axis in coordinates)
        or coordinates != sorted(set(coordinates), key=TASK_AXES.index)
    ):
        raise RrArmError(
            f"arm.task_coordinates: must be a non-empty subset of x, y, z in that order "
            f"(e.g. [x, y] or [x, y, z]), got {shown(coordinates)}"
        )


def _home(config, num_joints):
    if config.home is None:
        if is_rr_arm(config):
            return np.full(2, rr_home_bend(config))
        return None
    if len(config.home) != num_joints:
        raise RrArmError(
            f"arm.home: must hold one position per joint ({num_joints} for "
            f"{shown_text(config.model)}), "
            f"got {len(config.home)}"
        )
    return np.asarray(config.home, dtype=float)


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


def rr_workspace(config):
    """The shipped 2R's Workspace ring for an ArmConfig, or None for any other arm."""
    if not is_rr_arm(config):
        return None
    lengths, bend = rr_link_lengths(config), rr_home_bend(config)
    return Workspace(inner_radius=reach(lengths, math.pi - bend), outer_radius=reach(lengths, bend))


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


# numpy's function for each unary or binary kind of Drake expression.
_NUMPY_FUNCTIONS = {
    ExpressionKind.Sin: np.sin,
    ExpressionKind.Cos: np.cos,
    ExpressionKind.Tan: np.tan,
    ExpressionKind.Asin: np.arcsin,
    ExpressionKind.Acos: np.arccos,
    ExpressionKind.Atan: np.arctan,
    ExpressionKind.Atan2: np.arctan2,
    ExpressionKind.Sinh: np.sinh,
    ExpressionKind.Cosh: np.cosh,
    ExpressionKind.Tanh: np.tanh,
    ExpressionKind.Exp: np.exp,
    ExpressionKind.Log: np.log,
    ExpressionKind.Sqrt: np.sqrt,
    ExpressionKind.Abs: np.abs,
    ExpressionKind.Pow: np.power,
    ExpressionKind.Div: operator.truediv,
    ExpressionKind.Min: np.minimum,
    ExpressionKind.Max: np.maximum,
}


def _numpy_function(expression, variables):
    """A function of an N×n array of ``variables``' values that evaluates ``expression`` (N)."""
    index = {variable.get_id(): i for i, variable in enumerate(variables)}

    def build(e):
        kind = e.get_kind()
        _, args = e.Unapply()
        if kind == ExpressionKind.Constant:
            value = float(args[0])
            return lambda Q: np.full(len(Q), value)
        if kind == ExpressionKind.Var:
            column = index[args[0].get_id()]
            return lambda Q: Q[:, column]
        parts = [
            build(arg) if isinstance(arg, Expression) else build(Expression(arg)) for arg in args
        ]
        if kind == ExpressionKind.Add:
            return lambda Q: sum(part(Q) for part in parts)
        if kind == ExpressionKind.Mul:
            return lambda Q: math.prod(part(Q) for part in parts)
        if kind not in _NUMPY_FUNCTIONS:
            raise NotImplementedError(f"no numpy form for a {kind} expression")
        function = _NUMPY_FUNCTIONS[kind]
        return lambda Q: function(*(part(Q) for part in parts))

    return build(expression)


class SymbolicKinematics:
    """An arm's forward kinematics and task Jacobian as Drake symbolic expressions.

    They come from the arm's own MultibodyPlant converted to symbolic scalars
    (``ToSymbolic`` and ``CalcPointsPositions`` of the tracked point), so they
    are the plant's kinematics to rounding; the Jacobian is their exact
    derivative. ``forward`` and ``jacobian`` evaluate them vectorized.

    Args:
        kinematics: the ArmKinematics of the arm.
    """

    def __init__(self, kinematics):
        plant = kinematics.plant.ToSymbolic()
        context = plant.CreateDefaultContext()
        self.joint_positions = MakeVectorVariable(kinematics.num_joints, "q")
        plant.SetPositions(context, self.joint_positions)
        frame = plant.GetFrameByName(
            kinematics.end_effector_frame.name(),
            kinematics.end_effector_frame.model_instance(),
        )
        world = plant.CalcPointsPositions(context, frame, np.zeros(3), plant.world_frame())[:, 0]
        self.position = np.array([world[row] for row in task_rows(kinematics.task_coordinates)])
        # Made when first used: a simulated arm needs the forward kinematics
        # only.
        self._forward = None
        self._jacobian = None

    def forward(self, joint_positions):
        """The task coordinates (N×m, m) at each row of ``joint_positions`` (N×n)."""
        if self._forward is None:
            self._forward = [_numpy_function(e, self.joint_positions) for e in self.position]
        Q = np.atleast_2d(np.asarray(joint_positions, dtype=float))
        return np.column_stack([f(Q) for f in self._forward])

    def jacobian(self, joint_positions):
        """The task Jacobians (N×m×n) at each row of ``joint_positions`` (N×n)."""
        if self._jacobian is None:
            self._jacobian = [
                [_numpy_function(e, self.joint_positions) for e in row]
                for row in Jacobian(self.position, self.joint_positions)
            ]
        Q = np.atleast_2d(np.asarray(joint_positions, dtype=float))
        return np.stack([np.column_stack([f(Q) for f in row]) for row in self._jacobian], axis=1)


_symbolic_kinematics = Cache("symbolic_kinematics", size=64)


def symbolic_kinematics(kinematics):
    """The SymbolicKinematics of an arm, made once per plant, frame and task in a process."""
    key = (
        id(kinematics.plant),
        kinematics.end_effector_frame.name(),
        kinematics.task_coordinates,
    )
    # The plant is kept with its entry, so its id cannot be reused.
    entry = _symbolic_kinematics.get(
        key, lambda: (kinematics.plant, SymbolicKinematics(kinematics))
    )
    return entry[1]


class EndEffectorPosition(Diagram):
    """The tracked point of an arm at the joint positions on its input, computed in C++.

    .. pydrake_system::

        name: EndEffectorPosition
        input_ports:
        - joint_positions
        output_ports:
        - ee_position

    ``joint_positions`` is θ (n, rad or m); ``ee_position`` is p, the tracked
    point's task coordinates (m), direct feedthrough. Inside is a Drake
    SymbolicVectorSystem of the plant's own forward kinematics
    (SymbolicKinematics). It carries one continuous state with zero
    dynamics: Drake 1.51 aborts on a stateless SymbolicVectorSystem in a
    continuous-time diagram.

    Args:
        kinematics: the ArmKinematics of the arm whose tip is measured.
    """

    def __init__(self, *, kinematics):
        super().__init__()
        symbolic = symbolic_kinematics(kinematics)
        placeholder = Variable("zero_dynamics")
        builder = DiagramBuilder()
        forward = builder.AddNamedSystem(
            "forward_kinematics",
            SymbolicVectorSystem(
                state=[placeholder],
                input=symbolic.joint_positions,
                dynamics=[Expression(0.0)],
                output=symbolic.position,
            ),
        )
        builder.ExportInput(forward.get_input_port(), "joint_positions")
        builder.ExportOutput(forward.get_output_port(), "ee_position")
        builder.BuildInto(self)

    def get_joint_positions_input_port(self):
        return self.GetInputPort("joint_positions")

    def get_ee_position_output_port(self):
        return self.GetOutputPort("ee_position")
