"""The rows of a results table (one episode each) as CSV text, and their checks: the columns, each field's type,
a known outcome, and the block (policy and cell) a stored row belongs to."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from autorl_nav.eval.metrics import OUTCOMES

TEXT = ("policy", "task", "building", "sweep", "bucket", "noise_source", "outcome")
INTS = ("pedestrians", "episode", "limit_steps", "reversals")
COLUMNS = ("policy", "task", "building", "sweep", "pedestrians", "bucket", "noise_source", "noise_level", "episode",
           "reference_m", "limit_steps", "outcome", "objective", "path_length_m", "time_s", "spl",
           "min_wall_clearance_m", "min_ped_clearance_m", "mean_abs_omega", "reversals")


class ResultsError(ValueError):
    """A results directory that cannot be used as asked."""


def table_text(rows: list[dict], columns: tuple[str, ...] | list[str]) -> str:
    """CSV text of rows (dicts) with the given columns, header first."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _typed(column: str, text: str):
    """A CSV field back as str, int or float (empty: NaN)."""
    if column in TEXT:
        return text
    if column in INTS:
        return int(text)
    return float(text) if text not in ("", "nan") else math.nan


def parse_rows(path: Path, text: str) -> list[dict]:
    """Typed rows of a results CSV's text; ResultsError naming the file and the row (line) of the first bad one:
    a header other than COLUMNS, a wrong number of fields, a number that does not parse, an unknown outcome."""
    try:
        lines = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as e:
        raise ResultsError(f"{path}: not a readable results table ({e})") from None
    if not lines or tuple(lines[0]) != COLUMNS:
        raise ResultsError(f"{path}: line 1 is not the results table's header ({', '.join(COLUMNS[:3])}, ...)")
    rows = []
    for n, fields in enumerate(lines[1:], start=1):
        where = f"{path}, row {n} (line {n + 1})"
        if len(fields) != len(COLUMNS):
            raise ResultsError(f"{where}: {len(fields)} fields, expected {len(COLUMNS)} (damaged file)")
        try:
            row = {c: _typed(c, v) for c, v in zip(COLUMNS, fields)}
        except ValueError as e:
            raise ResultsError(f"{where}: a field that is not a number ({e}) (damaged file)") from None
        if row["outcome"] not in OUTCOMES:
            raise ResultsError(f"{where}: unknown outcome {row['outcome']!r}, expected one of {', '.join(OUTCOMES)} "
                               f"(damaged file)")
        rows.append(row)
    return rows


def row_cell_id(row: dict) -> str:
    """The id of the cell a row was measured in (as eval/cells.Cell.id spells it)."""
    noise = f"_{row['noise_source']}{row['noise_level']:g}" if row["noise_source"] else ""
    return f"{row['task']}_{row['building']}_{row['sweep']}_p{row['pedestrians']}_{row['bucket']}{noise}"


def check_block_rows(path: Path, rows: list[dict], policy: str, cell_id: str, episodes: int) -> None:
    """ResultsError naming the file and row unless rows are episodes 0 .. episodes - 1 of policy in cell_id."""
    for n, row in enumerate(rows, start=1):
        got = (row["policy"], row_cell_id(row), row["episode"])
        if got != (policy, cell_id, n - 1):
            raise ResultsError(f"{path}, row {n} (line {n + 1}): episode {got[2]} of {got[0]!r} in cell {got[1]}, "
                               f"expected episode {n - 1} of {policy!r} in {cell_id} (damaged or moved file)")
    if len(rows) != episodes:
        raise ResultsError(f"{path}: {len(rows)} episodes, the evaluation asked for {episodes} (damaged file)")
