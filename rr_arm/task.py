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

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_POINT_COORDINATE, shown

# The task coordinates a task may track, in the order they must be listed:
# the tool's world position, then its rotation vector's world components.
POSITION_AXES = ("x", "y", "z")
ROTATION_AXES = ("rx", "ry", "rz")
TASK_AXES = POSITION_AXES + ROTATION_AXES
# The signal's quaternion components, as CSV columns name them.
QUATERNION_COMPONENTS = ("qw", "qx", "qy", "qz")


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


def quaternion_product(a, b):
    """a ⊗ b of quaternions (…×4, w first), vectorized."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _rotation_error(q, r):
    """The rotation vector of q ⊗ r* for two quaternions (w first), in plain floats: 3 floats.

    rotation_vector(quaternion_product(q, conjugate(r))) for one pair, at a
    tenth of the cost: what a law evaluates at every derivative evaluation.
    """
    qw, qx, qy, qz = q
    rw, rx, ry, rz = r
    w = qw * rw + qx * rx + qy * ry + qz * rz
    x = -qw * rx + qx * rw - qy * rz + qz * ry
    y = -qw * ry + qx * rz + qy * rw - qz * rx
    z = -qw * rz - qx * ry + qy * rx + qz * rw
    s = math.sqrt(x * x + y * y + z * z)
    aw = abs(w)
    factor = 2.0 / aw if s <= 1e-9 * aw else 2.0 * math.atan2(s, aw) / s
    if w < 0.0:
        factor = -factor
    return (factor * x, factor * y, factor * z)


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
    q = np.asarray(q, dtype=float)
    w, v = q[..., :1], q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    aw = np.abs(w)
    # 2 atan2(s, |w|) / s, which is 2 / |w| to rounding below s = 1e-9 |w|.
    small = s <= 1e-9 * aw
    factor = np.where(
        small,
        2.0 / np.where(small, aw, 1.0),
        2.0 * np.arctan2(s, aw) / np.where(small, 1.0, s),
    )
    return np.where(w < 0.0, -factor, factor) * v


def exponential(rotation):
    """The unit quaternion (…×4, w first) of rotation vectors (…×3, rad): the exp map."""
    rotation = np.asarray(rotation, dtype=float)
    angle = np.linalg.norm(rotation, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(θ/2)/θ, which is 1/2 − θ²/48 near 0.
    sinc = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5)
    return np.concatenate([np.cos(half), sinc * rotation], axis=-1)


@dataclasses.dataclass(frozen=True)
class TaskSpace:
    """The tracked coordinates of the tool: m task coordinates, positions (m) and rotations (rad).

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
    def has_orientation(self):
        """Whether any rotation is tracked: the task is a pose task."""
        return bool(self.rotations)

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
        return len(self.positions) + (4 if self.has_orientation else 0)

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
        if not self.has_orientation:
            return position
        return np.concatenate([position, np.asarray(quaternions, dtype=float)], axis=-1)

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

    @functools.cached_property
    def spatial_rows(self):
        """The rows of a spatial velocity [ω; v] (world frame) that are the task's, in its order."""
        return np.array([3 + row for row in self.rows] + self.rotation_rows)

    def jacobian(self, translational_jacobian, angular_jacobian=None):
        """The task's rows of the tool's Jacobians (3×n each, v and ω in the world): m×n."""
        if not self.has_orientation:
            return translational_jacobian[self.rows, :]
        return np.vstack([angular_jacobian, translational_jacobian])[self.spatial_rows]

    def error(self, measured, reference):
        """e, the task coordinates of measured signals against reference ones (…×m).

        The positions' x − x_ref, then the tracked components of the rotation
        vector of R_WT R_WR⁻¹ (rad, world frame): what the laws feed back.
        """
        measured, reference = np.asarray(measured), np.asarray(reference)
        difference = self.position(measured) - self.position(reference)
        if not self.has_orientation:
            return difference
        if measured.ndim == 1 and reference.ndim == 1:
            rotation = np.array(
                _rotation_error(
                    self.quaternion(measured).tolist(), self.quaternion(reference).tolist()
                )
            )
            return np.concatenate([difference, rotation[self.rotation_rows]])
        rotation = rotation_vector(
            quaternion_product(self.quaternion(measured), conjugate(self.quaternion(reference)))
        )
        return np.concatenate([difference, rotation[..., self.rotation_rows]], axis=-1)

    def error_function(self):
        """``error`` as a function of (measured, reference), the fastest there is for the task.

        For a position task, numpy's subtract: what a law's evaluation at
        every derivative evaluation calls.
        """
        return self.error if self.has_orientation else np.subtract

    def aligned(self, signals, references):
        """``signals`` with each quaternion on the hemisphere of its reference's (…×signal).

        q and −q are the same orientation; logged on the reference's side, a
        signal's quaternion does not jump where the reference's does not.
        """
        signals = np.array(signals, dtype=float)
        if not self.has_orientation:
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
        if not self.has_orientation:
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

    def columns(self, suffix=""):
        """CSV column names of the signal, each followed by ``suffix``: "x_ref", "qw_ref"."""
        names = self.positions + (QUATERNION_COMPONENTS if self.has_orientation else ())
        return tuple(f"{name}{suffix}" for name in names)
