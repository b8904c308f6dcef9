"""One sample per link per tick for robots that share a process: a bundle of payloads.

When one agent process hosts several robots (``run.agents_per_process``), the world sends
that host one SENSORS bundle a tick and the host answers with one WHEEL_CMD bundle, in
place of one sample per robot each way. A Zenoh put or receive costs 35-40 us of CPU in
Python here, so this removes most of the per-robot transport cost of a hosted swarm.

A bundle is a msgpack array of byte strings, each exactly the payload the robot's own key
would have carried, so receivers decode and validate every item with the same codec and
every process's message digest is unchanged (results stay identical, tested).
"""

from __future__ import annotations

from typing import Annotated

import msgspec
from msgspec import Meta

MAX_ITEMS = 100_000  # robots per bundle at most: the largest team a run accepts
MAX_ITEM_BYTES = 1 << 20  # bytes per item at most: far above any body-link message

_encoder = msgspec.msgpack.Encoder()
_decoder = msgspec.msgpack.Decoder(
    Annotated[list[Annotated[bytes, Meta(max_length=MAX_ITEM_BYTES)]],
              Meta(max_length=MAX_ITEMS)])


def pack(payloads: list[bytes]) -> bytes:
    """One bundle of already-encoded payloads, in the given order."""
    return _encoder.encode(payloads)


def unpack(data: bytes) -> list[bytes] | None:
    """The payloads of a bundle, or ``None`` if ``data`` is not a well-formed bundle."""
    try:
        return _decoder.decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
