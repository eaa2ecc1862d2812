"""The task space: which coordinates of the tracked point are tracked, and what they mean.

One object, a ``TaskSpace``, owns what the rest of rr_arm would otherwise
assume in many places: which world coordinates are tracked, how they are read
from the tracked point's world position and the rows of its Jacobian, the
error between a measured and a reference value, and the names and units that
CSV headers, tables and plots use. Every coordinate today is a position in
metres whose errors subtract; another kind of coordinate (an orientation, say)
is added here, with its own rows, error and units, and nowhere else.
"""

import dataclasses

import numpy as np

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_POINT_COORDINATE, shown

# The world coordinates of the tracked point a task may track, in the order
# they must be listed.
TASK_AXES = ("x", "y", "z")


def check_task_coordinates(task_coordinates):
    """Raises unless the task coordinates are a non-empty subset of x, y, z, in that order."""
    coordinates = list(task_coordinates) if isinstance(task_coordinates, (list, tuple)) else None
    if (
        not coordinates
        or any(axis not in TASK_AXES for axis in coordinates)
        or coordinates != sorted(set(coordinates), key=TASK_AXES.index)
    ):
        raise RrArmError(
            f"arm.task_coordinates: must be a non-empty subset of x, y, z in that order "
            f"(e.g. [x, y] or [x, y, z]), got {shown(task_coordinates)}"
        )


@dataclasses.dataclass(frozen=True)
class TaskSpace:
    """The tracked coordinates x of the tracked point: m world positions (m).

    Attributes:
        coordinates: their names, a subset of ("x", "y", "z") in that order.
    """

    coordinates: tuple

    def __post_init__(self):
        check_task_coordinates(self.coordinates)
        object.__setattr__(self, "coordinates", tuple(self.coordinates))

    @property
    def size(self):
        """m, the number of tracked coordinates."""
        return len(self.coordinates)

    @property
    def rows(self):
        """The rows of a world position (x, y, z) that the task tracks."""
        return [TASK_AXES.index(axis) for axis in self.coordinates]

    @property
    def units(self):
        """The unit of each coordinate."""
        return ("m",) * self.size

    @property
    def labels(self):
        """Each coordinate with its unit, for axes and tables: "x (m)"."""
        return tuple(
            f"{name} ({unit})" for name, unit in zip(self.coordinates, self.units, strict=True)
        )

    def from_world(self, positions):
        """The task coordinates of world positions p_WE (…×3, m): …×m."""
        return np.asarray(positions)[..., self.rows]

    def to_world(self, values):
        """World positions (…×3, m) with the task coordinates ``values`` (…×m) and 0 elsewhere."""
        values = np.asarray(values, dtype=float)
        world = np.zeros(values.shape[:-1] + (3,))
        world[..., self.rows] = values
        return world

    def jacobian(self, translational_jacobian):
        """The task's rows of the tracked point's translational Jacobian (3×n): m×n."""
        return translational_jacobian[self.rows, :]

    def error(self, measured, reference):
        """x − x_ref, coordinate by coordinate (…×m): what the laws feed back."""
        return np.asarray(measured) - np.asarray(reference)

    def distance(self, measured, reference):
        """|x − x_ref| (m) of each row of ``measured`` and ``reference``: the tracking error."""
        return np.linalg.norm(self.error(measured, reference), axis=-1)

    def check_point(self, field_name, point):
        """Raises unless ``point`` is one value per coordinate, each within MAX_POINT_COORDINATE."""
        if len(point) != self.size:
            raise RrArmError(
                f"{field_name}: must be a point [{', '.join(self.coordinates)}] in metres "
                f"(arm.task_coordinates), got {shown(point)}"
            )
        for i, value in enumerate(point):
            if not abs(value) <= MAX_POINT_COORDINATE:
                raise RrArmError(
                    f"{field_name}[{i}]: must lie within ±{MAX_POINT_COORDINATE:g} m, got {value!r}"
                )

    def columns(self, suffix=""):
        """CSV column names of the coordinates, each followed by ``suffix``: "x_ref"."""
        return tuple(f"{name}{suffix}" for name in self.coordinates)
