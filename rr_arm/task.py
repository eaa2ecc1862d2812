"""The task space: which coordinates of the tool are tracked, and what they mean.

One object, a ``TaskSpace``, owns what the rest of rr_arm would otherwise
assume in many places: which coordinates are tracked, how they are read from
the tool frame's world pose and the rows of its spatial Jacobian, the error
between a measured and a reference value, and the names and units that CSV
headers, tables and plots use.

A task tracks any of the tool's world position coordinates ``x, y, z`` (m)
and any of ``rx, ry, rz`` (rad): the world-frame components of the rotation
vector (angle-axis, the log map) of R_WT R_WR⁻¹, the rotation from the
reference orientation R_WR to the tool's R_WT. Its m *task coordinates* are
those errors: what Q weighs, what the gains act on, and what a law feeds
back. The *signal* a task measures is the tool's tracked position
coordinates followed, when any rotation is tracked, by the unit quaternion
(w, x, y, z) of R_WT: positions subtract, orientations do not.
"""

import dataclasses
import functools
import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.symbolic import atan2, if_then_else, sqrt

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_POINT_COORDINATE, shown

# The task coordinates a task may track, in the order they must be listed:
# the tool's world position, then its rotation vector's world components.
POSITION_AXES = ("x", "y", "z")
ROTATION_AXES = ("rx", "ry", "rz")
TASK_AXES = POSITION_AXES + ROTATION_AXES
# The signal's quaternion components, as CSV columns name them.
QUATERNION_COMPONENTS = ("qw", "qx", "qy", "qz")
# The tool frame's origin, the tracked point (m, in the tool frame).
_ORIGIN = np.zeros(3)


def check_task_coordinates(task_coordinates):
    """Raises unless the task coordinates are a non-empty subset of x … rz, in that order."""
    coordinates = list(task_coordinates) if isinstance(task_coordinates, (list, tuple)) else None
    if (
        not coordinates
        or any(axis not in TASK_AXES for axis in coordinates)
        or coordinates != sorted(set(coordinates), key=TASK_AXES.index)
        or not any(axis in POSITION_AXES for axis in coordinates)
    ):
        raise RrArmError(
            f"arm.task_coordinates: must be a subset of x, y, z, rx, ry, rz in that order with "
            f"at least one of x, y, z (e.g. [x, y] or [x, y, z, rx, ry, rz]), "
            f"got {shown(task_coordinates)}"
        )


@dataclasses.dataclass(frozen=True)
class _Arithmetic:
    """The functions the log map needs, for one kind of number.

    Attributes:
        sqrt: the square root.
        atan2: the two-argument arc tangent.
        where: ``where(condition, a, b)``: a where the condition holds, else b.
    """

    sqrt: object
    atan2: object
    where: object


# Plain floats, what a law evaluates at every derivative evaluation; numpy
# arrays, elementwise; and Drake symbolic expressions, which a
# SymbolicVectorSystem evaluates in C++.
_FLOATS = _Arithmetic(sqrt=math.sqrt, atan2=math.atan2, where=lambda c, a, b: a if c else b)
_ARRAYS = _Arithmetic(sqrt=np.sqrt, atan2=np.arctan2, where=np.where)
_EXPRESSIONS = _Arithmetic(sqrt=sqrt, atan2=atan2, where=if_then_else)


def _product(a, b):
    """a ⊗ b of quaternions given as their components (w, x, y, z), of any kind of number."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _conjugate(q):
    """q* of a quaternion given as its components (w, x, y, z)."""
    w, x, y, z = q
    return (w, -x, -y, -z)


def _log(q, arithmetic):
    """The rotation vector (x, y, z; rad, angle in [0, π]) of a quaternion's components.

    The log map: angle θ = 2 atan2(|v|, |w|), about v/|v|, with q and −q the
    same rotation. q need not be unit: the angle and axis do not change with
    its length. Each branch divides by a number that is not zero where the
    other is taken, as arrays and expressions evaluate both.
    """
    w, x, y, z = q
    s = arithmetic.sqrt(x * x + y * y + z * z)
    aw = abs(w)
    # 2 atan2(s, |w|) / s, which is 2 / |w| to rounding below s = 1e-9 |w|.
    small = s <= 1e-9 * aw
    factor = arithmetic.where(
        small,
        2.0 / arithmetic.where(small, aw, 1.0),
        2.0 * arithmetic.atan2(s, aw) / arithmetic.where(small, 1.0, s),
    )
    signed = arithmetic.where(w < 0.0, -factor, factor)
    return (signed * x, signed * y, signed * z)


def _components(q):
    """The components (w, x, y, z) of quaternions (…×4, w first), each of shape …."""
    q = np.asarray(q, dtype=float)
    return tuple(q[..., i] for i in range(4))


def quaternion_product(a, b):
    """a ⊗ b of quaternions (…×4, w first), vectorized."""
    return np.stack(_product(_components(a), _components(b)), axis=-1)


def conjugate(q):
    """q* (…×4, w first)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


def rotation_vector(q):
    """The rotation vector (…×3, rad, angle in [0, π]) of quaternions q (…×4, w first).

    The log map: angle θ = 2 atan2(|v|, |w|), about v/|v|, with q and −q the
    same rotation. q need not be unit: the angle and axis do not change with
    its length.
    """
    return np.stack(_log(_components(q), _ARRAYS), axis=-1)


def exponential(rotation):
    """The unit quaternion (…×4, w first) of rotation vectors (…×3, rad): the exp map."""
    rotation = np.asarray(rotation, dtype=float)
    angle = np.linalg.norm(rotation, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(θ/2)/θ, which is 1/2 − θ²/48 near 0.
    sinc = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5)
    return np.concatenate([np.cos(half), sinc * rotation], axis=-1)


def _rotation_error(q, r, arithmetic):
    """The rotation vector of q ⊗ r* (x, y, z; rad) of two quaternions' components (w first)."""
    return _log(_product(q, _conjugate(r)), arithmetic)


def _angle_metric_names(angle):
    """The metrics of a run's ``angle`` error (degrees), in the order tables show them."""
    return (f"rms_{angle}_error_to_path", f"max_{angle}_error_to_path", f"final_{angle}_error")


@dataclasses.dataclass(frozen=True)
class TaskSpace:
    """The tracked coordinates of the tool: m task coordinates, positions (m) and rotations (rad).

    Everything that depends on which coordinates are tracked is a member:
    the signal and its Jacobian rows read from the plant, the error and its
    C++ form, the pose and the IK constraints of a signal, the angles and
    metrics a run reports, the CSV columns.

    Attributes:
        coordinates: their names, a subset of TASK_AXES in that order with at
            least one position.
    """

    coordinates: tuple

    def __post_init__(self):
        check_task_coordinates(self.coordinates)
        object.__setattr__(self, "coordinates", tuple(self.coordinates))

    @property
    def size(self):
        """m, the number of task coordinates."""
        return len(self.coordinates)

    @functools.cached_property
    def positions(self):
        """The tracked position coordinates, e.g. ("x", "y")."""
        return tuple(axis for axis in self.coordinates if axis in POSITION_AXES)

    @functools.cached_property
    def rotations(self):
        """The tracked rotation coordinates, e.g. ("rx", "ry", "rz"); () for a position task."""
        return tuple(axis for axis in self.coordinates if axis in ROTATION_AXES)

    @functools.cached_property
    def tracks_point_only(self):
        """Whether only the tool point p_WT is tracked.

        Then the signal is coordinates of p_WT alone (``from_world``, which
        symbolic kinematics evaluate too), the error is their difference
        x − x0, and a path of the signal is its own design path.
        """
        return not self.rotations

    @functools.cached_property
    def rows(self):
        """The rows of a world position (x, y, z) that the task tracks."""
        return [POSITION_AXES.index(axis) for axis in self.positions]

    @functools.cached_property
    def rotation_rows(self):
        """The rows of a world rotation vector or angular velocity that the task tracks."""
        return [ROTATION_AXES.index(axis) for axis in self.rotations]

    @functools.cached_property
    def signal_size(self):
        """The size of the measured signal: the positions, and 4 for the quaternion if any."""
        return len(self.positions) + (4 if self.rotations else 0)

    @property
    def units(self):
        """The unit of each task coordinate."""
        return tuple("rad" if axis in ROTATION_AXES else "m" for axis in self.coordinates)

    @property
    def labels(self):
        """Each task coordinate with its unit, for axes and tables: "x (m)"."""
        return tuple(
            f"{name} ({unit})" for name, unit in zip(self.coordinates, self.units, strict=True)
        )

    def from_world(self, positions):
        """The tracked position coordinates of world positions p_WT (…×3, m)."""
        return np.asarray(positions)[..., self.rows]

    def from_pose(self, positions, quaternions=None):
        """The signal of world positions (…×3, m) and quaternions of R_WT (…×4, w first)."""
        position = self.from_world(positions)
        if not self.rotations:
            return position
        return np.concatenate([position, np.asarray(quaternions, dtype=float)], axis=-1)

    def signal(self, plant, context, frame):
        """The signal of ``frame`` (the tool) of ``plant`` at the positions in ``context``.

        ``CalcPointsPositions`` of the frame's origin for a task that tracks
        the point only; the translation and the quaternion of
        ``CalcRelativeTransform`` otherwise.
        """
        if self.tracks_point_only:
            point = plant.CalcPointsPositions(context, frame, _ORIGIN, plant.world_frame())
            return point[self.rows, 0]
        X_WT = plant.CalcRelativeTransform(context, plant.world_frame(), frame)
        return self.from_pose(X_WT.translation(), X_WT.rotation().ToQuaternion().wxyz())

    def jacobian(self, plant, context, frame):
        """The m×n task Jacobian of ``frame`` (the tool) of ``plant`` at ``context``'s positions.

        The task's rows of ``CalcJacobianTranslationalVelocity`` (with respect
        to q̇, world frame) for a task that tracks the point only, of
        ``CalcJacobianSpatialVelocity`` [ω; v] otherwise: ė = J θ̇ for a fixed
        reference (to first order in the rotation error).
        """
        world = plant.world_frame()
        arguments = (context, JacobianWrtVariable.kQDot, frame, _ORIGIN, world, world)
        if self.tracks_point_only:
            return plant.CalcJacobianTranslationalVelocity(*arguments)[self.rows, :]
        return plant.CalcJacobianSpatialVelocity(*arguments)[self.spatial_rows]

    def position(self, signals):
        """The tracked position coordinates (…×p, m) of signals."""
        return np.asarray(signals)[..., : len(self.positions)]

    def quaternion(self, signals):
        """The quaternions (…×4) of signals of a pose task."""
        return np.asarray(signals)[..., len(self.positions) :]

    def to_world(self, values):
        """World positions (…×3, m) with the signals' positions and 0 elsewhere."""
        values = self.position(np.asarray(values, dtype=float))
        world = np.zeros(values.shape[:-1] + (3,))
        world[..., self.rows] = values
        return world

    def pose(self, signal):
        """The RigidTransform X_WT of one signal.

        The translation's untracked coordinates are zero, and the rotation
        the identity for a task that tracks the point only.
        """
        translation = self.to_world(signal)
        if self.tracks_point_only:
            return RigidTransform(translation)
        q = self.quaternion(signal)
        return RigidTransform(RotationMatrix(Quaternion(q / np.linalg.norm(q))), translation)

    def add_ik_constraints(self, ik, *, plant, frame, signal):
        """Constrains Drake's InverseKinematics ``ik`` to put ``frame`` of ``plant`` at ``signal``.

        The tracked position coordinates exactly, and the orientation when
        all three rotations are tracked; a subset of the rotations is left
        to the caller (rr_arm.joint_path's Gauss–Newton steps).
        """
        lower, upper = np.full(3, -np.inf), np.full(3, np.inf)
        lower[self.rows] = upper[self.rows] = self.position(signal)
        ik.AddPositionConstraint(frame, _ORIGIN, plant.world_frame(), lower, upper)
        if len(self.rotations) == 3:
            ik.AddOrientationConstraint(
                plant.world_frame(), self.pose(signal).rotation(), frame, RotationMatrix(), 0.0
            )

    @functools.cached_property
    def spatial_rows(self):
        """The rows of a spatial velocity [ω; v] (world frame) that are the task's, in its order."""
        return np.array([3 + row for row in self.rows] + self.rotation_rows)

    @functools.cached_property
    def velocity_flags(self):
        """Which of a spatial velocity [ω; v] (world frame) the task tracks: 6 booleans.

        What Drake's DifferentialInverseKinematicsParameters'
        ``set_end_effector_velocity_flag`` takes.
        """
        return [i in self.rotation_rows for i in range(3)] + [i in self.rows for i in range(3)]

    def error(self, measured, reference):
        """e, the task coordinates of measured signals against reference ones (…×m).

        The positions' x − x_ref, then the tracked components of the rotation
        vector of R_WT R_WR⁻¹ (rad, world frame): what the laws feed back.
        """
        measured, reference = np.asarray(measured), np.asarray(reference)
        difference = self.position(measured) - self.position(reference)
        if self.tracks_point_only:
            return difference
        if measured.ndim == 1 and reference.ndim == 1:
            # In plain floats: a tenth of numpy's cost on one pair.
            rotation = np.array(
                _rotation_error(
                    self.quaternion(measured).tolist(), self.quaternion(reference).tolist(), _FLOATS
                )
            )
            return np.concatenate([difference, rotation[self.rotation_rows]])
        rotation = np.stack(
            _rotation_error(
                _components(self.quaternion(measured)),
                _components(self.quaternion(reference)),
                _ARRAYS,
            ),
            axis=-1,
        )
        return np.concatenate([difference, rotation[..., self.rotation_rows]], axis=-1)

    def error_function(self):
        """``error`` as a function of (measured, reference), the fastest there is for the task.

        For a task that tracks the point only, numpy's subtract: what a law's
        evaluation at every derivative evaluation calls.
        """
        return np.subtract if self.tracks_point_only else self.error

    def error_expressions(self, measured, reference):
        """``error`` as Drake symbolic expressions of two symbolic signals: m expressions.

        The same arithmetic as ``error``, for a SymbolicVectorSystem to
        evaluate in C++ (rr_arm.law_systems.TaskError).
        """
        p = len(self.positions)
        difference = [measured[i] - reference[i] for i in range(p)]
        if self.tracks_point_only:
            return difference
        rotation = _rotation_error(measured[p:], reference[p:], _EXPRESSIONS)
        return difference + [rotation[i] for i in self.rotation_rows]

    def aligned(self, signals, references):
        """``signals`` with each quaternion on the hemisphere of its reference's (…×signal).

        q and −q are the same orientation; logged on the reference's side, a
        signal's quaternion does not jump where the reference's does not.
        """
        signals = np.array(signals, dtype=float)
        if not self.rotations:
            return signals
        q = self.quaternion(signals)
        flip = np.sum(q * self.quaternion(references), axis=-1) < 0.0
        signals[..., len(self.positions) :] = np.where(flip[..., None], -q, q)
        return signals

    def rate(self, signals, signal_rates):
        """The task velocity (…×m: m/s, then rad/s) of signals moving at ``signal_rates``.

        The positions' rates, then the tracked components of the world
        angular velocity ω = 2 q̇ ⊗ q* (vector part) of a unit quaternion.
        """
        signals, signal_rates = np.asarray(signals), np.asarray(signal_rates)
        velocity = self.position(signal_rates)
        if not self.rotations:
            return velocity
        q, q_dot = self.quaternion(signals), self.quaternion(signal_rates)
        omega = 2.0 * quaternion_product(q_dot, conjugate(q))[..., 1:]
        return np.concatenate([velocity, omega[..., self.rotation_rows]], axis=-1)

    def distance(self, measured, reference):
        """|x − x_ref| (m) of each row: the position error of the tracked position coordinates."""
        measured, reference = np.asarray(measured), np.asarray(reference)
        return np.linalg.norm(self.position(measured) - self.position(reference), axis=-1)

    def angle(self, measured, reference):
        """The orientation error (rad) of each row: |e| of the tracked rotation components."""
        error = self.error(measured, reference)
        return np.linalg.norm(error[..., len(self.positions) :], axis=-1)

    @functools.cached_property
    def angle_names(self):
        """The angles a run of the task reports besides its distance: ("orientation",) or ()."""
        return ("orientation",) if self.rotations else ()

    def angles(self, measured, reference):
        """Each of ``angle_names`` of measured signals against reference ones: rad, per row."""
        return {name: self.angle(measured, reference) for name in self.angle_names}

    @functools.cached_property
    def angle_metric_names(self):
        """The metrics ``angle_metrics`` gives, in the order tables show them."""
        return tuple(name for angle in self.angle_names for name in _angle_metric_names(angle))

    def angle_metrics(self, measured, path, goal):
        """A run's metrics of each of ``angle_names`` (degrees), a dict of floats.

        ``rms_orientation_error_to_path`` and ``max_orientation_error_to_path``
        over the samples, ``final_orientation_error`` to the goal at the last
        sample; nothing for a task that tracks the point only.
        """
        to_path = self.angles(measured, path)
        final = self.angles(np.asarray(measured)[-1], goal)
        metrics = {}
        for angle in self.angle_names:
            degrees = np.degrees(to_path[angle])
            values = (np.sqrt(np.mean(degrees**2)), degrees.max(), np.degrees(final[angle]))
            metrics |= {
                name: float(value)
                for name, value in zip(_angle_metric_names(angle), values, strict=True)
            }
        return metrics

    def check_point(self, field_name, point):
        """Raises unless ``point`` is one value per position coordinate, within the bound."""
        if len(point) != len(self.positions):
            raise RrArmError(
                f"{field_name}: must be a point [{', '.join(self.positions)}] in metres "
                f"(the position coordinates of arm.task_coordinates), got {shown(point)}"
            )
        for i, value in enumerate(point):
            if not abs(value) <= MAX_POINT_COORDINATE:
                raise RrArmError(
                    f"{field_name}[{i}]: must lie within ±{MAX_POINT_COORDINATE:g} m, got {value!r}"
                )

    def check_orientation(self, field_name, value):
        """Raises unless the task tracks a rotation and ``value`` is a roll-pitch-yaw (rad)."""
        if not self.rotations:
            raise RrArmError(
                f"{field_name}: needs a task that tracks the orientation (rx, ry or rz in "
                f"arm.task_coordinates); leave it null or empty"
            )
        if len(value) != 3 or not all(abs(angle) <= 2.0 * math.pi for angle in value):
            raise RrArmError(
                f"{field_name}: must be [roll, pitch, yaw] in rad, each within ±2π, "
                f"got {shown(value)}"
            )

    def columns(self, suffix=""):
        """CSV column names of the signal, each followed by ``suffix``: "x_ref", "qw_ref"."""
        names = self.positions + (QUATERNION_COMPONENTS if self.rotations else ())
        return tuple(f"{name}{suffix}" for name in names)
