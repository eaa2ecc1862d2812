"""The one exception type that rr_arm raises for a user's bad input."""


class RrArmError(ValueError):
    """A scenario, an argument or a point that rr_arm cannot accept.

    The message is one line that names the offending field and, where there is
    one, the allowed range. The command-line interface prints it and exits with
    status 2.

    Attributes:
        field: the dotted scenario key that the error is about (e.g.
            ``"controller.R"``); a tuple of keys for a combination that
            none of them is refused for alone (e.g. a control period that
            does not divide the knot period); None where the raiser names
            no key. It is data beside the message, which stays as given.
    """

    def __init__(self, *args, field=None):
        super().__init__(*args)
        self.field = field


class SimulationError(RrArmError):
    """A simulation that cannot go on: the message names the simulated time and the cause.

    It is raised for an integrator that needs steps below its minimum (a loop
    too stiff for the scenario's integrator) and for a non-finite signal, and
    is a bad input in the command line's terms (exit status 2): the scenario
    asks for something that cannot be simulated.
    """
