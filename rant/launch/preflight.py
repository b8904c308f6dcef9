"""The environment a run needs, checked before any child starts (issue 16).

A bad environment is not a bad run: a run folder that cannot be written (a parent that is
a file, a read-only or full disk), a listen port already taken, a run id that a live run
on the same network already uses. Each is found here, in the launcher's own process,
before a single child is spawned, and raised as :class:`BadEnvironmentError`: one line
saying what is wrong and how to mend it (``launch.py`` exits 2 on it). A config written for a
newer config schema is refused earlier, by the loader (``rant.core.config``).

Mid-run, a run folder that stops taking writes (the disk filled, the folder went away)
must not lose the results: :func:`save_results` writes ``results.json`` to a fallback
folder instead and says where (:func:`fallback_folder`).
"""

from __future__ import annotations

import contextlib
import errno
import os
import socket
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rant.core.config import Config
from rant.core.files import write_json_atomic
from rant.launch.launcher import LaunchError
from rant.net.topology import Topology, bind_error

PROBE = ".rant-write-probe"  # file the folder probe writes, syncs and removes
PROBE_BYTES = 64 * 1024  # bytes ; a probe as large as a few ticks of journals, so a disk with
# a few free blocks left (full in all but name) fails here, not at tick 3


class BadEnvironmentError(LaunchError):
    """The machine or network cannot host this run; the message says what to change."""


def _why(exc: OSError) -> str:
    """An OSError in words: the disk is full, read-only, a parent is a file..."""
    code = exc.errno
    if code == errno.ENOSPC or code == errno.EDQUOT:
        return "the disk is full (no space left on device)"
    if code == errno.EROFS:
        return "it is on a read-only file system"
    if code in (errno.EACCES, errno.EPERM):
        return "this user may not write there (permission denied)"
    if code == errno.ENOTDIR:
        return "a part of its path is a file, not a folder"
    if code == errno.EEXIST:
        return "a file of that name is in the way"
    return exc.strerror or str(exc)


def check_run_folder(out: Path) -> None:
    """Create ``out`` and prove it takes a write and a sync; :class:`BadEnvironmentError` if not.

    Permissions are not read (root writes through them, ACLs and read-only mounts are not in
    the mode bits): the probe writes :data:`PROBE_BYTES`, syncs them and removes the file.
    """
    mend = "pick a writable folder with --out DIR"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadEnvironmentError(
            f"run folder {out} cannot be created: {_why(exc)}; {mend}") from None
    if not out.is_dir():
        raise BadEnvironmentError(f"run folder {out} is a file, not a folder; {mend}")
    probe = out / PROBE
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o644)
        try:
            left = memoryview(bytes(PROBE_BYTES))
            while left:
                left = left[os.write(fd, left):]
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        full = exc.errno in (errno.ENOSPC, errno.EDQUOT)
        raise BadEnvironmentError(
            f"run folder {out} cannot be written: {_why(exc)}; "
            + ("free some space or pick a folder on another disk with --out DIR" if full
               else mend)) from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()


def check_ports(topo: Topology, deployment: str) -> None:
    """The listen endpoints must be free: the world's, and (processes) the supervisor's."""
    ends = [("world", topo.world)]
    if deployment == "processes":
        ends.append(("supervisor", topo.supervisor))
    for role, endpoint in ends:
        exc = bind_error(endpoint)
        if exc is None:
            continue
        host, _, port = endpoint.partition("/")[2].rpartition(":")
        which = ("--listen's port" if role == "world"
                 else "the supervisor's port (--listen's port + 1)")
        if exc.errno == errno.EADDRINUSE:
            what = f"{which} {port} on {host} is already in use"
            mend = ("stop what holds it (`ss -ltnp 'sport = :" + port + "'` names it) or give "
                    "--listen another port whose next port is free too, or leave --listen "
                    "out for two free loopback ports")
        elif exc.errno == errno.EADDRNOTAVAIL or isinstance(exc, socket.gaierror):
            what = f"{host} is not an address of this machine"
            mend = "listen on one of its addresses, or 0.0.0.0 for all of them"
        elif exc.errno == errno.EACCES:
            what = f"{which} {port} needs privileges this user lacks"
            mend = "use a port above 1023"
        else:
            what = f"cannot listen on {endpoint}: {exc.strerror or exc}"
            mend = "check the address and port"
        raise BadEnvironmentError(f"--listen {topo.world}: {what}; {mend}")


def check_run_id(cfg: Config, connect: Sequence[str]) -> None:
    """No live run on the ``connect`` endpoints may use this run's id.

    Two runs of one id on one network would share every key (``rant/<run_id>/...``): each
    would hear the other's ticks and commands. The runs reachable are those on the extra
    endpoints every process dials (a router, or another run's listener); without any, the
    new run's processes link only to each other and nothing can collide. The probe opens a
    session to them and asks for the run's liveliness tokens (every process of a run holds
    one, ``rant/<run_id>/alive/<role>/<id>``).
    """
    if not connect:
        return
    from rant.core.keys import Keys
    from rant.net.lifecycle import run_id
    from rant.net.transport import Node, make_config

    rid = run_id(cfg)
    keys = Keys(rid)
    with Node(make_config(cfg.transport, [], list(connect), "observer")) as node:
        holders = []
        for reply in node.session.liveliness().get(keys.alive_any(),
                                                   timeout=cfg.clock.config_query_s):
            if reply.ok is not None and (token := keys.parse_alive(str(reply.ok.key_expr))):
                holders.append("/".join(token))
    if holders:
        raise BadEnvironmentError(
            f"run id {rid!r} is already in use by a live run reachable at "
            f"{', '.join(connect)} (its {', '.join(sorted(holders)[:3])} "
            f"{'answer' if len(holders) > 1 else 'answers'}); give this run another id with "
            "--run-id ID, or leave --run-id out for a generated one")


def preflight(cfg: Config, world_listen: str | None, connect: Sequence[str]) -> None:
    """Every check of the environment a run needs, before any child starts; the run folder
    last, so a run refused for its port or run id leaves no folder behind."""
    if world_listen:
        check_ports(Topology.from_listen(world_listen), cfg.run.deployment)
    check_run_id(cfg, connect)
    check_run_folder(Path(cfg.run.out))


# ----------------------------------------------------------------------- mid-run failure


def fallback_folder(cfg: Config) -> Path:
    """Where results go when the run folder stopped taking writes mid-run:
    ``run.fallback_out`` if set, else ``<system temp folder>/rant-fallback/<run_id>``."""
    from rant.net.lifecycle import run_id

    base = (Path(cfg.run.fallback_out) if cfg.run.fallback_out
            else Path(tempfile.gettempdir()) / "rant-fallback")
    return base / run_id(cfg)


def save_results(cfg: Config, out: Path, files: dict[str, Any]) -> Path | None:
    """Write each ``name -> JSON data`` of ``files`` into ``out``; None if all went there.

    If the run folder refuses a write, every file goes to :func:`fallback_folder` instead
    (with a ``README`` naming the run folder, which still holds what the children wrote),
    and that folder is returned. :class:`LaunchError` if the fallback refuses too, with both
    reasons: nothing is left to try.
    """
    try:
        for name, data in files.items():
            write_json_atomic(out / name, data)
        return None
    except OSError as exc:
        first = exc
    spare = fallback_folder(cfg)
    try:
        spare.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            write_json_atomic(spare / name, data)
        (spare / "README").write_text(
            f"The run folder {out} refused a write at the end of the run "
            f"({_why(first)}); the launcher wrote these files here instead. The children's "
            f"own outputs are in {out}.\n")
    except OSError as exc:
        raise LaunchError(f"results could not be written to the run folder {out} "
                          f"({_why(first)}) nor to the fallback {spare} ({_why(exc)}); "
                          "free some space and set run.fallback_out to a writable folder"
                          ) from None
    return spare
