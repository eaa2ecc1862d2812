"""The TVLQR block as a remote arm's controller: a joint status in, a joint position command out.

Whatever carries the messages (rr_arm.lcm_controller puts it on LCM),
AddRemoteController adds the controller's behaviour behind ports named
after the messages' fields:

    status_time, joint_position_measured → the tool's kinematics
        → the law (sampled every control period) → u → Integrator
        → PeriodEnd → joint_position_commanded, stamped command_time

Each command is a joint position: the integral of the law's velocity
command up to the next sample, ∫₀^{t_{n+1}} u = θ_c(t_n) + u_n·T, where
the block's command takes the arm by then; it is sent just after each
sample t_n. A StaleLink ends the run when the newest status has not changed
for the status timeout, and a LinkRecorder records each control sample, as
``simulate`` records one (rr_arm.results), with when the status it used was
made and when the command went out.
"""

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, OutputPort

from rr_arm.link import PUBLISH_OFFSET, StaleLink, WallClock, wall_clock


class PeriodEnd(LeafSystem):
    """θ_c + u·(t_{n+1} − t): where the held command u takes the joints by the next sample.

    .. pydrake_system::

        name: PeriodEnd
        input_ports:
        - joint_positions
        - joint_velocity_command
        output_ports:
        - position

    Inputs ``joint_positions`` (the integral of u) and
    ``joint_velocity_command`` (u, held over [t_n, t_{n+1})); output
    ``position`` (n).
    """

    def __init__(self, *, num_joints, period):
        super().__init__()
        self._period = period
        self._q = self.DeclareVectorInputPort("joint_positions", num_joints)
        self._u = self.DeclareVectorInputPort("joint_velocity_command", num_joints)
        self.DeclareVectorOutputPort("position", num_joints, self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        remaining = (math.floor(t / self._period + 1e-9) + 1) * self._period - t
        output.SetFromVector(self._q.Eval(context) + remaining * self._u.Eval(context))


class _Rows(list):
    """A LinkRecorder's rows: appended to as the run goes, never updated.

    A Context's copies share them, as they share a log: Drake copies
    abstract state at every update, and a copy of every row each time
    would cost the run's length squared.
    """

    def __deepcopy__(self, memo):
        return self


class LinkRecorder(LeafSystem):
    """Records each control sample: what was measured and commanded, and when (wall clock).

    .. pydrake_system::

        name: LinkRecorder
        input_ports:
        - status_time
        - measurement
        - reference
        - joint_positions
        - joint_velocity_command
        - position_sent

    Just after each sample t_n it reads the stamp and joints of the status
    the sample used, the measured tool signal y_n, the reference, the
    command u_n and the joint position sent, and the wall clock;
    ``rows(context)`` holds them, in its abstract state, from the
    simulation's initialization on.
    """

    def __init__(self, *, period, num_joints, signal_size):
        super().__init__()
        ports = {
            "status_time": 1,
            "measurement": signal_size,
            "reference": signal_size,
            "joint_positions": num_joints,
            "joint_velocity_command": num_joints,
            "position_sent": num_joints,
        }
        self._ports = {
            name: self.DeclareVectorInputPort(name, size) for name, size in ports.items()
        }
        self._rows = int(self.DeclareAbstractState(AbstractValue.Make(_Rows())))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(period, PUBLISH_OFFSET, self._record)

    def rows(self, context):
        """The rows recorded in ``context``: dicts of each input, ``time`` and ``send_time``."""
        return context.get_abstract_state(self._rows).get_value()

    def _initialize(self, context, state):
        state.get_mutable_abstract_state(self._rows).set_value(_Rows())

    def _record(self, context):
        row = {name: np.array(port.Eval(context)) for name, port in self._ports.items()}
        row["time"] = context.get_time() - PUBLISH_OFFSET
        row["send_time"] = wall_clock()
        self.rows(context).append(row)


@dataclasses.dataclass
class RemoteController:
    """The handles of AddRemoteController's systems, and its command's ports.

    Attributes:
        law: the TrackingLawPorts of the block (rr_arm.controller).
        recorder: the LinkRecorder.
        stale: the StaleLink of the status's time.
        command_time: the output port of the command's time (s, the
            controller's clock on the wall).
        joint_position_commanded: the output port of its joint positions (n).
    """

    law: object
    recorder: LinkRecorder
    stale: StaleLink
    command_time: OutputPort
    joint_position_commanded: OutputPort


def AddRemoteController(
    *,
    builder,
    design,
    initial_joint_positions,
    status_timeout,
    status_time,
    joint_position_measured,
):
    """Adds the controller's behaviour to ``builder`` (see the module docstring).

    Args:
        builder: a DiagramBuilder.
        design: the Design to run, planned from ``initial_joint_positions``;
            its controller must have a control period.
        initial_joint_positions: the measured joints the run starts from.
        status_timeout: how long the status may stay the same (s).
        status_time: the output port of the newest status's time (s).
        joint_position_measured: the output port of its measured joints (n).

    Returns:
        A RemoteController.
    """
    from pydrake.systems.primitives import Demultiplexer, Integrator, Multiplexer, ZeroOrderHold

    from rr_arm.controller import AddTrackingLaw
    from rr_arm.kinematics import AddEndEffectorPosition

    period = design.controller.control_period
    n = design.kinematics.num_joints
    tool = AddEndEffectorPosition(
        builder=builder, kinematics=design.kinematics, name="arm_kinematics"
    )
    builder.Connect(joint_position_measured, tool.get_input_port())
    law = AddTrackingLaw(
        builder=builder, law=design.law, config=design.controller, name="tvlqr_controller"
    )
    for port in law.ee_position:
        builder.Connect(tool.get_output_port(), port)
    integrator = builder.AddNamedSystem("command_integrator", Integrator(n))
    integrator.set_default_integral_value(initial_joint_positions)
    builder.Connect(law.joint_velocity_command, integrator.get_input_port())
    ahead = builder.AddNamedSystem("command_position", PeriodEnd(num_joints=n, period=period))
    builder.Connect(integrator.get_output_port(), ahead.GetInputPort("joint_positions"))
    builder.Connect(law.joint_velocity_command, ahead.GetInputPort("joint_velocity_command"))
    clock = builder.AddNamedSystem("command_clock", WallClock())
    stale = builder.AddNamedSystem("status_watchdog", StaleLink(timeout=status_timeout))
    builder.Connect(status_time, stale.get_stamp_input_port())
    recorder = builder.AddNamedSystem(
        "recorder",
        LinkRecorder(period=period, num_joints=n, signal_size=design.task.signal_size),
    )
    # The status's stamp and joints as the law's sample took them at t_n
    # (its measurement hold): a status handed on after the sample is the next row's.
    sampled = builder.AddNamedSystem("sampled_status", Multiplexer([1, n]))
    builder.Connect(status_time, sampled.get_input_port(0))
    builder.Connect(joint_position_measured, sampled.get_input_port(1))
    held = builder.AddNamedSystem("sampled_status_hold", ZeroOrderHold(period, 1 + n))
    builder.Connect(sampled.get_output_port(), held.get_input_port())
    split = builder.AddNamedSystem("sampled_status_split", Demultiplexer([1, n]))
    builder.Connect(held.get_output_port(), split.get_input_port())
    for name, port in (
        ("status_time", split.get_output_port(0)),
        ("measurement", law.measurement),
        ("reference", law.reference),
        ("joint_positions", split.get_output_port(1)),
        ("joint_velocity_command", law.joint_velocity_command),
        ("position_sent", ahead.get_output_port()),
    ):
        builder.Connect(port, recorder.GetInputPort(name))
    return RemoteController(law, recorder, stale, clock.get_output_port(), ahead.get_output_port())
