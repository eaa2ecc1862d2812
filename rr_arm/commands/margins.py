"""Print how slowly and how late the sampled controller may act.

Print the stability margins of a scenario's controller when it samples at a
fixed rate on a delayed measurement: the largest stable control period, the
largest stable delay at the scenario's period, and a table over periods that
divide the knot period. Predicted from the gains at every held knot
(rr_arm.margins); without scenario options, the report's.
"""

from rr_arm.commands.common import Command, design
from rr_arm.margins import control_periods, largest_stable_delay_samples, sampling_margins


def run(args, outputs):
    scenario_design = design(args, outputs)
    scenario = scenario_design.scenario
    schedule = scenario_design.law.schedule
    margins = sampling_margins(
        schedule, control_period=scenario.controller.control_period, delay=scenario.sensor.delay
    )
    for line in margins.lines():
        print(line)
    print("control period (s)  largest stable delay (s)  (along the path / at the goal)")
    for period in control_periods(scenario.trajectory.knot_period):
        at = sampling_margins(schedule, control_period=period)
        goal = largest_stable_delay_samples(period * at.goal_rate)
        path = "unstable" if at.largest_stable_delay is None else f"{at.largest_stable_delay:.4g}"
        goal = "unstable" if goal < 0 else f"{goal * period:.4g}"
        print(f"  {period:<17.4g} {path:>10} / {goal}")


COMMAND = Command("margins", __doc__, lambda parser: None, run)
