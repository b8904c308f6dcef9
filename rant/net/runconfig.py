"""The run's config over Zenoh: the world serves it, an agent started without ``--config``
fetches it.

The world declares a queryable on ``rant/<run>/config`` (:meth:`rant.core.keys.Keys.config`)
with a FIFO channel handler, polled from its reactor's ``idle`` (a callback queryable would
hold a non-daemon thread, DESIGN section 8). Each reply is a ``RUN_CONFIG`` message: the
run id, the resolved TOML and its digest. An agent asks ``rant/<run>/config`` when it was
given ``--run-id``, else ``rant/*/config``, and refuses to guess when several runs answer.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import TextIO

import msgspec
import zenoh

from rant.core.config import Config, config_digest
from rant.core.keys import CONFIG_ANY, Keys, run_of_config_key
from rant.core.messages import RunConfig, encode
from rant.net.transport import PolledQueryable, answer_query

CHANNEL_SIZE = 256  # queries waiting for the world's next idle (agents join a few at a time)


class NoRunError(RuntimeError):
    """No world answered for the run within the startup timeout."""


class SeveralRunsError(RuntimeError):
    """More than one run answered and no ``--run-id`` says which."""


class ConfigServer:
    """The world's queryable: answers every query on its run's config key."""

    def __init__(self, session: zenoh.Session, keys: Keys, cfg: Config, run_id: str) -> None:
        self.key = keys.config()
        self.payload = encode(RunConfig(run_id=run_id, toml=cfg.to_toml(),
                                        config=config_digest(cfg)))
        self.queryable = PolledQueryable(session, self.key, CHANNEL_SIZE)
        self.served = 0

    def serve(self) -> int:
        """Answer the queries waiting now (never blocks); how many were answered."""
        n = self.queryable.drain(lambda q: answer_query(q, self.key, self.payload))
        self.served += n
        return n

    def close(self) -> None:
        """Undeclare the queryable (idempotent)."""
        self.queryable.close()


_decoder = msgspec.msgpack.Decoder(RunConfig)


def query_runs(session: zenoh.Session, run_id: str | None,
               timeout_s: float) -> dict[str, RunConfig]:
    """Run id -> its RUN_CONFIG, from every world that answers within ``timeout_s``.

    A reply that does not decode, or whose key and run id disagree, is left out.
    """
    selector = Keys(run_id).config() if run_id else CONFIG_ANY
    found: dict[str, RunConfig] = {}
    for reply in session.get(selector, timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            msg = _decoder.decode(reply.ok.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            continue
        if run_of_config_key(str(reply.ok.key_expr)) == msg.run_id:
            found[msg.run_id] = msg
    return found


def fetch(session: zenoh.Session, run_id: str | None, endpoints: Sequence[str],
          timeout_s: float, query_s: float, notice_s: float,
          stream: TextIO | None = None) -> RunConfig:
    """The run's RUN_CONFIG, asking every ``query_s`` until ``timeout_s`` has passed.

    Says on ``stream`` (stderr) every ``notice_s`` that no run answered yet, naming the
    endpoints and the run asked for; raises :class:`NoRunError` at the timeout and
    :class:`SeveralRunsError` when several runs answer ``rant/*/config``.
    """
    stream = stream or sys.stderr
    start = time.monotonic()
    next_notice = start + notice_s
    wanted = f"run {run_id!r}" if run_id else "any run"
    where = ", ".join(endpoints) or "(no --connect endpoint)"
    while True:
        asked = time.monotonic()
        found = query_runs(session, run_id, query_s)
        if len(found) > 1:
            raise SeveralRunsError(
                f"{len(found)} runs answer on this network: {', '.join(sorted(found))}; "
                "say which with --run-id ID")
        if found:
            return next(iter(found.values()))
        now = time.monotonic()
        if now - start >= timeout_s:
            others = "" if not run_id else _others(session, query_s)
            raise NoRunError(f"no world answered for {wanted} at {where} within "
                             f"{timeout_s:g} s{others}")
        if now >= next_notice:
            others = "" if not run_id else _others(session, query_s)
            stream.write(f"agent: no world answers for {wanted} at {where} yet "
                         f"({now - start:.0f} s of {timeout_s:g} s){others}; still trying "
                         "(check the address, the ports, the run id and, under --secure, "
                         "the agent's credentials)\n")
            stream.flush()
            next_notice = now + notice_s
        # A query with no queryable known yet (the link still opening) returns at once.
        time.sleep(max(0.0, asked + query_s - time.monotonic()))


def _others(session: zenoh.Session, query_s: float) -> str:
    """``"; runs answering: A, B"`` when the run asked for is absent but others answer."""
    found = query_runs(session, None, query_s)
    return f"; runs answering: {', '.join(sorted(found))}" if found else ""
