"""An agent's outputs into the launching host's run folder over Zenoh, at the end of a run.

Each agent writes its outputs (``agent_K/``: belief grid, estimated trajectory;
``proc/agent-K.json``: its stats) into its own ``run.out`` first, on its own host, then
*offers* them to the world: a query on ``rant/<run>/outputs/K`` whose payload names every
file with its size and SHA-256 (:class:`rant.core.messages.OutputsOffer`). The world is the
receiver because it is the one process on the launching host that every agent already
dials (agents link to nothing else, and peers do not route for each other: the launcher's
own node could not hear them), it already serves the run's config the same way, and it
stays after STOP until the agents have gone. It answers:

- ``present``: every file is already in its run folder with those bytes (the agent ran on
  the launching host, or on a shared disk): nothing is sent and nothing is written, so a
  file the agent wrote there is never written twice;
- ``send``: the agent sends the bundle (a msgpack array of ``[path, bytes]`` pairs) in
  chunks of ``transport.outputs_chunk_bytes``, one query each, every one answered with the
  next chunk wanted, so a lost answer only repeats a chunk;
- ``stored``: the whole bundle matched its SHA-256 and every file its own; each file was
  written with :func:`rant.core.files.write_atomic` (``proc/agent-K.json`` last, so its
  presence means the robot's outputs are whole);
- ``refused``: a path outside the robot's own files, more than
  ``transport.outputs_max_bytes``, a digest that does not match: the agent stops trying.

A query answered nowhere (no world, or a world of before this protocol) returns at once or
after ``clock.outputs_query_s``: the agent asks again until ``faults.outputs_timeout_s``,
and gives up at once when the world's token goes. This is not the robots' radio: it never
goes through :class:`rant.net.radio.Radio`, so no radio loss applies, and it is not in any
process's message digest (the outputs differ in wall-clock stats between runs).
"""

from __future__ import annotations

import hashlib
import logging
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import zenoh

from rant.core.files import write_atomic
from rant.core.keys import Keys
from rant.core.messages import (
    OutputFile,
    OutputsAnswer,
    OutputsChunk,
    OutputsOffer,
    OutputsQuery,
    encode,
)
from rant.net.transport import PolledQueryable, answer_query

log = logging.getLogger("rant.outputs")

CHANNEL_SIZE = 256  # queries waiting for the world's next look (each holds at most one chunk)
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9._-]{0,127}$")  # no "", ".", ".." or hidden files
MAX_DEPTH = 4  # folders under agent_K/ a mind may use


def owned(path: str, robot: int) -> bool:
    """True if ``path`` (relative, ``/``-separated) is one robot ``robot`` may write:
    ``proc/agent-K.json`` or a plain file name under ``agent_K/``. Anything else (``..``,
    an absolute path, another robot's folder) is refused by the world."""
    if path == f"proc/agent-{robot}.json":
        return True
    parts = path.split("/")
    return (len(parts) >= 2 and len(parts) <= MAX_DEPTH + 1 and parts[0] == f"agent_{robot}"
            and all(_NAME.match(p) for p in parts[1:]))


def sha256(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class Bundle:
    """One robot's outputs ready to send: the file list, the packed bytes, their digest."""

    robot: int
    files: list[OutputFile]
    blob: bytes
    digest: str

    def offer(self, chunk_bytes: int) -> OutputsOffer:
        """The offer that announces this bundle in chunks of ``chunk_bytes``."""
        return OutputsOffer(robot=self.robot, digest=self.digest, size=len(self.blob),
                            chunks=self.chunks(chunk_bytes), files=self.files)

    def chunks(self, chunk_bytes: int) -> int:
        """How many chunks of ``chunk_bytes`` carry the bundle (at least one)."""
        return max(1, math.ceil(len(self.blob) / chunk_bytes))

    def chunk(self, index: int, chunk_bytes: int) -> OutputsChunk:
        """Chunk ``index``."""
        data = self.blob[index * chunk_bytes:(index + 1) * chunk_bytes]
        return OutputsChunk(robot=self.robot, digest=self.digest, index=index, data=data)


def pack(robot: int, files: list[tuple[str, bytes]]) -> Bundle:
    """A bundle of ``(path, bytes)`` pairs (sorted by path)."""
    pairs = sorted(files)
    blob = msgspec.msgpack.encode([[p, d] for p, d in pairs])
    listed = [OutputFile(path=p, size=len(d), sha256=sha256(d)) for p, d in pairs]
    return Bundle(robot, listed, blob, sha256(blob))


_pairs = msgspec.msgpack.Decoder(list[tuple[str, bytes]])


def unpack(blob: bytes) -> list[tuple[str, bytes]] | None:
    """The ``(path, bytes)`` pairs of a bundle, or None if it is not one."""
    try:
        return _pairs.decode(blob)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None


def collect(out: Path, robot: int) -> Bundle:
    """Robot ``robot``'s outputs as written under the run folder ``out``: every file of
    ``agent_K/`` and ``proc/agent-K.json``, read back from disk (so what is sent is what
    the agent wrote, byte for byte)."""
    files = []
    folder = out / f"agent_{robot}"
    if folder.is_dir():
        for path in sorted(folder.rglob("*")):
            if path.is_file() and not path.name.endswith(".tmp"):
                files.append((path.relative_to(out).as_posix(), path.read_bytes()))
    stats = out / "proc" / f"agent-{robot}.json"
    if stats.is_file():
        files.append((stats.relative_to(out).as_posix(), stats.read_bytes()))
    return pack(robot, files)


_answer = msgspec.msgpack.Decoder(OutputsAnswer)


def _ask(session: zenoh.Session, key: str, payload: bytes, robot: int, digest: str,
         timeout_s: float) -> OutputsAnswer | None:
    """One query; the world's answer for this robot and bundle, or None if none came."""
    for reply in session.get(key, payload=payload, timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            msg = _answer.decode(reply.ok.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            continue
        if msg.robot == robot and msg.digest == digest:
            return msg
    return None


def send(session: zenoh.Session, keys: Keys, bundle: Bundle, chunk_bytes: int,
         query_s: float, timeout_s: float,
         give_up: Callable[[], str | None] = lambda: None) -> tuple[str, str]:
    """Offer ``bundle`` to the world and send what it asks for.

    Returns ``(status, detail)``: ``present`` or ``stored`` (done), ``refused`` (the world's
    reason), or ``failed`` (no answer within ``timeout_s``, or ``give_up()`` said why, e.g.
    the world's token went). Each query waits ``query_s`` for its answer.
    """
    key = keys.outputs(bundle.robot)
    deadline = time.monotonic() + timeout_s
    offer = encode(bundle.offer(chunk_bytes))
    payload = offer
    chunks = bundle.chunks(chunk_bytes)
    while True:
        why = give_up()
        if why:
            return "failed", why
        asked = time.monotonic()
        left = deadline - asked
        if left <= 0:
            return "failed", f"the world did not answer within {timeout_s:g} s"
        ans = _ask(session, key, payload, bundle.robot, bundle.digest, min(query_s, left))
        if ans is None:
            # Nothing answered: no queryable known (returns at once) or a slow world.
            time.sleep(max(0.0, min(asked + query_s, deadline) - time.monotonic()))
            continue
        if ans.status in ("present", "stored"):
            return ans.status, ans.reason
        if ans.status == "refused":
            return "refused", ans.reason
        # Past the last chunk the world wants none: ask again with the offer.
        payload = offer if ans.next >= chunks else encode(bundle.chunk(ans.next, chunk_bytes))


@dataclass
class _Transfer:
    offer: OutputsOffer
    parts: list[bytes] = field(default_factory=list)
    size: int = 0


_query = msgspec.msgpack.Decoder(OutputsQuery)


class Collector:
    """The world's queryable on ``outputs/*``: answers offers and chunks, writes the files.

    A FIFO channel polled by :meth:`serve` (from the world's idle and its wait after STOP),
    like the config queryable (rant.net.runconfig): no Zenoh callback thread.
    ``settled[K]`` says what came of robot K's outputs: ``{"status": "received" | "local" |
    "refused", ...}``; ``transfers`` holds the ones under way.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, robots: int, out: Path,
                 max_bytes: int) -> None:
        self.keys = keys
        self.robots = robots
        self.out = out
        self.max_bytes = max_bytes
        self.queryable = PolledQueryable(session, keys.outputs("*"), CHANNEL_SIZE)
        self.settled: dict[int, dict[str, object]] = {}
        self.settled_at: dict[int, float] = {}  # robot -> time.monotonic() it was settled
        self.transfers: dict[int, _Transfer] = {}
        self.stored: dict[int, str] = {}  # robot -> digest of the bundle written last
        self.invalid = 0  # queries that did not decode or named another robot than their key

    def serve(self) -> int:
        """Answer the queries waiting now (never blocks); how many were handled."""
        return self.queryable.drain(self._reply_to)

    def close(self) -> None:
        """Undeclare the queryable (idempotent)."""
        self.queryable.close()

    def _reply_to(self, query: zenoh.Query) -> None:
        """Handle one query and answer it (no answer for one that gets none)."""
        key = str(query.key_expr)
        answer = self._handle(key, query.payload.to_bytes() if query.payload else b"")
        if answer is not None:
            answer_query(query, key, encode(answer))

    def _handle(self, key: str, payload: bytes) -> OutputsAnswer | None:
        robot = self.keys.robot_of(key)
        try:
            msg = _query.decode(payload)
        except (msgspec.DecodeError, msgspec.ValidationError):
            msg = None
        if msg is None or robot is None or msg.robot != robot or not 0 <= robot < self.robots:
            self.invalid += 1
            return None  # speaks for no robot, or for another one than its key: unanswered
        if isinstance(msg, OutputsOffer):
            return self._offer(msg)
        return self._chunk(msg)

    def _answer(self, msg: OutputsOffer | OutputsChunk, status: str, nxt: int = 0,
                reason: str = "") -> OutputsAnswer:
        return OutputsAnswer(robot=msg.robot, digest=msg.digest, status=status,  # type: ignore[arg-type]
                             next=nxt, reason=reason[:400])

    def _refuse(self, msg: OutputsOffer | OutputsChunk, reason: str) -> OutputsAnswer:
        self.transfers.pop(msg.robot, None)
        self.settled[msg.robot] = {"status": "refused", "reason": reason}
        log.error("robot %d's outputs refused: %s", msg.robot, reason)
        return self._answer(msg, "refused", reason=reason)

    def _offer(self, msg: OutputsOffer) -> OutputsAnswer:
        r = msg.robot
        if self.stored.get(r) == msg.digest:
            return self._answer(msg, "stored")  # our answer to its last chunk was lost
        bad = [f.path for f in msg.files if not owned(f.path, r)]
        if bad:
            return self._refuse(msg, f"paths not robot {r}'s to write: {', '.join(bad[:3])}")
        if msg.size > self.max_bytes:
            return self._refuse(msg, f"{msg.size} bytes is more than transport."
                                     f"outputs_max_bytes = {self.max_bytes}")
        if self._present(msg.files):
            self.settled[r] = {"status": "local", "files": len(msg.files),
                               "bytes": sum(f.size for f in msg.files)}
            self.settled_at[r] = time.monotonic()
            return self._answer(msg, "present")
        t = self.transfers.get(r)
        if t is None or t.offer.digest != msg.digest:
            t = self.transfers[r] = _Transfer(msg)
        return self._answer(msg, "send", len(t.parts))

    def _present(self, files: list[OutputFile]) -> bool:
        """Every file is in the run folder with these bytes (the agent wrote it here)."""
        for f in files:
            path = self.out / f.path
            try:
                if path.stat().st_size != f.size or sha256(path.read_bytes()) != f.sha256:
                    return False
            except OSError:
                return False
        return True

    def _chunk(self, msg: OutputsChunk) -> OutputsAnswer:
        r = msg.robot
        if self.stored.get(r) == msg.digest:
            return self._answer(msg, "stored")
        t = self.transfers.get(r)
        if t is None or t.offer.digest != msg.digest:
            return self._refuse(msg, "a chunk of a bundle that was not offered")
        if msg.index != len(t.parts):  # a repeat (our answer was lost) or ahead of us
            return self._answer(msg, "send", len(t.parts))
        t.parts.append(msg.data)
        t.size += len(msg.data)
        if t.size > t.offer.size:
            return self._refuse(msg, f"more bytes than the {t.offer.size} offered")
        if len(t.parts) < t.offer.chunks:
            return self._answer(msg, "send", len(t.parts))
        return self._finish(msg, t)

    def _finish(self, msg: OutputsChunk, t: _Transfer) -> OutputsAnswer:
        blob = b"".join(t.parts)
        if sha256(blob) != t.offer.digest:
            return self._refuse(msg, "the bundle's SHA-256 is not the one offered")
        pairs = unpack(blob)
        listed = {f.path: f for f in t.offer.files}
        if pairs is None or sorted(p for p, _ in pairs) != sorted(listed):
            return self._refuse(msg, "the bundle does not hold the files offered")
        for path, data in pairs:
            f = listed[path]
            if len(data) != f.size or sha256(data) != f.sha256:
                return self._refuse(msg, f"{path} is not the file offered")
        # proc/agent-K.json last: once it is there, the robot's outputs are whole.
        for path, data in sorted(pairs, key=lambda pd: pd[0].startswith("proc/")):
            target = self.out / path
            if target.is_file() and sha256(target.read_bytes()) == listed[path].sha256:
                continue  # already these bytes: not written twice
            target.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(target, data)
        del self.transfers[msg.robot]
        self.stored[msg.robot] = t.offer.digest
        self.settled[msg.robot] = {"status": "received", "files": len(pairs),
                                   "bytes": t.size, "chunks": len(t.parts)}
        self.settled_at[msg.robot] = time.monotonic()
        log.info("robot %d's outputs received: %d files, %d bytes in %d chunks",
                 msg.robot, len(pairs), t.size, len(t.parts))
        return self._answer(msg, "stored")
