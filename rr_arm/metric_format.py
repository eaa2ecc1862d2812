"""How numbers of a run are shown: one line each, fixed-width text tables, Markdown cells.

A Column says how one number of a row (a dict, e.g. SimulationResult.metrics())
is shown: its heading, its unit, the scale from SI to that unit, and its
width and decimals. ``metric_lines``, ``text_table`` and ``cell`` are the
one way rr_arm turns metrics into text.
"""

import dataclasses


@dataclasses.dataclass(frozen=True)
class Column:
    """One number of a row as it is shown.

    Attributes:
        key: its key in the row.
        heading: what a line calls it.
        unit: the unit it is shown in.
        scale: what the value is multiplied by to be in ``unit`` (1e3: m to mm).
        decimals: digits after the point.
        short: what a table's header calls it (None: ``heading``).
    """

    key: str
    heading: str
    unit: str = ""
    scale: float = 1.0
    decimals: int = 3
    short: str | None = None

    def format(self, row):
        """The row's value of ``key``, scaled, with ``decimals`` digits after the point."""
        return f"{row[self.key] * self.scale:.{self.decimals}f}"


# Each metric of SimulationResult.metrics() as a run's report and its tables show it.
METRICS = {
    column.key: column
    for column in (
        Column("rms_error_to_reference", "RMS error to reference", "mm", 1e3, short="RMS knot"),
        Column("rms_error_to_path", "RMS error to path", "mm", 1e3, short="RMS path"),
        Column("max_error_to_path", "max error to path", "mm", 1e3, short="max path"),
        Column(
            "max_error_to_path_after_0.5s", "max error after 0.5 s", "mm", 1e3, short="max>0.5s"
        ),
        Column("final_error", "final error", "mm", 1e3, short="final"),
        Column("rms_orientation_error_to_path", "RMS orientation error", "°", short="RMS ang"),
        Column("max_orientation_error_to_path", "max orientation error", "°", short="max ang"),
        Column("final_orientation_error", "final orientation error", "°", short="final ang"),
        Column("peak_command_norm", "peak |u|", "rad/s"),
        Column("peak_joint_speed", "peak joint speed", "rad/s", short="peak"),
        Column("control_effort", "control effort", "rad²/s", short="effort"),
        Column("peak_joint_torque", "peak |τ|", "N·m", short="peak |τ|"),
        Column("peak_torque_to_limit", "peak |τ| of its limit", "%", 100.0, 1, short="|τ|/limit"),
        Column("synthesis_wall_time", "synthesis time", "ms", 1e3, 1, short="synth"),
        Column("simulation_wall_time", "simulation time", "ms", 1e3, 1, short="sim"),
    )
}


def cell(column, row):
    """The row's value of ``column`` as a Markdown table's cell."""
    return column.format(row)


def metric_lines(metrics, keys):
    """One line per key of METRICS that ``metrics`` holds: ``  heading  value unit``."""
    return [
        f"  {column.heading:<23} {column.format(metrics):>9} {column.unit}"
        for column in (METRICS[key] for key in keys)
        if column.key in metrics
    ]


def text_table(rows, labels, keys):
    """A fixed-width table: a header, a units line, and one line per row.

    Args:
        rows: dicts holding the labels' and the numbers' keys.
        labels: {key: heading} of the text columns before the numbers,
            left-aligned; a row's value is shown by ``shown``.
        keys: the keys of METRICS shown after them, right-aligned under
            their short headings, with each unit under its heading.

    Returns:
        The table's lines joined by newlines; each column as wide as its
        widest entry.
    """
    numbers = [METRICS[key] for key in keys]
    header = list(labels.values()) + [column.short or column.heading for column in numbers]
    units = [""] * len(labels) + [f"({column.unit})" for column in numbers]
    body = [
        [shown(row[key]) for key in labels] + [column.format(row) for column in numbers]
        for row in rows
    ]
    widths = [max(map(len, column)) for column in zip(header, units, *body, strict=True)]

    def line(entries):
        return " ".join(
            f"{entry:<{width}}" if i < len(labels) else f"{entry:>{width}}"
            for i, (entry, width) in enumerate(zip(entries, widths, strict=True))
        ).rstrip()

    return "\n".join(line(entries) for entries in [header, units, *body])


def shown(value):
    """A label as tables show it: on or off for a boolean, else its text."""
    if isinstance(value, bool):
        return "on" if value else "off"
    return str(value)
