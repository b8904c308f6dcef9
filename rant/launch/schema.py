"""The typed ``results.json`` of a run: one definition for its writer and every reader.

:func:`rant.launch.results.assemble_results` builds the file through :class:`Results`, and
``rant.load``, ``rant.run`` and the experiment records read it back through the same
class, so a key exists in one place. Add a field here when a process or the evaluator
reports something new: the writer logs any key the schema would drop, and a test holds
the evaluator's output to the schema.

Schema versions: 0 = files written before the schema (digests inline in
``messages.per_process``; read and migrated); 1 = ``schema_version``, ``rant_version``,
``git_commit``; digests in their own ``digests`` block; 2 = this one: ``agent_outputs``
says whose outputs are in the run folder, how they got there and why any are missing
(``None`` when read from an older file, which did not record it).
Unknown keys are ignored on reading, so a folder written by a newer RANT still loads.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import msgspec

SCHEMA_VERSION = 2


class _Block(msgspec.Struct, frozen=True, kw_only=True):
    """Base of every block: frozen, keyword-only."""


class Metrics(_Block, frozen=True, kw_only=True):
    """The paper's coverage metrics from the final maps (None where undefined)."""

    world_coverage: float | None = None
    blob_recall: float | None = None
    precision: float | None = None
    f1: float | None = None
    accuracy: float | None = None
    blobs_detected: int | None = None
    redundancy: float | None = None
    visit_entropy: float | None = None
    blocked_fraction: float | None = None
    blob_cells: int | None = None
    blob_cells_covered: int | None = None
    covered_cells: int | None = None
    samples: int | None = None


class LocalisationStats(_Block, frozen=True, kw_only=True):
    """Position error of the estimate against the truth, metres (paper eq. 10)."""

    mae_m: float | None = None
    rmse_m: float | None = None
    max_m: float | None = None
    samples: int = 0


class Localisation(LocalisationStats, frozen=True, kw_only=True):
    """Team-pooled error plus the same per robot (keys are robot ids as strings)."""

    per_robot: dict[str, LocalisationStats] = {}


class MessageCounts(_Block, frozen=True, kw_only=True):
    """Radio messages of one process (or summed over all)."""

    sent: int | None = 0
    dropped: int | None = 0
    invalid: int | None = 0
    lost_in_transit: int | None = 0


class Messages(MessageCounts, frozen=True, kw_only=True):
    """Totals plus the counts per process (``world``, ``supervisor``, ``agent-K``)."""

    per_process: dict[str, MessageCounts] = {}


class RobotEvent(_Block, frozen=True, kw_only=True):
    """A robot lost or joined at a tick."""

    robot: int
    tick: int


class SupervisorEvent(_Block, frozen=True, kw_only=True):
    """The world saw the supervisor ``lost`` or ``rejoined`` at a tick."""

    event: str
    tick: int


class SupervisorResume(_Block, frozen=True, kw_only=True):
    """How a restarted supervisor resumed from its checkpoint and journal."""

    from_tick: int
    replayed_ticks: int
    resumed_at_tick: int


class SupervisorRestart(_Block, frozen=True, kw_only=True):
    """A supervisor that ended mid-run (any way but a clean stop), restarted by the
    launcher with ``--resume``: its exit code (negative: the signal; None: it had not
    exited, it was silent past ``faults.stall_timeout_s`` and replaced while alive), when
    (wall seconds since launch) and why in words (``rant.launch.launcher.exit_cause``)."""

    exit_code: int | None
    wall_s: float
    cause: str = ""


class MissingOutputs(_Block, frozen=True, kw_only=True):
    """A robot whose outputs are not in the run folder, and why in words."""

    robot: int
    reason: str


class AgentOutputs(_Block, frozen=True, kw_only=True):
    """Whose outputs (``agent_K/``, ``proc/agent-K.json``) the run folder holds: ``local``
    (the agent wrote them there itself: same host or a shared disk), ``received`` (sent
    over Zenoh at the end and written by the world, rant.net.outputs), ``missing`` with
    the reason; ``complete`` when none is missing."""

    complete: bool = True
    local: tuple[int, ...] = ()
    received: tuple[int, ...] = ()
    missing: tuple[MissingOutputs, ...] = ()


class Results(_Block, frozen=True, kw_only=True):
    """Everything ``results.json`` holds; attribute access (``res.metrics.blob_recall``)."""

    schema_version: int = 0
    rant_version: str | None = None
    git_commit: str | None = None
    robots: int = 0
    seed: int = 0
    weather: str = ""
    localisation_mode: str = ""
    coordination: bool = True
    clock: str = ""
    stop_reason: str = ""
    ticks: int = 0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    robots_lost: tuple[RobotEvent, ...] = ()
    robots_joined: tuple[RobotEvent, ...] = ()
    supervisor_events: tuple[SupervisorEvent, ...] = ()
    supervisor_resumed: SupervisorResume | None = None
    supervisor_restarts: tuple[SupervisorRestart, ...] = ()
    messages: Messages = Messages()
    # Per-process digests of every payload sent: equal digests, equal radio traffic.
    digests: dict[str, str] = {}
    hotspots_found: int = 0
    hotspots_rejected: dict[str, int] = {}
    time_to_stop_all_s: float | None = None
    metrics: Metrics = Metrics()
    localisation: Localisation = Localisation()
    agent_outputs: AgentOutputs | None = None  # None: a file of schema < 2
    error: str | None = None
    evaluation_error: str | None = None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Results:
        """Validate a results dict (any schema version) into :class:`Results`."""
        return msgspec.convert(migrate(data), cls)

    @classmethod
    def read(cls, path: str | Path) -> Results:
        """Read ``results.json`` at ``path`` (a file, or a run folder holding one)."""
        p = Path(path)
        if p.is_dir():
            p = p / "results.json"
        return cls.from_dict(json.loads(p.read_text(encoding="utf-8")))

    def to_dict(self) -> dict[str, Any]:
        """The plain dict ``results.json`` holds (lists, not tuples: the same value a reader
        of the file gets back)."""
        return _lists(msgspec.to_builtins(self))

    def flat(self) -> dict[str, Any]:
        """Dotted keys (``metrics.f1``, ``localisation.per_robot.3.mae_m``), as in runs.csv."""
        return flatten(self.to_dict())

    def to_frame(self) -> Any:
        """A one-row ``pandas.DataFrame`` of :meth:`flat` (pandas is imported here only)."""
        import pandas as pd  # type: ignore[import-untyped]

        return pd.DataFrame([self.flat()])


def migrate(data: Mapping[str, Any]) -> dict[str, Any]:
    """Lift an older results dict to the current schema (schema 0: inline digests)."""
    out = dict(data)
    per = (out.get("messages") or {}).get("per_process") or {}
    if "digests" not in out and any(isinstance(p, Mapping) and "digest" in p
                                    for p in per.values()):
        out["digests"] = {k: p["digest"] for k, p in per.items()
                          if isinstance(p, Mapping) and p.get("digest")}
    return out


def dropped_keys(data: Mapping[str, Any], res: Results) -> list[str]:
    """Dotted keys of ``data`` that :class:`Results` does not hold (the writer warns)."""
    kept = res.flat()
    flat = flatten(migrate(data))
    inline = {k for k in flat if k.startswith("messages.per_process.") and k.endswith(".digest")}
    return sorted(set(flat) - set(kept) - inline)


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts to ``a.b.c`` keys; lists as JSON text plus a ``<key>.count`` column."""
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


def _lists(obj: Any) -> Any:
    """Tuples (the schema's immutable sequences) as lists, recursively, as JSON has them."""
    if isinstance(obj, dict):
        return {k: _lists(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_lists(v) for v in obj]
    return obj
