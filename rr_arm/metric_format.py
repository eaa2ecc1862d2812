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
        heading: what a table's header or a line calls it.
        unit: the unit it is shown in, as a table's units line writes it.
        scale: what the value is multiplied by to be in ``unit`` (1e3: m to mm).
        decimals: digits after the point.
        width: the characters it takes in a fixed-width table or line; 0 for none.
    """

    key: str
    heading: str
    unit: str = ""
    scale: float = 1.0
    decimals: int = 3
    width: int = 0

    def format(self, row):
        """The row's value of ``key``, scaled, at ``width`` and ``decimals``."""
        return f"{row[self.key] * self.scale:{self.width or ''}.{self.decimals}f}"


# Each metric of SimulationResult.metrics() as a line of a run's report shows it.
METRIC_LINES = {
    column.key: column
    for column in (
        Column("rms_error_to_reference", "RMS error to reference", "mm", 1e3, width=9),
        Column("rms_error_to_path", "RMS error to path", "mm", 1e3, width=9),
        Column("max_error_to_path", "max error to path", "mm", 1e3, width=9),
        Column("final_error", "final error", "mm", 1e3, width=9),
        Column("rms_orientation_error_to_path", "RMS orientation error", "°", width=9),
        Column("max_orientation_error_to_path", "max orientation error", "°", width=9),
        Column("final_orientation_error", "final orientation error", "°", width=9),
        Column("peak_command_norm", "peak |u|", "rad/s", width=9),
        Column("peak_joint_speed", "peak joint speed", "rad/s", width=9),
        Column("control_effort", "control effort", "rad²/s", width=9),
    )
}


def cell(column, row):
    """The row's value of ``column`` as a Markdown table's cell (no padding)."""
    return dataclasses.replace(column, width=0).format(row)


def metric_lines(metrics, keys):
    """One line per key of METRIC_LINES that ``metrics`` holds: ``  heading  value unit``."""
    return [
        f"  {column.heading:<23} {column.format(metrics)} {column.unit}"
        for column in (METRIC_LINES[key] for key in keys)
        if column.key in metrics
    ]


def text_table(rows, labels, columns):
    """A fixed-width table: a header, a units line, and one line per row.

    Args:
        rows: dicts holding the labels' and the columns' keys.
        labels: (key, heading, width) of the text columns before the
            numbers, left-aligned; a row's value is shown by ``shown``.
        columns: the Columns of the numbers, right-aligned; the units line
            puts each unit under its heading.

    Returns:
        The table's lines joined by newlines.
    """
    indent = sum(width + 1 for _, _, width in labels) - 1
    header = " ".join(
        [f"{heading:<{width}}" for _, heading, width in labels]
        + [f"{column.heading:>{column.width}}" for column in columns]
    )
    units = " ".join([f"{'':<{indent}}"] + [f"{column.unit:>{column.width}}" for column in columns])
    lines = [header, units]
    for row in rows:
        lines.append(
            " ".join(
                [f"{shown(row[key]):<{width}}" for key, _, width in labels]
                + [column.format(row) for column in columns]
            )
        )
    return "\n".join(lines)


def shown(value):
    """A label as tables show it: on or off for a boolean, else its text."""
    if isinstance(value, bool):
        return "on" if value else "off"
    return str(value)
