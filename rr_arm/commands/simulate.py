"""Simulate one scenario; print its metrics and write its samples as CSV.

Simulate one scenario, print its metrics, and write every sampled signal as
CSV (for the 2R: time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2; for
other arms the tracked positions and joints it has, and for a pose task the
tool's quaternion qw,qx,qy,qz of its world orientation after the positions).
The joints' names, in the CSV's order, are printed with the metrics.
"""

from rr_arm.arm import RR_ARM_MODEL
from rr_arm.commands.common import Command, Output, load
from rr_arm.limits import shown_text
from rr_arm.metric_format import metric_lines
from rr_arm.run import simulate

# The metrics it prints, in order; a pose task's run adds its orientation's.
SHOWN_METRICS = (
    "rms_error_to_reference",
    "rms_error_to_path",
    "final_error",
    "rms_orientation_error_to_path",
    "max_orientation_error_to_path",
    "final_orientation_error",
    "peak_joint_speed",
    "peak_joint_torque",
    "peak_torque_to_limit",
)


def add_options(parser):
    parser.add_argument(
        "--output", metavar="run.csv", help="CSV file to write (written atomically)"
    )


def run(args, outputs):
    scenario = load(args, outputs)
    result = simulate(scenario)
    metrics = result.metrics()
    name = args.scenario_name or args.scenario_file
    if name is None:
        # Text merged over the defaults: the report's arm, or the model it names.
        model = scenario.arm.model
        name = "report" if model == RR_ARM_MODEL else f"{shown_text(model)} (text over report)"
    print(
        f"scenario {name}: {len(result.time)} samples over {result.time[-1]:g} s; "
        f"{result.outcome()}"
    )
    joints = result.joint_names or ()
    count = len(joints)
    columns = f"theta1…theta{count} and u1…u{count}"
    if result.joint_torques is not None:
        columns = f"theta1…theta{count}, u1…u{count}, tau1_cmd…tau{count}_cmd and tau1…tau{count}"
    print(f"joints, as the CSV's {columns}: {', '.join(joints)}")
    for line in metric_lines(metrics, SHOWN_METRICS):
        print(line)
    for note in result.notes():
        print(f"note: {note}")
    if args.output is not None:
        result.to_csv(args.output)
        print(f"wrote {args.output}")


COMMAND = Command(
    "simulate", __doc__, add_options, run, outputs=(Output("--output", "file", names=("run.csv",)),)
)
