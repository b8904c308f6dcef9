"""The supervisor's checkpoint holds data only: round trips continue bit for bit, and a
tampered, foreign or pickled file is refused with an error naming the problem."""

from __future__ import annotations

import io
import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from rant.core import plain
from rant.core.config import Config, load_config
from rant.core.messages import Bullseye, RadioUp, SampleRequest, Telemetry, encode
from rant.core.rng import stream
from supervisor import recovery
from supervisor.checkpoint import (
    JOURNAL,
    LEGACY_SNAPSHOT,
    SNAPSHOT,
    CheckpointError,
    Journal,
    recover,
    save_snapshot,
)
from supervisor.process import SupervisorProcess
from supervisor.referee import Referee

TICKS, CUT = 90, 40  # script length, tick of the checkpoint


class _Pub:
    def put(self, payload: bytes) -> None:
        pass


class FakeNode:
    """Just what SupervisorProcess's constructor calls: no Zenoh, nothing sent."""

    max_backlog = 0

    def publisher(self, key: str, **kwargs: object) -> _Pub:
        return _Pub()

    def subscribe(self, key: str, topic: str) -> None:
        pass

    def watch_alive(self, key: str) -> None:
        pass

    def declare_alive(self, key: str) -> None:
        pass


def _cfg(tmp_path: Path, *extra: str) -> Config:
    return load_config(overrides=["run.robots=3", "run.seed=5", f'run.out="{tmp_path}"',
                                  *extra])


def _script(ref: Referee, ticks: int) -> list[list[RadioUp]]:
    """Requests everywhere, claims near the true centres (validated, duplicate, false),
    telemetry with particles: every part of the referee's state changes."""
    rng = stream(7, "test", 0, "checkpoint")
    centres = ref.field.centres_m
    seq = [0, 0, 0]
    out = []
    for t in range(ticks):
        msgs: list[RadioUp] = []
        for r in range(3):
            x, y = rng.uniform(-4.9, 4.9, size=2).tolist()
            msgs.append(SampleRequest(robot=r, tick=t, seq=seq[r], x=x, y=y))
            seq[r] += 1
            if t % 15 == 7 and r == t % 3:
                cx, cy = centres[(t // 15) % len(centres)] + rng.normal(0, 0.2, size=2)
                msgs.append(Bullseye(robot=r, tick=t, seq=seq[r], x=float(cx), y=float(cy)))
                seq[r] += 1
            if t % 4 == 0:
                pts = rng.uniform(-4, 4, size=2 * (r + 1)).tolist()
                msgs.append(Telemetry(robot=r, tick=t, seq=seq[r], x=x, y=y, theta=0.5,
                                      mode="BLOB", neff=3.5, particles=pts))
                seq[r] += 1
        out.append(msgs)
    return out


def _drive(ref: Referee, script: list[list[RadioUp]], ticks: range) -> list[bytes]:
    replies = []
    for t in ticks:
        replies.append(b"".join(encode(m) for m in ref.handle(t, script[t], [0, 1, 2])))
        ref.end_tick(t)
    return replies


def _outputs(ref: Referee, where: Path) -> dict[str, object]:
    """Everything ``Referee.save`` writes, as comparable values."""
    ref.save(where)
    out: dict[str, object] = {"hotspots": json.loads((where / "hotspots.json").read_text())}
    for name in ("maps", "telemetry", "particles"):
        with np.load(where / f"{name}.npz") as z:
            out[name] = {k: z[k].tobytes() for k in z.files}
    return out


def _checkpointed_process(tmp_path: Path) -> tuple[SupervisorProcess, list[list[RadioUp]]]:
    """A supervisor core (fake transport) run to CUT, with radio draws and counts."""
    cfg = _cfg(tmp_path)
    proc = SupervisorProcess(cfg, FakeNode(), Referee(cfg, cfg.run.seed))  # type: ignore[arg-type]
    script = _script(proc.judge, TICKS)  # type: ignore[arg-type]
    _drive(proc.judge, script, range(CUT))  # type: ignore[arg-type]
    proc.tick = proc.ticks_done = CUT
    for _ in range(17):
        proc.radio.send(None, "rant/x/radio/down/0", script[0][0])
    proc.counters.lost_in_transit = 2
    proc.codec.invalid = 3
    save_snapshot(proc.run_dir, recovery.snapshot(proc))
    return proc, script


def test_resumed_supervisor_continues_bit_for_bit(tmp_path: Path) -> None:
    """Snapshot -> file -> resume: the referee answers every later message, and writes
    every output, exactly as one never checkpointed; counters and radio stream too."""
    proc, script = _checkpointed_process(tmp_path)
    assert proc.judge.hotspots_found >= 1 and proc.judge.rejected["duplicate"] >= 0
    cfg = _cfg(tmp_path)
    again = SupervisorProcess(cfg, FakeNode(), Referee(cfg, cfg.run.seed))  # type: ignore[arg-type]
    recovery.resume(again, recover(tmp_path))
    assert (again.tick, again.ticks_done, again.codec.invalid) == (CUT, CUT, 3)
    assert again.counters == proc.counters and again.radio.counters is again.counters
    assert again.radio.rng.random(5).tolist() == proc.radio.rng.random(5).tolist()
    assert again.resumed == {"from_tick": CUT, "replayed_ticks": 0, "resumed_at_tick": CUT}
    later = range(CUT, TICKS)
    ref_replies = _drive(proc.judge, script, later)  # type: ignore[arg-type]
    assert _drive(again.judge, script, later) == ref_replies  # type: ignore[arg-type]
    # The script reaches every kind of state: later hotspots, STOP_ALL, blocked samples.
    assert proc.judge.stop_reason == "all_hotspots"
    assert proc.judge.counts["blocked_samples"] > 0
    assert (_outputs(again.judge, tmp_path / "b")  # type: ignore[arg-type]
            == _outputs(proc.judge, tmp_path / "a"))  # type: ignore[arg-type]


def test_resume_replays_the_journal_after_the_snapshot(tmp_path: Path) -> None:
    """A snapshot plus journal: the replayed ticks are counted and taken up from there."""
    _checkpointed_process(tmp_path)
    j = Journal(tmp_path)
    j.add(4, np.asarray([0, 1, 2], "<i4").tobytes(), CUT)  # DONE of tick CUT, no messages
    j.close()
    cfg = _cfg(tmp_path)
    again = SupervisorProcess(cfg, FakeNode(), Referee(cfg, cfg.run.seed))  # type: ignore[arg-type]
    recovery.resume(again, recover(tmp_path))
    assert again.tick == CUT + 1 and again.resumed["replayed_ticks"] == 1  # type: ignore[index]


def _tampered(tmp_path: Path, edit: object) -> None:
    """Rewrite the snapshot with ``edit(tree)`` applied to its plain-data tree."""
    path = tmp_path / SNAPSHOT
    tree = plain.loads(path.read_bytes())
    edit(tree)  # type: ignore[operator]
    path.write_bytes(plain.dumps(tree))


def _judge(tree: dict) -> dict:
    return tree["judge"]


TAMPERED = [
    ("tick as text", lambda t: t.update(tick="40"), "checkpoint.tick: expected an int"),
    ("negative tick", lambda t: t.update(tick=-1), "checkpoint.tick: -1 outside"),
    ("another version", lambda t: t.update(version=2), "checkpoint.version"),
    ("another kind", lambda t: t.update(kind="x"), "checkpoint.kind"),
    ("unknown key", lambda t: t.update(extra=1), "unknown extra"),
    ("missing key", lambda t: t.pop("counters"), "missing counters"),
    ("short digest", lambda t: t["counters"].update(digest=b"12"), "expected 16 bytes"),
    ("even PCG64 increment", lambda t: t["radio_rng"]["state"].update(inc=2), "odd"),
    ("maps of another shape", lambda t: _judge(t)["maps"].update(P=np.zeros((4, 4))),
     "judge.maps.P: expected shape"),
    ("visit counts as floats", lambda t: _judge(t)["maps"].update(C=np.zeros((50, 50))),
     "judge.maps.C: expected signed integers"),
    ("a field of another seed", lambda t: _judge(t)["field"].update(
        R=np.asarray(_judge(t)["field"]["R"]) * 0.5), "differs from this run's field"),
    # The supervisor logs telemetry to files (supervisor.spill): its checkpoint counts them.
    ("particles not adding up", lambda t: _judge(t)["telemetry"].update(
        particles=_judge(t)["telemetry"]["particles"] - 1), "sum of the rows' particle"),
    ("more telemetry than logged", lambda t: _judge(t)["telemetry"].update(
        rows=_judge(t)["telemetry"]["rows"] + 1), "judge.telemetry.rows: telemetry_log.bin"),
    ("stop tick without reason", lambda t: _judge(t).update(stop_tick=3, stop_reason=""),
     "judge.stop_tick"),
    ("claim of an undiscovered blob", lambda t: _judge(t).update(
        discovered=np.zeros_like(_judge(t)["discovered"])), "not a discovered blob"),
]


@pytest.mark.parametrize(("edit", "message"), [pytest.param(e, m, id=name)
                                               for name, e, m in TAMPERED])
def test_tampered_checkpoint_is_refused_naming_the_item(tmp_path: Path, edit: object,
                                                        message: str) -> None:
    _checkpointed_process(tmp_path)
    _tampered(tmp_path, edit)
    cfg = _cfg(tmp_path)
    again = SupervisorProcess(cfg, FakeNode(), Referee(cfg, cfg.run.seed))  # type: ignore[arg-type]
    before = again.judge.state()
    with pytest.raises(CheckpointError, match=message) as err:
        recovery.resume(again, recover(tmp_path))
    assert str(tmp_path / SNAPSHOT) in str(err.value)
    assert plain.equal(again.judge.state(), before)  # nothing half restored


class _RunsCode:
    """Unpickling this runs a command: what a writable run folder must never lead to."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("name", [SNAPSHOT, LEGACY_SNAPSHOT])
def test_pickled_checkpoint_is_refused_and_never_run(tmp_path: Path, name: str) -> None:
    marker = tmp_path / "code-ran"
    (tmp_path / name).write_bytes(pickle.dumps({"tick": 3, "judge": _RunsCode(marker)}))
    with pytest.raises(CheckpointError, match="pickle"):
        recover(tmp_path)
    assert not marker.exists()


def test_object_arrays_and_garbage_are_refused(tmp_path: Path) -> None:
    buf = io.BytesIO()
    np.savez(buf, tree=np.frombuffer(b"\x80", np.uint8), a0=np.array([None], dtype=object))
    for data in (buf.getvalue(), b"not a checkpoint", b""):
        (tmp_path / SNAPSHOT).write_bytes(data)
        with pytest.raises(CheckpointError, match="cannot resume"):
            recover(tmp_path)


def test_truncated_checkpoint_is_refused(tmp_path: Path) -> None:
    _checkpointed_process(tmp_path)
    path = tmp_path / SNAPSHOT
    path.write_bytes(path.read_bytes()[:-200])
    with pytest.raises(CheckpointError, match="cannot resume"):
        recover(tmp_path)


def test_no_checkpoint_means_a_fresh_start_from_the_journal(tmp_path: Path) -> None:
    assert recover(tmp_path).state is None and not (tmp_path / JOURNAL).exists()


def test_snapshot_is_plain_data_only(tmp_path: Path) -> None:
    """What snapshot() returns stores without pickle and reads back equal."""
    proc, _ = _checkpointed_process(tmp_path)
    snap = recovery.snapshot(proc)
    assert plain.equal(plain.loads(plain.dumps(snap)), snap)
    with pytest.raises(plain.StateError, match="not plain data"):
        plain.dumps({**snap, "judge": proc.judge})
