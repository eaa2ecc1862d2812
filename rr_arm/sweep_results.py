"""A sweep's results file: its columns, its rows with their checksums, and reading it back.

The file is a CSV appended to as each case finishes, one row a case, locked
while a sweep writes it. Its last column is a checksum of the others, so a
line cut short by an interrupted write is found and its case runs again; a
rerun reads back the rows whose checksum holds and runs only the others.
Every cell is written by rr_arm.files.format_value, as in every CSV rr_arm
writes.
"""

import contextlib
import csv
import fcntl
import json
import math
import zlib
from pathlib import Path

from rr_arm.files import OutputError, format_value
from rr_arm.results import METRIC_NAMES

# Results files written before booleans were written as JSON's true and false.
_OLD_BOOLEANS = {"True": True, "False": False}


def results_columns(keys, metrics=METRIC_NAMES):
    """The header of a sweep's results: the case, its id, the varied ``keys``, outcome, metrics."""
    # The last column is a checksum of the others: a line cut short by an
    # interrupted write fails it, whatever it was cut in.
    return ("case", "case_id", *keys, "status", "outcome", "error", *metrics, "check")


def row_checksum(fields):
    """The checksum of a row's cells, which its last cell holds."""
    return f"{zlib.crc32(chr(31).join(fields).encode()):08x}"


def row_fields(row, columns):
    """The cells of a finished case's ``row``, every column's but the checksum's."""
    return [format_value(row.get(column, "")) for column in columns[:-1]]


def append_row(handle, fields):
    """Appends a row's cells and their checksum to an open results file, and flushes it."""
    csv.writer(handle, lineterminator="\n").writerow([*fields, row_checksum(fields)])
    handle.flush()


def read_recorded(results, path, columns):
    """Rows already in the results whose checksum holds, by case id.

    An empty file is a new one: it gets the header. A row that fails its
    checksum (a line cut short by an interrupted write) is dropped, the file
    rewritten without it, and its case runs again.
    """
    results.seek(0)
    try:
        text = results.read()
    except UnicodeDecodeError:
        raise OutputError(path, "is not a sweep's results CSV; use a new file") from None
    if not text:
        results.write(",".join(columns) + "\n")
        results.flush()
        return {}
    lines = text.splitlines()
    try:
        header, *rows = csv.reader(lines)
    except csv.Error:
        raise OutputError(path, "is not a sweep's results CSV; use a new file") from None
    if tuple(header) != columns:
        raise OutputError(
            path, "its columns are those of another sweep (or of no sweep); use a new file"
        )
    recorded = {}
    for row in rows:
        if len(row) == len(columns) and row[-1] == row_checksum(row[:-1]):
            recorded.setdefault(row[1], dict(zip(columns, row, strict=True)))
    if len(recorded) != len(rows) or not text.endswith("\n"):
        # Torn or repeated rows: rewrite the file with the good ones, in place
        # (it is locked; at worst an interruption here costs the rows' reruns).
        results.seek(0)
        results.truncate()
        writer = csv.writer(results, lineterminator="\n")
        writer.writerow(columns)
        for row in recorded.values():
            writer.writerow([row[c] for c in columns])
        results.flush()
    return recorded


@contextlib.contextmanager
def locked(path):
    """The results file, opened for reading and appending and locked while the sweep runs."""
    path = Path(path)
    try:
        handle = path.open("a+", newline="", encoding="utf-8")
    except OSError as e:
        raise OutputError(path, f"cannot be opened for the results ({e.strerror})") from None
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(
                path, "another sweep is writing it; wait for it or use another file"
            ) from None
        yield handle
    finally:
        handle.close()


def parse_row(row, keys, metrics=METRIC_NAMES):
    """A row of the table sweep() returns, from its cells: the case a number, values, metrics.

    A varied key's cell is JSON, or text (e.g. a design model's name); a
    metric's is a number, or nan where the case failed.
    """
    # A row read back from the results file has its checksum; a new one has not.
    parsed = {column: value for column, value in row.items() if column != "check"}
    parsed["case"] = int(row["case"])
    for key in keys:
        parsed[key] = _parse_value(row[key])
    for metric in metrics:
        value = row.get(metric, "")
        parsed[metric] = float(value) if value not in ("", None) else math.nan
    return parsed


def _parse_value(cell):
    if cell in _OLD_BOOLEANS:
        return _OLD_BOOLEANS[cell]
    try:
        return json.loads(cell)
    except (TypeError, ValueError):
        # A text value (e.g. a design model's name) is written as itself.
        return cell
