"""Running a scenario: check it, design it once, build its closed loop and simulate it."""

from rr_arm.design import make_design
from rr_arm.scenario import Scenario
from rr_arm.simulation import simulate_design


def simulate(scenario):
    """Simulates a scenario and returns its samples, a SimulationResult.

    The steps of rr_arm, each taking what the one before made:
    ``make_design`` (the arm, the path, its nominal joint path and the law,
    checked), ``MakeClosedLoop`` (the diagram) and ``simulate_design`` (Drake's
    Simulator, recorded).

    Raises:
        RrArmError: naming the scenario field at fault, or the simulated time
            and the cause of a run that cannot go on.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(
            f"simulate: scenario must be a Scenario (from load_scenario), "
            f"got {type(scenario).__name__}"
        )
    design = make_design(scenario)
    return simulate_design(design)
