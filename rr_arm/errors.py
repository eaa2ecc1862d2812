"""The one exception type that rr_arm raises for a user's bad input."""


class RrArmError(ValueError):
    """A scenario, an argument or a point that rr_arm cannot accept.

    The message is one line that names the offending field and, where there is
    one, the allowed range. The command-line interface prints it and exits with
    status 2.
    """
