"""The live observer: streams a run to rerun while it runs, from a Zenoh session of its own.

``python -m rant.analysis.live --config RUN/config.toml --connect WORLD --connect SUPERVISOR
[--listen EP] (--rrd PATH | --spawn | --serve [--serve-host H] [--grpc-port P] [--web-port P])``

It subscribes to the world's truth and progress, the supervisor's environment state and
map snapshots (``Keys.maps()``), the radio both ways and the clock's STOP, and draws the
scene of :mod:`rant.analysis.scene` (the post-hoc recording's, so both look alike). It is
never in the lockstep path: it publishes nothing, declares no liveliness token, and is in
no handshake, so no process waits for it; every subscription is a ``RingChannel`` that
drops its oldest samples when the observer falls behind, so Zenoh's receive threads never
block on it (DESIGN section 8). A run with an observer has the results of one without
(tests/test_live.py). Agents publish their radio to the supervisor only, and peers do not
route for each other, so agents also dial the observer's ``--listen`` endpoint
(``launch.py --viewer`` wires it); under ``--secure`` the observer checks their passwords
against the folder's ``credentials.txt``.

Sinks: ``--rrd`` a file; ``--spawn`` the native viewer (no display: it says so and writes
``run.rrd`` in the run folder); ``--serve`` a web viewer by the rerun CLI
(``rerun --serve-web --bind HOST``), on 127.0.0.1 unless ``--serve-host`` says otherwise
(the SDK's own serve functions listen on every interface).
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
from collections import defaultdict, deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rant.core.config import Config
from rant.core.keys import Keys
from rant.core.messages import (
    Block,
    Bullseye,
    Codec,
    EnvState,
    MapsSnapshot,
    Progress,
    RadioDown,
    RadioUp,
    SampleRequest,
    SampleResponse,
    Stop,
    StopAll,
    Telemetry,
    Truth,
)

# Streaming, not the run: nothing here can change a result.
# s (wall) ; buffered samples go to rerun 5 times a second: a live view that keeps up, at
# about half the CPU of 10 (each flush is ~9 send_columns per robot, ~100 us each)
FLUSH_PERIOD_S = 0.2
POLL_S = 0.02  # s (wall) ; the ring buffers are read 50 times a second
RING_CAPACITY = 50_000  # samples per subscription held while the observer catches up
TRUTH_KEEP_TICKS = 4096  # ticks of truth kept to match telemetry that arrives later
SERVE_WAIT_S = 20.0  # s (wall) ; how long the rerun server may take to listen
DRAIN_AFTER_STOP_S = 0.5  # s (wall) ; last samples still in flight when STOP arrives
# s (wall) ; how long a token's change waits for a STOP that it may have overtaken (agents
# leave after STOP; their tokens come over their own links, STOP over the world's)
LATE_STOP_S = 1.0
RADIO_SERIES: dict[type, str] = {  # message type -> its cumulative counter in the recording
    SampleRequest: "radio/up/sample_request", Bullseye: "radio/up/bullseye",
    Telemetry: "radio/up/telemetry", SampleResponse: "radio/down/sample_response",
    Block: "radio/down/block", StopAll: "radio/down/stop_all"}


@dataclass
class _Track:
    """One robot's samples waiting for the next flush."""

    truth: list[tuple[int, float, float, float]] = field(default_factory=list)
    trail: list[tuple[int, float, float]] = field(default_factory=list)  # unfinished piece
    tel: list[Telemetry] = field(default_factory=list)
    mode: str | None = None


class LiveScene:
    """Decoded messages in, batched rerun calls out; no transport, so tests can feed it."""

    def __init__(self, rec: Any, cfg: Config) -> None:
        import rerun as rr

        from rant.analysis import scene
        from supervisor.referee import Referee

        self.rr = rr
        self.rec = rec
        self.cfg = cfg
        self.scene = scene
        self.period = cfg.clock.period_s
        self.half = cfg.world.arena.half_size_m
        self.robots = cfg.run.robots
        field_ = Referee(cfg, cfg.run.seed).field  # the hidden field, as the supervisor builds it
        self.blob_mask = np.asarray(field_.blob_mask, dtype=bool)
        self.tracks = [_Track() for _ in range(self.robots)]
        self.truth_at: dict[int, tuple[list[int], list[float], list[float]]] = {}
        self.truth_order: deque[int] = deque()  # ticks of truth_at, oldest first
        self.latest_truth = -1
        self.counts: dict[str, int] = defaultdict(int)  # cumulative, as sent to rerun
        self.heard: dict[str, list[int]] = defaultdict(list)  # ticks of messages since then
        self.vmax: dict[str, float] = {}
        self.discs: list[tuple[float, float, float]] = []
        self.lost: set[int] = set()
        self.hotspots = 0
        self.env_seen = False
        self.missed_truth = 0
        walls, obstacles = scene.layout(cfg)
        scene.log_scene(rec, self.robots, walls, obstacles, _mode_names())
        scene.log_field(rec, self.half, field_.R, field_.centres_m)
        scene.set_time(rec, 0, self.period)
        rec.log("team/hotspots_found", rr.Scalars(0.0))

    # ------------------------------------------------------------------ messages in

    def take(self, msg: object) -> None:
        """Buffer one decoded message (Truth, Telemetry and other radio, Progress, ...)."""
        if isinstance(msg, Truth):
            self._truth(msg)
        elif isinstance(msg, Telemetry):
            self.tracks[msg.robot].tel.append(msg)
            self._count(msg)
        elif isinstance(msg, Block):
            self._count(msg)
            disc = (round(msg.x, 6), round(msg.y, 6), round(msg.r, 6))
            if disc not in self.discs:  # every robot is told: one disc, many messages
                self.discs.append(disc)
                self.scene.set_time(self.rec, msg.tick, self.period)
                self.scene.log_blocks(self.rec, self.discs)
        elif isinstance(msg, tuple(RADIO_SERIES)):
            self._count(msg)
        elif isinstance(msg, Progress):
            if msg.hotspots != self.hotspots:
                self.hotspots = msg.hotspots
                self.scene.set_time(self.rec, msg.tick, self.period)
                self.rec.log("team/hotspots_found", self.rr.Scalars(float(msg.hotspots)))
        elif isinstance(msg, MapsSnapshot):
            self._maps(msg)
        elif isinstance(msg, EnvState) and not self.env_seen:
            self.env_seen = True
            self._event(0, "environment: " + ", ".join(
                f"{k} {getattr(msg, k)}" for k in msg.__struct_fields__), "INFO")

    def _truth(self, msg: Truth) -> None:
        if msg.tick > self.latest_truth + 1:  # from tick 0: a late start is a miss too
            self.missed_truth += msg.tick - self.latest_truth - 1
        self.latest_truth = max(self.latest_truth, msg.tick)
        if msg.tick not in self.truth_at:
            self.truth_order.append(msg.tick)
        self.truth_at[msg.tick] = (msg.robots, msg.x, msg.y)
        while len(self.truth_order) > TRUTH_KEEP_TICKS:
            self.truth_at.pop(self.truth_order.popleft(), None)
        for r, x, y, th in zip(msg.robots, msg.x, msg.y, msg.theta, strict=False):
            if r < self.robots:
                self.tracks[r].truth.append((msg.tick, x, y, th))

    def _count(self, msg: Any) -> None:
        self.heard[RADIO_SERIES[type(msg)]].append(int(msg.tick))

    def _maps(self, msg: MapsSnapshot) -> None:
        maps = msg.arrays()
        for name in self.scene.TIME_MAPS:  # running maxima: colours stay put as maps grow
            self.vmax[name] = max(self.vmax.get(name, 0.0), float(maps[name].max()), 1e-9)
        self.scene.log_maps(self.rec, msg.tick, self.period, maps, self.half, self.vmax,
                            self.blob_mask)

    def _event(self, tick: int, text: str, level: str) -> None:
        self.scene.set_time(self.rec, tick, self.period)
        self.rec.log("events", self.rr.TextLog(text, level=level))

    def alive(self, robot: int, alive: bool, tick: int | None = None) -> None:
        """An agent's liveliness token came or went (at ``tick``, default the newest truth's):
        lost and rejoined robots as events."""
        tick = max(self.latest_truth, 0) if tick is None else tick
        if not alive and robot not in self.lost:
            self.lost.add(robot)
            self._event(tick, f"robot {robot} lost", "WARN")
        elif alive and robot in self.lost:
            self.lost.discard(robot)
            self._event(tick, f"robot {robot} joined", "INFO")

    # ------------------------------------------------------------------ rerun out

    def flush(self, final: bool = False) -> None:
        """Send everything buffered: one call per entity, however many ticks it holds."""
        sc, p = self.scene, self.period
        for r, tr in enumerate(self.tracks):
            if tr.truth:
                t, x, y, th = (np.array(c) for c in zip(*tr.truth, strict=True))
                base = f"arena/robots/{r}"
                sc.send_poses(self.rec, f"{base}/truth", t, x, y, th, p,
                              arrows=f"{base}/heading")
                tr.trail += [(int(a), float(b), float(c)) for a, b, c in zip(t, x, y, strict=True)]
                tr.truth = []
            if tr.trail:
                t, x, y = (np.array(c) for c in zip(*tr.trail, strict=True))
                pt, strips, keep = sc.trail_pieces(t, x, y, final=final)
                sc.send_trail(self.rec, r, pt, strips, p)
                tr.trail = tr.trail[keep:]
            self._flush_telemetry(r, tr, final)
        # Cumulative counts by the messages' ticks. A tick's radio is all in once the world
        # is past it (lockstep), so only ticks before the newest truth go out: the series
        # never has to go back on a value it has drawn.
        for path, heard in self.heard.items():
            ready = [t for t in heard if final or t < self.latest_truth]
            if ready:
                ticks, n = np.unique(np.asarray(ready, dtype=np.int64), return_counts=True)
                total = self.counts[path] + np.cumsum(n)
                sc.send_series(self.rec, path, ticks, total, p)
                self.counts[path] = int(total[-1])
                self.heard[path] = [t for t in heard if not (final or t < self.latest_truth)]

    def _flush_telemetry(self, r: int, tr: _Track, final: bool) -> None:
        sc, p = self.scene, self.period
        msgs = sorted(tr.tel, key=lambda m: (m.tick, m.seq))
        if not msgs:
            return
        # Estimates the truth has not reached yet wait for it (unless the run is over).
        ready = [m for m in msgs if final or m.tick <= self.latest_truth]
        tr.tel = [m for m in msgs if not (final or m.tick <= self.latest_truth)]
        if not ready:
            return
        t = np.array([m.tick for m in ready], dtype=np.int64)
        modes = [m.mode for m in ready]
        base = f"arena/robots/{r}"
        sc.send_poses(self.rec, f"{base}/estimate", t, np.array([m.x for m in ready]),
                      np.array([m.y for m in ready]), np.array([m.theta for m in ready]), p,
                      labels=[f"robot {r} estimate: {m}" for m in modes],
                      arrows=f"{base}/estimate_heading")
        change = sc.mode_changes(modes, tr.mode)
        sc.send_modes(self.rec, r, t[change], [modes[k] for k in change], p)
        tr.mode = modes[-1]
        sc.send_series(self.rec, f"robots/{r}/neff", t, np.array([m.neff for m in ready]), p)
        err_t, err = [], []
        for m in ready:
            at = self.truth_at.get(m.tick)
            if at is not None and r in at[0]:
                k = at[0].index(r)
                err_t.append(m.tick)
                err.append(float(np.hypot(m.x - at[1][k], m.y - at[2][k])))
        sc.send_series(self.rec, f"robots/{r}/loc_error_m", np.array(err_t), np.array(err), p)
        clouds = [m for m in ready if m.particles]
        if clouds:
            width = max(len(m.particles) // 2 for m in clouds)
            px = np.full((len(clouds), width), np.nan)
            py = np.full((len(clouds), width), np.nan)
            for k, m in enumerate(clouds):
                xy = np.asarray(m.particles, dtype=float)
                px[k, : xy.size // 2], py[k, : xy.size // 2] = xy[0::2][: xy.size // 2], xy[1::2]
            sc.send_particles(self.rec, r, np.array([m.tick for m in clouds]), px, py, p)

    def finish(self, text: str) -> None:
        """The run is over: flush what is left and say why it ended."""
        self.flush(final=True)
        tick = max(self.latest_truth, 0)
        missed = f"; {self.missed_truth} ticks of truth missed" if self.missed_truth else ""
        self._event(tick, text + missed, "INFO")


def _mode_names() -> tuple[str, ...]:
    from rant.analysis.rundata import MODE_NAMES

    return MODE_NAMES


# ---------------------------------------------------------------------- sinks


def _wait_listening(host: str, port: int, proc: subprocess.Popen[bytes], seconds: float) -> None:
    """Until ``host:port`` accepts a connection (a port has no event to wait on: poll it)."""
    from rant.net.transport import Deadline

    deadline = Deadline(seconds)
    while not deadline.expired():
        if proc.poll() is not None:
            raise RuntimeError(f"the rerun server exited with code {proc.returncode}")
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex((host, port)) == 0:
                return
        time.sleep(POLL_S)
    raise RuntimeError(f"the rerun server did not listen on {host}:{port} within {seconds} s")


def _pdeathsig() -> Any:
    """A preexec function for a child that gets SIGTERM when its parent dies (Linux prctl);
    ``ctypes`` is loaded here, in the parent, so the child runs one foreign call only."""
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl
    pr_set_pdeathsig, sigterm = 1, int(signal.SIGTERM)
    return lambda: prctl(pr_set_pdeathsig, sigterm)


def web_url(host: str, web_port: int, grpc_port: int) -> str:
    """The address to open in a browser for a web viewer served on ``host``."""
    shown = socket.gethostname() if host in ("0.0.0.0", "::") else host
    grpc = urllib.parse.quote(f"rerun+http://{shown}:{grpc_port}/proxy", safe="")
    return f"http://{shown}:{web_port}/?url={grpc}"


def rerun_binary() -> str:
    """The rerun CLI's own executable, not the Python wrapper on PATH (which runs it as a
    child and would leave it behind when stopped)."""
    import os

    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    try:
        import rerun_cli
    except ImportError:
        return shutil.which("rerun") or "rerun"
    here = Path(rerun_cli.__file__).parent
    for cand in (here / "Rerun.app" / "Contents" / "MacOS" / "Rerun", here / "rerun.exe",
                 here / "rerun"):
        if cand.exists():
            return str(cand)
    return shutil.which("rerun") or "rerun"


def serve(host: str, grpc_port: int, web_port: int) -> tuple[subprocess.Popen[bytes], str]:
    """Start ``rerun --serve-web`` bound to ``host``; the server and the gRPC url to log to.

    The server runs in a session of its own, so the signal that stops the observer (the
    launcher signals its group) leaves it up until the observer has sent its last data and
    stops it; on Linux it also dies with the observer (``PR_SET_PDEATHSIG``).
    """
    cmd = [rerun_binary(), "--serve-web", "--bind", host, "--port", str(grpc_port),
            "--web-viewer-port", str(web_port)]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=_pdeathsig() if sys.platform == "linux" else None)
    local = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    try:
        _wait_listening(local, grpc_port, proc, SERVE_WAIT_S)
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    return proc, f"rerun+http://{local}:{grpc_port}/proxy"


def open_stream(args: argparse.Namespace,
                cfg: Config) -> tuple[Any, subprocess.Popen[bytes] | None]:
    """The recording stream with its sink (file, native viewer or web server)."""
    import rerun as rr

    from rant.analysis import scene
    from rant.analysis.recording import has_display
    from rant.net.lifecycle import run_dir, run_id

    bp = scene.blueprint(cfg.run.robots, cfg.world.arena.half_size_m, live=True)
    rec = rr.RecordingStream(scene.APP_ID, recording_id=f"{run_id(cfg)}-live")
    server = None
    rrd = args.rrd
    if args.spawn and not has_display():
        rrd = str(run_dir(cfg) / "run.rrd")
        print(f"no display for the rerun viewer: writing {rrd} instead (open it with "
              f"`rerun {rrd}` where there is a screen, or run with --serve)", flush=True)
    if rrd:
        rec.save(rrd, default_blueprint=bp)
    elif args.spawn:
        rr.spawn(port=args.viewer_port, recording=rec, default_blueprint=bp)
    else:
        server, url = serve(args.serve_host, args.grpc_port, args.web_port)
        rec.connect_grpc(url, default_blueprint=bp)
        print(f"web viewer: {web_url(args.serve_host, args.web_port, args.grpc_port)}",
              flush=True)
    rec.send_recording_name(f"RANT {run_id(cfg)} (live)")
    return rec, server


# ---------------------------------------------------------------------- transport


def _zenoh_config(cfg: Config, listen: Sequence[str], connect: Sequence[str]) -> Any:
    """The observer role's session; under ``--secure`` its listener knows the passwords."""
    from rant.net.transport import make_config, zenoh_config_path
    from rant.security.generate import CREDENTIALS

    conf = make_config(cfg.transport, listen, connect, "observer",
                       cfg.faults.stall_timeout_s)
    path = zenoh_config_path(cfg.transport, "observer")
    creds = Path(path).parent / CREDENTIALS if path else None
    if listen and creds is not None and creds.exists():
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(creds)))
    return conf


class Feed:
    """The observer's subscriptions, each a ring buffer polled by the observer's loop."""

    def __init__(self, session: Any, keys: Keys, robots: int) -> None:
        import zenoh

        self.keys = keys
        self.codec = Codec(robots)

        def ring() -> Any:
            return zenoh.handlers.RingChannel(RING_CAPACITY)

        self.subs = {
            "truth": session.declare_subscriber(keys.truth(), ring()),
            "up": session.declare_subscriber(keys.radio_up("*"), ring()),
            "down": session.declare_subscriber(keys.radio_down("*"), ring()),
            "progress": session.declare_subscriber(keys.progress(), ring()),
            "env": session.declare_subscriber(keys.env(), ring()),
            "maps": session.declare_subscriber(keys.maps(), ring()),
            "stop": session.declare_subscriber(keys.stop(), ring()),
        }
        self.alive = session.liveliness().declare_subscriber(
            f"{keys.root}/alive/**", ring(), history=True)
        self.types: dict[str, object] = {"truth": Truth, "up": RadioUp, "down": RadioDown,
                                         "progress": Progress, "env": EnvState,
                                         "maps": MapsSnapshot, "stop": Stop}

    def poll(self) -> list[object]:
        """Every message waiting now, decoded and validated (invalid ones are counted)."""
        out: list[object] = []
        for name, sub in self.subs.items():
            while (sample := sub.try_recv()) is not None:
                key = str(sample.key_expr)
                sender = self.keys.robot_of(key) if name in ("up", "down") else None
                msg = self.codec.decode(self.types[name], sample.payload.to_bytes(), sender)
                if msg is not None:
                    out.append(msg)
        return out

    def tokens(self) -> list[tuple[str, str, bool]]:
        """Liveliness changes: (role, id, alive)."""
        import zenoh

        out = []
        while (sample := self.alive.try_recv()) is not None:
            parts = str(sample.key_expr).split("/")
            out.append((parts[-2], parts[-1], sample.kind != zenoh.SampleKind.DELETE))
        return out

    def close(self) -> None:
        """Undeclare every subscription (the session closes them anyway)."""
        for sub in [*self.subs.values(), self.alive]:
            sub.undeclare()


def observe(cfg: Config, feed: Feed, live: LiveScene, halt: threading.Event,
            grace_s: float = LATE_STOP_S) -> str:
    """Poll the feed and draw until STOP, the world's token goes or ``halt`` is set (a
    signal); why the run ended. What the rings hold is drawn in every case.

    Tokens and STOP come over different links (each agent dials the observer), so the
    tokens of agents leaving after STOP, and even the world's, can overtake it: a token
    change waits ``grace_s`` for a STOP before it counts (a lost robot's event keeps the
    tick it was seen at), and after STOP every agent leaves, which is no loss."""
    from rant.net.transport import Deadline

    ended: str | None = None
    flush = Deadline(FLUSH_PERIOD_S)
    world_gone: Deadline | None = None  # the world's token went: its STOP may still come
    tokens: deque[tuple[Deadline, int, bool, int]] = deque()  # agents' changes on hold
    while ended is None:
        stopping = halt.is_set()  # read before the poll: what came before it is drawn
        for msg in feed.poll():
            live.take(msg)
            if isinstance(msg, Stop) and ended is None:
                ended = f"stop at tick {msg.tick}: {msg.reason}"
                tokens.clear()
        if ended is None:
            for role, ident, alive in feed.tokens():
                if role == "world" and not alive and world_gone is None:
                    world_gone = Deadline(grace_s)
                elif role == "agent" and ident.isdigit() and int(ident) < cfg.run.robots:
                    tokens.append((Deadline(grace_s), int(ident), alive,
                                   max(live.latest_truth, 0)))
            over = world_gone is not None and world_gone.expired()
            while tokens and (over or stopping or tokens[0][0].expired()):
                _, robot, alive, tick = tokens.popleft()
                live.alive(robot, alive, tick)
            if over:
                ended = "the world is gone"
            elif stopping:
                ended = "observer stopped by a signal"
        if flush.expired():
            live.flush()
            flush = Deadline(FLUSH_PERIOD_S)
        if ended is None:
            halt.wait(POLL_S)  # pacing a poll of ring buffers: nothing waits on us
    last = Deadline(0.0 if halt.is_set() else DRAIN_AFTER_STOP_S)  # samples still in flight
    while True:
        for msg in feed.poll():
            live.take(msg)
        if last.expired():
            return ended
        halt.wait(POLL_S)


# ---------------------------------------------------------------------- command line


def build_parser() -> argparse.ArgumentParser:
    """The observer's flags: the standard Zenoh ones plus where the scene goes."""
    from rant.net.flags import add_common_args

    p = argparse.ArgumentParser(prog="python -m rant.analysis.live", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_args(p)
    sink = p.add_mutually_exclusive_group(required=True)
    sink.add_argument("--rrd", metavar="PATH", help="write the live recording to PATH")
    sink.add_argument("--spawn", action="store_true", help="open the native rerun viewer")
    sink.add_argument("--serve", action="store_true", help="serve a web viewer (rerun CLI)")
    p.add_argument("--viewer-port", type=int, default=9876,
                   help="native viewer's port (rerun's default; a viewer already there is "
                        "reused)")
    p.add_argument("--serve-host", default="127.0.0.1",
                   help="address the web viewer binds (0.0.0.0: every interface)")
    p.add_argument("--grpc-port", type=int, default=9091, help="web viewer's data port")
    p.add_argument("--web-port", type=int, default=9090, help="web viewer's page port")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: observe one run until it stops."""
    import zenoh

    from rant.net.flags import load_or_exit, overrides_from_args
    from rant.net.lifecycle import run_id

    parser = build_parser()
    args = parser.parse_args(argv)
    cfg = load_or_exit(args.config, [*overrides_from_args(args), *args.set], parser.prog)
    halt = threading.Event()  # SIGTERM / Ctrl-C: draw what has arrived, then leave

    def on_signal(signum: int, frame: object) -> None:
        halt.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    server = None
    # Session and subscriptions first, before rerun is imported: agents dial this listener
    # as they start, and the rings hold what arrives while the scene is being set up.
    with zenoh.open(_zenoh_config(cfg, args.listen, args.connect)) as session:
        feed = Feed(session, Keys(run_id(cfg)), cfg.run.robots)
        try:
            rec, server = open_stream(args, cfg)
            try:
                live = LiveScene(rec, cfg)
                live.finish(observe(cfg, feed, live, halt))
                rec.flush()
                print(f"observer: {live.latest_truth + 1} ticks drawn, "
                      f"{live.missed_truth} missed, {time.process_time():.2f} s CPU", flush=True)
            except RuntimeError as exc:  # the viewer went away (closed, killed): say so
                print(f"observer: rerun sink failed: {exc}", file=sys.stderr)
            finally:
                rec.disconnect()
                if server is not None:
                    server.terminate()
                    server.wait()
        finally:
            feed.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
