"""Flat run records: results.json flattened to dotted columns, written to and read from CSV.

In memory a record's ``run_dir`` is the run folder as given (absolute when the runner made
it); on disk ``runs.csv`` holds it relative to the CSV's own folder, so an experiment folder
can be moved, committed or copied to another machine and still be re-rendered
(``rant report DIR``). Reading resolves relative paths against the CSV's folder again.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rant.core.files import write_atomic
from rant.experiments.definitions import RunSpec
from rant.launch.schema import flatten as _flatten

FIRST = ("experiment", "condition", "value", "seed", "status", "error", "run_dir",
         "wall_s")


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts to ``a.b.c`` keys; lists of scalars as JSON, lists of dicts as JSON too.

    A list also yields ``<key>.count`` so counts such as robots lost sort and average.
    The same flattening as :meth:`rant.launch.schema.Results.flat`.
    """
    return _flatten(data, prefix)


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


def relative_run_dir(run_dir: Any, base: Path) -> str:
    """``run_dir`` relative to ``base`` when it lies inside it (as runs.csv stores it)."""
    p = Path(str(run_dir))
    if p.is_absolute():
        with contextlib.suppress(ValueError):
            return p.resolve().relative_to(base.resolve()).as_posix()
    return str(run_dir)


def write_csv(records: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Write ``records`` as one CSV row each (missing values empty, run_dir relative)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = columns(records)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=cols, restval="")
    writer.writeheader()
    for r in records:
        row = {k: ("" if v is None else v) for k, v in r.items()}
        if row.get("run_dir"):
            row["run_dir"] = relative_run_dir(row["run_dir"], path.parent)
        writer.writerow(row)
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
    """Read a runs.csv back, numbers as numbers, empty cells as None, run_dir absolute."""
    base = Path(path).resolve().parent
    with Path(path).open(newline="", encoding="utf-8") as fh:
        rows = [{k: _parse(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    for r in rows:
        if r.get("run_dir") and not Path(str(r["run_dir"])).is_absolute():
            r["run_dir"] = str(base / str(r["run_dir"]))
    return rows


def experiment_meta(folder: Path) -> dict[str, Any]:
    """``folder/experiment.json``, or the same facts read off ``folder/runs.csv``.

    Committed result folders hold runs.csv and report.md only; the experiment, its seeds
    and (team-size) its team sizes are all columns of the records.
    """
    meta_path = Path(folder) / "experiment.json"
    if meta_path.exists():
        return dict(json.loads(meta_path.read_text(encoding="utf-8")))
    records = read_csv(Path(folder) / "runs.csv")
    if not records:
        raise ValueError(f"{folder}/runs.csv holds no runs")
    names = sorted({str(r["experiment"]) for r in records})
    if len(names) != 1:
        raise ValueError(f"{folder}/runs.csv mixes experiments: {', '.join(names)}")
    robots = (sorted({int(r["value"]) for r in records}) if names[0] == "team-size"
              else None)
    return {"experiment": names[0], "seeds": sorted({int(r["seed"]) for r in records}),
            "robots": robots, "runs": [Path(str(r["run_dir"])).name for r in records],
            "inferred_from": "runs.csv"}


def number(record: Mapping[str, Any], key: str) -> float:
    """``record[key]`` as a float; NaN when missing, empty or not a number."""
    v = record.get(key)
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float):
        return float(v)
    return math.nan
