"""Flat run records: results.json flattened to dotted columns, written to and read from CSV."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rant.core.files import write_atomic
from rant.experiments.definitions import RunSpec

FIRST = ("experiment", "condition", "value", "seed", "status", "error", "run_dir",
         "wall_s")


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts to ``a.b.c`` keys; lists of scalars as JSON, lists of dicts as JSON too.

    A list also yields ``<key>.count`` so counts such as robots lost sort and average.
    """
    out: dict[str, Any] = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, dotted + "."))
        elif isinstance(value, list | tuple):
            out[dotted] = json.dumps(value, sort_keys=True)
            out[f"{dotted}.count"] = len(value)
        else:
            out[dotted] = value
    return out


def make_record(spec: RunSpec, status: str, run_dir: Path | str, wall_s: float,
                results: Mapping[str, Any] | None = None, error: str = "",
                derived: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """One CSV row for a finished (``ok``) or ``failed`` run."""
    rec: dict[str, Any] = {"experiment": spec.experiment, "condition": spec.condition,
                           "value": spec.value, "seed": spec.seed, "status": status,
                           "error": error, "run_dir": str(run_dir), "wall_s": round(wall_s, 3)}
    # A sweep's factor levels, one column per grid key, so runs.csv can be cut by factor.
    rec.update({f"grid.{k}": (json.dumps(v) if isinstance(v, list | tuple) else v)
                for k, v in spec.levels})
    if results is not None:
        rec.update({k: v for k, v in flatten(results).items() if k not in FIRST})
    if derived:
        rec.update({f"derived.{k}": v for k, v in derived.items()})
    return rec


def columns(records: Iterable[Mapping[str, Any]]) -> list[str]:
    """Every column of ``records``: the fixed ones first, then the rest sorted."""
    seen: set[str] = set()
    for r in records:
        seen.update(r)
    return [*FIRST, *sorted(seen - set(FIRST))]


def write_csv(records: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Write ``records`` as one CSV row each (missing values empty)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = columns(records)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=cols, restval="")
    writer.writeheader()
    for r in records:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return write_atomic(path, text.getvalue())


def _parse(text: str) -> Any:
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        num = float(text)
    except ValueError:
        return text
    return int(num) if num.is_integer() and "." not in text and "e" not in text.lower() else num


def read_csv(path: Path) -> list[dict[str, Any]]:
    """Read a runs.csv back, numbers as numbers and empty cells as None."""
    with path.open(newline="", encoding="utf-8") as fh:
        return [{k: _parse(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def number(record: Mapping[str, Any], key: str) -> float:
    """``record[key]`` as a float; NaN when missing, empty or not a number."""
    v = record.get(key)
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float):
        return float(v)
    return math.nan
