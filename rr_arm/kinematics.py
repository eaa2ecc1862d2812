"""Kinematics of the 2R arm from a MultibodyPlant, its constrained workspace and analytic IK."""

import dataclasses
import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from rr_arm.arm import EE_FRAME_NAME, AddArm
from rr_arm.errors import RrArmError

# Points on a workspace boundary (the home pose's tip is one) pass this slack (m).
_BOUNDARY_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True)
class Workspace:
    """The ring the end effector may visit: the elbow angle stays in [δθ, π − δθ].

    Attributes:
        inner_radius: r(π − δθ), the radius of the hole around the base (m).
        outer_radius: r(δθ), the reach of the almost straight arm (m).
    """

    inner_radius: float
    outer_radius: float

    def contains(self, p_WE):
        """Whether the point (m) lies in the ring, boundaries included."""
        radius = math.hypot(p_WE[0], p_WE[1])
        return (
            self.inner_radius - _BOUNDARY_TOLERANCE
            <= radius
            <= self.outer_radius + _BOUNDARY_TOLERANCE
        )

    def describe(self):
        return f"[{self.inner_radius:.6g}, {self.outer_radius:.6g}] m"


def reach(link_lengths, elbow_angle):
    """Distance from the base to the tip at the given elbow angle θ2 (m)."""
    l1, l2 = link_lengths
    return math.sqrt(l1**2 + l2**2 + 2.0 * l1 * l2 * math.cos(elbow_angle))


class ArmKinematics:
    """Forward kinematics and Jacobian of the arm from a MultibodyPlant, and analytic IK.

    FK and the Jacobian come from the plant built from the URDF
    (``CalcPointsPositions`` and ``CalcJacobianTranslationalVelocity`` of the
    ``ee`` frame); IK is the law of cosines on the home pose's elbow branch
    (θ2 > 0), restricted to the constrained workspace.

    Args:
        link_lengths: [L1, L2] in metres.
        home_bend: δθ (rad), the home pose θ1 = θ2 = δθ and the workspace limit.
    """

    def __init__(self, *, link_lengths, home_bend):
        if not 0.0 < home_bend < math.pi / 2:
            raise RrArmError(f"arm.home_bend: must lie in (0, π/2) rad, got {home_bend}")
        self.plant = MultibodyPlant(time_step=0.0)
        AddArm(plant=self.plant, link_lengths=link_lengths)
        self.plant.Finalize()
        self.link_lengths = tuple(float(length) for length in link_lengths)
        self.home_bend = float(home_bend)
        self.workspace = Workspace(
            inner_radius=reach(self.link_lengths, math.pi - self.home_bend),
            outer_radius=reach(self.link_lengths, self.home_bend),
        )
        self._context = self.plant.CreateDefaultContext()
        self._ee_frame = self.plant.GetFrameByName(EE_FRAME_NAME)
        self._world_frame = self.plant.world_frame()
        self._origin = np.zeros(3)

    @property
    def home_joint_positions(self):
        """θ1 = θ2 = δθ (rad)."""
        return np.array([self.home_bend, self.home_bend])

    def forward(self, joint_positions):
        """The end-effector position p_WE (m, x–y) at the joint angles (rad)."""
        self.plant.SetPositions(self._context, joint_positions)
        p_WE = self.plant.CalcPointsPositions(
            self._context, self._ee_frame, self._origin, self._world_frame
        )
        return p_WE[:2, 0]

    def link_points(self, joint_positions):
        """The base, elbow and tip positions (m, x–y), 3×2, from the plant's frames.

        These are the origins of the ``base`` and ``link2`` body frames and the
        ``ee`` frame of the URDF model, for drawing the arm.
        """
        self.plant.SetPositions(self._context, joint_positions)
        frames = (
            self.plant.GetBodyByName("base").body_frame(),
            self.plant.GetBodyByName("link2").body_frame(),
            self._ee_frame,
        )
        return np.array(
            [
                self.plant.CalcPointsPositions(
                    self._context, frame, self._origin, self._world_frame
                )[:2, 0]
                for frame in frames
            ]
        )

    def jacobian(self, joint_positions):
        """The 2×2 translational Jacobian ∂p_WE/∂θ (m/rad) at the joint angles."""
        self.plant.SetPositions(self._context, joint_positions)
        J = self.plant.CalcJacobianTranslationalVelocity(
            self._context,
            JacobianWrtVariable.kQDot,
            self._ee_frame,
            self._origin,
            self._world_frame,
            self._world_frame,
        )
        return J[:2, :]

    def inverse(self, p_WE):
        """The joint angles (rad) that put the tip at p_WE, elbow branch θ2 > 0.

        Raises:
            RrArmError: p_WE lies outside the constrained workspace.
        """
        x, y = float(p_WE[0]), float(p_WE[1])
        if not self.workspace.contains((x, y)):
            raise RrArmError(
                f"point ({x:.6g}, {y:.6g}) has radius {math.hypot(x, y):.6g} m, "
                f"outside the constrained workspace {self.workspace.describe()}"
            )
        l1, l2 = self.link_lengths
        cos_elbow = (x**2 + y**2 - l1**2 - l2**2) / (2.0 * l1 * l2)
        elbow = math.acos(min(1.0, max(-1.0, cos_elbow)))
        # Keep boundary points on the δθ limits rather than a rounding beyond them.
        elbow = min(max(elbow, self.home_bend), math.pi - self.home_bend)
        shoulder = math.atan2(y, x) - math.atan2(l2 * math.sin(elbow), l1 + l2 * math.cos(elbow))
        return np.array([shoulder, elbow])


class EndEffectorPosition(LeafSystem):
    """The tip position of an arm at the joint angles on its input.

    .. pydrake_system::

        name: EndEffectorPosition
        input_ports:
        - joint_positions
        output_ports:
        - ee_position

    ``joint_positions`` is [θ1, θ2] (rad); ``ee_position`` is p_WE, the tip in
    the world x–y plane (m), from ``kinematics.forward`` (MultibodyPlant FK).

    Args:
        kinematics: the ArmKinematics of the arm whose tip is measured.
    """

    def __init__(self, *, kinematics):
        super().__init__()
        self._kinematics = kinematics
        self._joint_positions_input_port = self.DeclareVectorInputPort("joint_positions", 2)
        self._ee_position_output_port = self.DeclareVectorOutputPort(
            "ee_position",
            2,
            self._CalcEePosition,
            prerequisites_of_calc={
                self.input_port_ticket(self._joint_positions_input_port.get_index())
            },
        )

    def get_joint_positions_input_port(self):
        return self._joint_positions_input_port

    def get_ee_position_output_port(self):
        return self._ee_position_output_port

    def _CalcEePosition(self, context, output):
        theta = self._joint_positions_input_port.Eval(context)
        output.SetFromVector(self._kinematics.forward(theta))
