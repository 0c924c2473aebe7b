"""The study's tidy table: one row per run and true terrain class, as CSV and (with pyarrow) Parquet.

Columns (:func:`table_columns`): which run (``scenario``, ``scenario_sha256`` (its first 12 hex
digits), ``vehicle``, one column per swept key, ``seed``, ``labels``), which stretch of it
(``terrain``: ``all`` for the whole path, else a true terrain class), the figures of that stretch
(:data:`TERRAIN_FIELDS`) and the run's own figures (:data:`RUN_COLUMNS`, the same on every row of a
run). A run without a path has one row, ``terrain = "all"``, with empty stretch figures. Empty CSV
cells (and Parquet nulls) are values that do not exist (NaN, inf, no path).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from perception import atomic_path, write_text_atomic

from ._by_terrain import TERRAIN_FIELDS
from ._study_tasks import RUN_COLUMNS

__all__ = ["table_columns", "write_csv", "write_parquet"]

_HEAD = ("scenario", "scenario_sha256", "vehicle")
_KEYS = ("seed", "labels", "terrain")


def table_columns(setting_keys: Sequence[str] = ()) -> tuple[str, ...]:
    """The table's columns, the swept keys after ``vehicle``."""
    return (*_HEAD, *setting_keys, *_KEYS, *TERRAIN_FIELDS, *RUN_COLUMNS)


def write_csv(path: str | Path, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> Path:
    """Write the rows as CSV (None as an empty cell) atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n", extrasaction="raise")
    w.writeheader()
    for row in rows:
        w.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    write_text_atomic(path, buf.getvalue())
    return Path(path)


def write_parquet(path: str | Path, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> Path | None:
    """Write the rows as Parquet atomically when pyarrow is installed; None (nothing written) if not.

    Numbers are float64 (``seed`` and ``safety_violations`` int64), flags bool, the rest strings.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    ints = {"seed", "safety_violations"}
    fields = []
    for c in columns:
        values = [r.get(c) for r in rows if r.get(c) is not None]
        if c in ints:
            t = pa.int64()
        elif values and all(isinstance(v, bool) for v in values):
            t = pa.bool_()
        elif values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            t = pa.float64()
        else:
            t = pa.string()
        fields.append(pa.field(c, t))
    schema = pa.schema(fields)

    def cell(value: Any, kind: Any) -> Any:
        if value is None:
            return None
        if kind == pa.string():
            return str(value)
        return float(value) if kind == pa.float64() else value

    data = {f.name: [cell(r.get(f.name), f.type) for r in rows] for f in schema}
    table = pa.table(data, schema=schema)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)
