"""Kinematics of an arm from its MultibodyPlant: point by point, symbolic, and as a system.

``ArmKinematics`` evaluates the plant point by point for a TaskSpace.
``SymbolicKinematics`` takes the plant's own forward kinematics as Drake
symbolic expressions (``MultibodyPlant.ToSymbolic``), once per arm, and
evaluates them in C++ (``EndEffectorPosition``, a SymbolicVectorSystem) or
vectorized over many joint positions at once in numpy (the path checks, the
logs). Nothing here knows a particular arm: the shipped 2R's closed forms
live in rr_arm.planar_2r.
"""

import copy
import math
import operator

import numpy as np
from pydrake.math import RigidTransform_
from pydrake.multibody.tree import BodyIndex
from pydrake.symbolic import Expression, ExpressionKind, Jacobian, MakeVectorVariable, Variable
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import SymbolicVectorSystem

from rr_arm.task import TaskSpace

# The most joints whose tip kinematics are evaluated from symbolic
# expressions: beyond, the expressions grow faster than they save (on a
# 7-joint arm one derivative evaluation of the symbolic tip took 94 µs
# against 21 µs for the plant's own kinematics).
SYMBOLIC_MAX_JOINTS = 3


class ArmKinematics:
    """Forward kinematics and the task Jacobian of an arm, from its MultibodyPlant.

    The tool is ``end_effector_frame``, its origin the tracked point; the
    task is the TaskSpace of ``task_coordinates``. The plant's positions are
    the n joint positions θ (rad or m). ``forward`` is the tool's signal and
    ``jacobian`` the task's rows of the tool's Jacobian, as the task reads
    them from the plant (TaskSpace.signal and TaskSpace.jacobian).

    Evaluated for many joint positions at once (``forwards``,
    ``jacobians``), a small arm's task that tracks the point only uses its
    SymbolicKinematics, vectorized in numpy; any other (more than
    SYMBOLIC_MAX_JOINTS joints, or a pose task) evaluates the plant point by
    point, which costs less than expressions that grow with every joint.

    Args:
        plant: a finalized MultibodyPlant of the arm alone (only its joints
            have positions). It is not changed; this object keeps a context.
        end_effector_frame: a Frame of ``plant``.
        task_coordinates: a subset of rr_arm.task.TASK_AXES, in that order,
            or a TaskSpace.
        home: the joint positions where the arm starts; None for the plant's
            default positions.
        symbolic: its SymbolicKinematics, if already made (bound to this
            arm); None to derive it from the plant when first used.
    """

    def __init__(self, *, plant, end_effector_frame, task_coordinates, home=None, symbolic=None):
        self.plant = plant
        self.task = (
            task_coordinates
            if isinstance(task_coordinates, TaskSpace)
            else TaskSpace(task_coordinates)
        )
        self.task_coordinates = self.task.coordinates
        self._context = plant.CreateDefaultContext()
        self._ee_frame = end_effector_frame
        self._world_frame = plant.world_frame()
        self._origin = np.zeros(3)
        self.num_joints = plant.num_positions()
        self.num_task_coordinates = self.task.size
        self._joints = moving_joints(plant)
        self.joint_names = tuple(joint.name() for joint in self._joints)
        self.lower_limits = plant.GetPositionLowerLimits()
        self.upper_limits = plant.GetPositionUpperLimits()
        # The joint speed limits the model declares (rad/s or m/s; inf where none).
        self.velocity_limits = plant.GetVelocityUpperLimits()
        self.home_joint_positions = (
            plant.GetDefaultPositions() if home is None else np.asarray(home, dtype=float)
        )
        self._symbolic = symbolic
        self.uses_symbolic = self.task.tracks_point_only and self.num_joints <= (
            SYMBOLIC_MAX_JOINTS
        )

    def with_own_context(self):
        """This object with a plant context of its own, for a system that evaluates it."""
        clone = copy.copy(self)
        clone._context = self.plant.CreateDefaultContext()
        return clone

    @property
    def end_effector_frame(self):
        return self._ee_frame

    @property
    def symbolic(self):
        """The SymbolicKinematics of this arm and task, made when first used."""
        if self._symbolic is None:
            self._symbolic = SymbolicKinematics(self)
        return self._symbolic

    def forward(self, joint_positions):
        """The tool's signal at the joint positions: its tracked positions (m), and quaternion."""
        self.plant.SetPositions(self._context, joint_positions)
        return self._signal()

    def jacobian(self, joint_positions):
        """The m×n task Jacobian (m/rad or m/m; rad/rad) at the joint positions.

        The rate of the task coordinates e: ė = J θ̇ for a fixed reference
        (to first order in the rotation error).
        """
        self.plant.SetPositions(self._context, joint_positions)
        return self._jacobian()

    def forward_and_jacobian(self, joint_positions):
        """``forward`` and ``jacobian`` at the same joint positions, from one plant evaluation."""
        self.plant.SetPositions(self._context, joint_positions)
        return self._signal(), self._jacobian()

    def _signal(self):
        # At the context's positions.
        return self.task.signal(self.plant, self._context, self._ee_frame)

    def _point(self):
        return self.plant.CalcPointsPositions(
            self._context, self._ee_frame, self._origin, self._world_frame
        )[:, 0]

    def _jacobian(self):
        return self.task.jacobian(self.plant, self._context, self._ee_frame)

    def forwards(self, joint_positions):
        """``forward`` at each row of ``joint_positions`` (N×n): N×(signal size)."""
        if self.uses_symbolic:
            try:
                return self.symbolic.forward(joint_positions)
            except (RuntimeError, NotImplementedError):
                pass
        return np.array([self.forward(theta) for theta in np.atleast_2d(joint_positions)])

    def world_position(self, joint_positions):
        """The tracked point p_WE in the world (m, x–y–z) at the joint positions."""
        self.plant.SetPositions(self._context, joint_positions)
        return self._point()

    def jacobians(self, joint_positions):
        """The task Jacobian at each row of ``joint_positions`` (N×n): N×m×n.

        From the symbolic kinematics for a small arm's position task whose
        plant converts to symbolic scalars; point by point otherwise.
        """
        if self.uses_symbolic:
            try:
                return self.symbolic.jacobian(joint_positions)
            except (RuntimeError, NotImplementedError):
                pass
        return np.array([self.jacobian(theta) for theta in joint_positions])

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

    Some of the plant's fixed frame offsets may be kept as symbols, the
    ``parameters``: then the expressions hold for every arm that differs
    from this one only in those offsets (the shipped 2R's link lengths), and
    ``with_values`` binds them to another such arm's without deriving them
    again.

    Args:
        kinematics: the ArmKinematics of the arm.
        parameters: (frame name, axis) of each offset kept as a symbol: the
            axis (0, 1, 2 for x, y, z) of the translation of that
            FixedOffsetFrame in its parent.

    Attributes:
        joint_positions: the variables θ.
        parameters: the variables of the offsets kept as symbols.
        values: the offsets' values for this arm.
    """

    def __init__(self, kinematics, parameters=()):
        plant = kinematics.plant.ToSymbolic()
        context = plant.CreateDefaultContext()
        _give_massless_links_mass(plant, context)
        self.joint_positions = MakeVectorVariable(kinematics.num_joints, "q")
        self.parameters = MakeVectorVariable(len(parameters), "p")
        values = []
        for variable, (name, axis) in zip(self.parameters, parameters, strict=True):
            frame = plant.GetFrameByName(name)
            pose = frame.GetPoseInParentFrame(context)
            translation = pose.translation().copy()
            values.append(translation[axis].Evaluate())
            translation[axis] = Expression(variable)
            frame.SetPoseInParentFrame(
                context, RigidTransform_[Expression](pose.rotation(), translation)
            )
        self.values = np.array(values)
        plant.SetPositions(context, self.joint_positions)
        frame = plant.GetFrameByName(
            kinematics.end_effector_frame.name(),
            kinematics.end_effector_frame.model_instance(),
        )
        world = plant.CalcPointsPositions(context, frame, np.zeros(3), plant.world_frame())[:, 0]
        self._expressions = kinematics.task.from_world(world)
        # Made when first used and shared by with_values: a simulated arm
        # needs the forward kinematics only.
        self._functions = {}
        self._position = None

    def with_values(self, values):
        """The same expressions, bound to another arm's offsets ``values``."""
        bound = copy.copy(self)
        bound.values = np.asarray(values, dtype=float)
        bound._position = None
        return bound

    @property
    def position(self):
        """The task coordinates as expressions of the joint positions alone (this arm's values)."""
        if self._position is None:
            values = dict(zip(self.parameters, self.values, strict=True))
            self._position = np.array([e.Substitute(values) for e in self._expressions])
        return self._position

    def forward(self, joint_positions):
        """The task coordinates (N×m, m) at each row of ``joint_positions`` (N×n)."""
        functions = self._evaluators("forward", lambda: self._expressions)
        Q = self._arguments(joint_positions)
        return np.column_stack([f(Q) for f in functions])

    def jacobian(self, joint_positions):
        """The task Jacobians (N×m×n) at each row of ``joint_positions`` (N×n)."""
        n = len(self.joint_positions)
        functions = self._evaluators(
            "jacobian", lambda: Jacobian(self._expressions, self.joint_positions).ravel()
        )
        Q = self._arguments(joint_positions)
        values = np.column_stack([f(Q) for f in functions])
        return values.reshape(len(Q), -1, n)

    def _evaluators(self, name, expressions):
        # Shared with every copy that with_values made.
        if name not in self._functions:
            variables = [*self.joint_positions, *self.parameters]
            self._functions[name] = [_numpy_function(e, variables) for e in expressions()]
        return self._functions[name]

    def _arguments(self, joint_positions):
        Q = np.atleast_2d(np.asarray(joint_positions, dtype=float))
        return np.column_stack([Q, np.broadcast_to(self.values, (len(Q), len(self.values)))])


def _give_massless_links_mass(plant, context):
    """Sets a unit mass, in ``context``, on each link of a symbolic ``plant`` that has none.

    Drake 1.55 and newer evaluate every link's mass properties before any
    pose (composite bodies), summing them with ``SpatialInertia +=``, which
    divides by the total mass; on Expression scalars a link of mass 0 (a
    URDF link with no ``<inertial>``, such as a tool frame) makes that a
    division by the constant 0, and every kinematics query throws. Poses do
    not depend on masses, so any nonzero mass gives the same expressions.
    """
    for index in range(1, plant.num_bodies()):
        body = plant.get_body(BodyIndex(index))
        if body.default_mass() == 0:
            body.SetMass(context, Expression(1.0))


def AddEndEffectorPosition(*, builder, kinematics, name):
    """Adds the tool kinematics of an arm to ``builder`` and returns the system: θ → signal.

    Its input is θ (n, rad or m), its output the tool's signal (TaskSpace:
    the tracked positions in m, then the quaternion of a pose task), direct
    feedthrough. For an arm whose ArmKinematics ``uses_symbolic``, a Drake
    SymbolicVectorSystem of the plant's own forward kinematics, evaluated in
    C++; it carries one continuous state with zero dynamics, as Drake 1.51
    aborts on a stateless SymbolicVectorSystem in a continuous-time
    diagram. For any other, ToolSignal: the plant's kinematics from one
    context. EndEffectorPosition is the same system with named ports.
    """
    if not kinematics.uses_symbolic:
        return builder.AddNamedSystem(name, ToolSignal(kinematics=kinematics))
    symbolic = kinematics.symbolic
    return builder.AddNamedSystem(
        name,
        SymbolicVectorSystem(
            state=[Variable("zero_dynamics")],
            input=symbolic.joint_positions,
            dynamics=[Expression(0.0)],
            output=symbolic.position,
        ),
    )


class ToolSignal(LeafSystem):
    """The tool's signal at the joint positions on its input, from the arm's MultibodyPlant.

    .. pydrake_system::

        name: ToolSignal
        input_ports:
        - joint_positions
        output_ports:
        - signal

    ``signal`` is ArmKinematics.forward of ``joint_positions``: the tracked
    positions (m), then for a pose task the unit quaternion (w, x, y, z) of
    the tool's orientation in the world; direct feedthrough. The system
    keeps a context of its own for the plant (the plant is not a subsystem).

    Args:
        kinematics: the ArmKinematics of the arm whose tool is measured.
    """

    def __init__(self, *, kinematics):
        super().__init__()
        self._forward = kinematics.with_own_context()
        self.DeclareVectorInputPort("joint_positions", kinematics.num_joints)
        self.DeclareVectorOutputPort("signal", kinematics.task.signal_size, self._CalcSignal)

    def _CalcSignal(self, context, output):
        output.SetFromVector(self._forward.forward(self.get_input_port().Eval(context)))


class EndEffectorPosition(Diagram):
    """The tool's signal of an arm at the joint positions on its input.

    .. pydrake_system::

        name: EndEffectorPosition
        input_ports:
        - joint_positions
        output_ports:
        - ee_position

    ``joint_positions`` is θ (n, rad or m); ``ee_position`` is the tool's
    signal (the tracked positions in m, then a pose task's quaternion),
    direct feedthrough. Inside is the system of AddEndEffectorPosition.

    Args:
        kinematics: the ArmKinematics of the arm whose tip is measured.
    """

    def __init__(self, *, kinematics):
        super().__init__()
        builder = DiagramBuilder()
        forward = AddEndEffectorPosition(
            builder=builder, kinematics=kinematics, name="forward_kinematics"
        )
        builder.ExportInput(forward.get_input_port(), "joint_positions")
        builder.ExportOutput(forward.get_output_port(), "ee_position")
        builder.BuildInto(self)

    def get_joint_positions_input_port(self):
        return self.GetInputPort("joint_positions")

    def get_ee_position_output_port(self):
        return self.GetOutputPort("ee_position")
