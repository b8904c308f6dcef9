"""The lossy radio link between agents and the supervisor, and per-process message counts.

Loss is decided at the sender by a generator seeded from the run seed, so a lossy run is
as reproducible as a clean one: a dropped message is simply never put on the wire. The body
link (world <-> its agent) and the clock never go through here: they are never lossy.
"""

from __future__ import annotations

import hashlib
import resource
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from rant.core.files import write_json_atomic
from rant.core.messages import encode
from rant.net.lifecycle import loop_cpu_by_thread_s, loop_cpu_s, process_cpu_s

_SHORT_KEYS: dict[str, bytes] = {}  # key -> its digest form (no ``rant/<run_id>/``)
# A fresh 16-byte blake2b, copied for every fold: the same state as a new hash, without
# the constructor's keyword parsing (about 0.5 us of the 1.8 a fold takes).
_BLAKE2B_16 = hashlib.blake2b(digest_size=16)


@dataclass
class Counters:
    """What one process sent, lost to the radio, and refused as invalid."""

    sent: int = 0  # radio messages offered to the radio
    dropped: int = 0  # of those, lost by the radio model
    invalid: int = 0  # inbound payloads refused by validation
    lost_in_transit: int = 0  # counted messages that never arrived (real network loss)
    # A hash chain kept as bytes (not a hashlib object) so the counters can be checkpointed.
    digest: bytes = field(default=bytes(16))

    def record(self, key: str, payload: bytes) -> None:
        """Fold one published payload into the process's message digest.

        The ``rant/<run_id>/`` prefix is left out so runs with different ids compare.
        """
        # One call over the concatenation: the same bits as updating piece by piece.
        short = _SHORT_KEYS.get(key)
        if short is None:
            short = _SHORT_KEYS[key] = key.split("/", 2)[-1].encode()
        h = _BLAKE2B_16.copy()
        h.update(b"".join((self.digest, short, len(payload).to_bytes(4, "little"), payload)))
        self.digest = h.digest()

    def as_dict(self) -> dict[str, object]:
        """JSON-ready view."""
        return {"sent": self.sent, "dropped": self.dropped, "invalid": self.invalid,
                "lost_in_transit": self.lost_in_transit, "digest": self.digest.hex()}


class Radio:
    """Sender side of the lossy radio: ``send`` publishes a message unless the channel drops it."""

    def __init__(self, loss: float, rng: np.random.Generator, counters: Counters) -> None:
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"radio loss must be in [0, 1), got {loss}")
        self.loss = loss
        self.rng = rng
        self.counters = counters

    def send(self, pub: zenoh.Publisher | None, key: str, msg: object) -> bool:
        """Offer ``msg`` to the radio; True if it went on the wire.

        With ``pub`` None the draw and the counts happen but nothing is published: a
        restarted supervisor replays ticks it had already answered.
        """
        self.counters.sent += 1
        # One draw per message whatever the loss, so changing loss never shifts other draws.
        if self.rng.random() < self.loss:
            self.counters.dropped += 1
            return False
        payload = encode(msg)  # type: ignore[arg-type]
        self.counters.record(key, payload)
        if pub is not None:
            pub.put(payload)
        return True


def counted(key: str, msg: object, counters: Counters | None) -> bytes:
    """``msg`` encoded and folded into the digest as sent on ``key``, ready to publish.

    Callers that bundle payloads (``rant.core.bundle``) or replay a tick use it directly, so a
    digest never depends on how or whether the payload went out.
    """
    payload = encode(msg)  # type: ignore[arg-type]
    if counters is not None:
        counters.record(key, payload)
    return payload


def put(pub: zenoh.Publisher, key: str, msg: object, counters: Counters | None = None) -> None:
    """Publish a lossless message (body link or clock), folding it into the digest."""
    pub.put(counted(key, msg, counters))


def peak_rss_mib() -> float:
    """This process's own peak RSS (MiB): ``VmHWM``, the high-water mark of its memory
    since its ``exec``. ``ru_maxrss`` is not: Linux carries a parent's high-water mark into
    a child across fork and exec, so an agent started by a 180 MB warm worker reported
    180 MB (seen in sweeps, docs/performance.md "A trap in the RSS figures"). Falls back to
    ``ru_maxrss`` where there is no ``/proc``."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def resource_usage() -> dict[str, float | dict[str, float]]:
    """CPU seconds (in all, since the tick loop began, and that by thread kind) and peak
    RSS (MiB) so far."""
    return {"cpu_s": process_cpu_s(), "loop_cpu_s": loop_cpu_s(),
            "loop_cpu_by_thread_s": loop_cpu_by_thread_s(), "peak_rss_mib": peak_rss_mib()}


def write_stats(path: Path, data: dict[str, object]) -> None:
    """Write a process's stats file atomically (tmp + rename), so a crash never leaves half.

    CPU time and peak RSS are added under ``resources``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, {**data, "resources": resource_usage()})
