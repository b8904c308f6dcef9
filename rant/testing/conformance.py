"""Conformance checks of the contract (:mod:`rant.core.contract`), shipped as library code.

In the shape of PettingZoo's ``api_test``: each check takes a factory and a config, builds
instances, drives them through the contract with scripted inputs the way the process loops
do, and raises :class:`ContractError` naming the first breach. Checked: the members exist;
what comes out has the contract's types and shapes and is valid on the wire; the
protocol's rules hold (a disabled robot's wheels stop; replies go only to live robots;
the stop reason is fixed once set; a restored judge carries on exactly); and determinism:
twin instances built from the same config and seed and driven alike agree bit for bit at
every step. The scripted inputs draw from ``stream(seed, "testing", 0, purpose)``.

    check_sim(lambda c: WorldSim(c, c.run.seed), cfg)
    check_mind(lambda c, r: Brain(c, r, c.run.seed), cfg)
    check_judge(lambda c: Referee(c, c.run.seed), cfg)
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from rant.core import plain
from rant.core.config import Config, with_overrides
from rant.core.contract import Judge, Mind, MindOutput, SensorReading, Sim
from rant.core.messages import (
    IR_SENSORS,
    Block,
    Bullseye,
    Codec,
    EnvState,
    RadioDown,
    RadioUp,
    SampleRequest,
    SampleResponse,
    Sensors,
    StopAll,
    Telemetry,
    WheelCmd,
    encode,
)
from rant.core.plain import StateError
from rant.core.rng import stream
from rant.testing.doubles import EchoJudge, KinematicSim

SimFactory = Callable[[Config], Sim]
MindFactory = Callable[[Config, int], Mind]
JudgeFactory = Callable[[Config], Judge]

MODES = ("EXPLORE", "BLOB", "RECOVER", "UNSTUCK", "IDLE")  # Telemetry's modes
STOP_REASONS = ("", "all_hotspots")  # SupervisorDone's stop reasons
# A reading off by this many standard deviations of its configured noise is not noise: the
# sensor reports another quantity or convention (e.g. pymunk's angle for the heading).
_NOISE_BOUND_SIGMAS = 10.0


class ContractError(AssertionError):
    """An implementation breaks the contract; the message says where and how."""


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise ContractError(what)


def _members(obj: object, protocol: type, name: str) -> None:
    """Every member ``protocol`` declares (methods, properties, attributes) is on ``obj``."""
    declared = set(getattr(protocol, "__annotations__", {}))
    declared |= {k for k in vars(protocol) if not k.startswith("_")}
    missing = sorted(m for m in declared if not hasattr(obj, m))
    _require(not missing, f"{name}: missing members {missing}")
    _require(isinstance(obj, protocol), f"{name}: not a {protocol.__name__}")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _finite_float(v: object) -> bool:
    return isinstance(v, float) and math.isfinite(v)


# ---------------------------------------------------------------------------------- Sim


def _reading_key(rd: SensorReading) -> tuple[object, ...]:
    """A reading as comparable bits."""
    gps = None if rd.gps is None else tuple(float(v).hex() for v in rd.gps)
    return (float(rd.enc_l).hex(), float(rd.enc_r).hex(), float(rd.compass).hex(), gps,
            np.asarray(rd.ir).tobytes())


def _check_reading(cfg: Config, rd: object, robot: int, tick: int,
                   pose: tuple[float, float, float], top: float) -> None:
    where = f"sense({tick})[{robot}]"
    s = cfg.world.sensors
    _require(isinstance(rd, SensorReading), f"{where}: not a SensorReading but {type(rd)}")
    assert isinstance(rd, SensorReading)
    for name in ("enc_l", "enc_r", "compass"):
        _require(_finite_float(getattr(rd, name)), f"{where}.{name}: not a finite float")
    dt = cfg.clock.period_s
    for name in ("enc_l", "enc_r"):
        v = getattr(rd, name)
        _require(abs(v) <= top * dt * (1 + 1e-9) + 1e-12,
                 f"{where}.{name} = {v} rad: more than the largest command ({top} rad/s) "
                 f"turns a wheel in one period")
    err = _wrap(rd.compass - pose[2])
    _require(abs(err) <= _NOISE_BOUND_SIGMAS * s.compass_sigma_rad,
             f"{where}.compass = {rd.compass} rad, true heading {pose[2]}: not the paper's "
             f"heading plus noise")
    if rd.gps is not None:
        _require(isinstance(rd.gps, tuple) and len(rd.gps) == 2
                 and all(_finite_float(v) for v in rd.gps),
                 f"{where}.gps: not None or a tuple of two finite floats")
        d = math.hypot(rd.gps[0] - pose[0], rd.gps[1] - pose[1])
        _require(d <= _NOISE_BOUND_SIGMAS * s.gps_sigma_m + 1e-9,
                 f"{where}.gps {rd.gps} is {d} m from the true position")
    ir = rd.ir
    _require(isinstance(ir, np.ndarray) and ir.shape == (IR_SENSORS,)
             and ir.dtype.kind == "f", f"{where}.ir: not a float array of shape (16,)")
    _require(bool(np.isfinite(ir).all()) and bool((ir >= 0).all())
             and bool((ir <= s.ir_max_value).all()),
             f"{where}.ir: outside [0, {s.ir_max_value}]")


def _check_pose(cfg: Config, pose: object, robot: int, tick: int) -> None:
    where = f"true_pose({robot}) at tick {tick}"
    _require(isinstance(pose, tuple) and len(pose) == 3
             and all(_finite_float(v) for v in pose), f"{where}: not 3 finite floats")
    assert isinstance(pose, tuple)
    half = cfg.world.arena.half_size_m
    _require(abs(pose[0]) <= half and abs(pose[1]) <= half, f"{where}: outside the arena")
    _require(-math.pi <= pose[2] < math.pi, f"{where}: theta {pose[2]} not in [-pi, pi)")


def _check_obstacles(cfg: Config, obstacles: object) -> None:
    _require(isinstance(obstacles, Sequence), "obstacles: not a sequence")
    assert isinstance(obstacles, Sequence)
    half = cfg.world.arena.half_size_m
    for k, o in enumerate(obstacles):
        _require(isinstance(o, tuple) and len(o) == 4 and isinstance(o[0], str)
                 and all(_finite_float(v) for v in o[1:]),
                 f"obstacles[{k}]: not (kind, x, y, radius)")
        _require(o[3] > 0 and abs(o[1]) <= half and abs(o[2]) <= half,
                 f"obstacles[{k}]: radius not positive or centre outside the arena")


def _run_sim(sim: Sim, cfg: Config, ticks: int, check: bool) -> list[object]:
    """Drive ``sim`` the way the world loop does with commands scripted from ``cfg``'s
    seed; per tick, its readings and true poses as bits (checked if ``check``)."""
    n = cfg.run.robots
    rb = cfg.world.robot
    top = rb.max_speed_mps / rb.wheel_radius_m  # rad/s, the weather-free top speed
    script = stream(cfg.run.seed, "testing", 0, "sim_script")
    every = max(1, round(1.0 / cfg.clock.period_s))  # new commands each simulated second
    victim = n - 1
    off, on = ticks // 3, 2 * ticks // 3
    biggest = np.zeros(n)  # largest |command| each robot was given
    records: list[object] = []
    moved_after_enable = False
    for t in range(ticks):
        readings = sim.sense(t)
        poses = [sim.true_pose(r) for r in range(n)]
        if check:
            _require(isinstance(readings, Sequence) and len(readings) == n,
                     f"sense({t}): not a sequence of {n} readings")
            for r in range(n):
                _check_pose(cfg, poses[r], r, t)
                _check_reading(cfg, readings[r], r, t, poses[r], float(biggest[r]))
            if off < t <= on:
                rd = readings[victim]
                _require(rd.enc_l == 0.0 and rd.enc_r == 0.0,
                         f"tick {t}: robot {victim}, disabled at tick {off}, still turns "
                         f"its wheels ({rd.enc_l}, {rd.enc_r})")
            if t > on and readings[victim].enc_l != 0.0:
                moved_after_enable = True
        records.append(([_reading_key(rd) for rd in readings],
                        [tuple(float(v).hex() for v in p) for p in poses]))
        if t % every == 0 or t == on:
            cmds = script.uniform(-1.2 * top, 1.2 * top, size=(n, 2))
            if t == on:
                cmds[victim] = (0.5 * top, 0.5 * top)
            for r in range(n):
                if not (off <= t < on and r == victim):  # a disabled robot ignores them
                    biggest[r] = max(biggest[r], float(np.abs(cmds[r]).max()))
                sim.set_wheels(r, float(cmds[r, 0]), float(cmds[r, 1]))
        if t == off:
            sim.disable(victim)
        if t == on:
            sim.enable(victim)
            sim.set_wheels(victim, 0.5 * top, 0.5 * top)
        sim.step()
    if check and ticks > on + every:
        _require(moved_after_enable, f"robot {victim} enabled at tick {on}: its wheels never "
                 f"turned again although commanded")
    return records


def check_sim(factory: SimFactory, cfg: Config, ticks: int = 120,
              seed_matters: bool = True) -> None:
    """Drive twin sims alike (commands, a robot disabled and enabled again); check every
    reading and pose, the obstacles, bit-equal twins, and (``seed_matters``) that another
    seed gives other readings. Raises ContractError."""
    a, b = factory(cfg), factory(cfg)
    _members(a, Sim, type(a).__name__)
    _check_obstacles(cfg, a.obstacles)
    _require(list(a.obstacles) == list(b.obstacles), "twin sims have different obstacles")
    ra = _run_sim(a, cfg, ticks, check=True)
    rb = _run_sim(b, cfg, ticks, check=False)
    for t, (x, y) in enumerate(zip(ra, rb, strict=True)):
        _require(x == y, f"tick {t}: twin sims (same config and seed) differ")
    if seed_matters:
        # Another seed for the sim, the same script (it follows cfg's seed).
        c = factory(with_overrides(cfg, [f"run.seed={cfg.run.seed + 1}"]))
        _require(_run_sim(c, cfg, ticks, check=False) != ra,
                 "another seed gives the same readings: the sim ignores its seed")


# --------------------------------------------------------------------------------- Mind


def _env(cfg: Config) -> EnvState:
    w = cfg.active_weather
    return EnvState(weather=cfg.run.weather, speed_factor=w.speed_factor,  # type: ignore[arg-type]
                    slip_sigma=w.slip_sigma, motion_noise_factor=w.motion_noise_factor,
                    sample_period_s=w.sample_period_s, gradient_gain=w.gradient_gain,
                    radio_loss=w.radio_loss)


def _check_output(out: object, robot: int, tick: int, codec: Codec,
                  last_seq: list[int]) -> None:
    where = f"robot {robot} step at tick {tick}"
    _require(isinstance(out, MindOutput), f"{where}: returned {type(out)}, not MindOutput")
    assert isinstance(out, MindOutput)
    _require(_finite_float(out.left) and _finite_float(out.right),
             f"{where}: wheel speeds not finite floats")
    cmd = WheelCmd(tick=tick, robot=robot, left=out.left, right=out.right,
                   n_up=len(out.radio_out))
    _require(codec.decode(WheelCmd, encode(cmd), robot) is not None,
             f"{where}: wheel speeds ({out.left}, {out.right}) refused on the wire")
    _require(out.mode in MODES, f"{where}: mode {out.mode!r} not one of {MODES}")
    _require(isinstance(out.radio_out, list), f"{where}: radio_out not a list")
    for m in out.radio_out:
        _require(isinstance(m, (SampleRequest, Bullseye, Telemetry)),
                 f"{where}: {type(m).__name__} is not a radio-up message")
        _require(m.robot == robot and m.tick == tick,
                 f"{where}: {type(m).__name__} stamped robot {m.robot}, tick {m.tick}")
        _require(codec.decode(RadioUp, encode(m), robot) is not None,
                 f"{where}: {m} refused on the wire")
        _require(m.seq > last_seq[0], f"{where}: seq {m.seq} after {last_seq[0]}")
        last_seq[0] = m.seq


def check_mind(factory: MindFactory, cfg: Config, ticks: int = 120, robot: int = 0) -> None:
    """Close the loop of robot ``robot``'s mind over a kinematic world and an echo judge
    (plus a BLOCK), weather unknown for the first ticks; check every output, that twin
    minds given the same inputs answer bit-equal, and that ``save`` writes only under its
    folder. Raises ContractError."""
    n = cfg.run.robots
    a, b = factory(cfg, robot), factory(cfg, robot)
    _members(a, Mind, type(a).__name__)
    world = KinematicSim(cfg)
    judge = EchoJudge(cfg)
    codec = Codec(n)
    env = _env(cfg)
    last_seq = [-1]
    down: list[RadioDown] = []
    for t in range(ticks):
        rd = world.sense(t)[robot]
        sensors = Sensors(tick=t, robot=robot, enc_l=rd.enc_l, enc_r=rd.enc_r,
                          compass=rd.compass, ir=rd.ir.tolist(), n_down=len(down),
                          gps=None if rd.gps is None else list(rd.gps))
        weather = env if t >= 3 else None
        out_a = a.step(sensors, list(down), weather)
        out_b = b.step(sensors, list(down), weather)
        _check_output(out_a, robot, t, codec, last_seq)
        _require(isinstance(out_b, MindOutput) and (out_a.left, out_a.right, out_a.mode)
                 == (out_b.left, out_b.right, out_b.mode)
                 and [encode(m) for m in out_a.radio_out] == [encode(m) for m in
                                                              out_b.radio_out],
                 f"tick {t}: twin minds (same config and seed, same inputs) differ")
        down = judge.handle(t, list(out_a.radio_out), list(range(n)))
        judge.end_tick(t)
        if t == ticks // 2:  # a hotspot confirmed where the robot is
            x, y, _ = world.true_pose(robot)
            down.append(Block(robot=robot, tick=t, x=x, y=y, r=cfg.supervisor.block_radius_m))
        world.set_wheels(robot, out_a.left, out_a.right)
        world.step()
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(tmp) / f"agent_{robot}"
        a.save(out_dir)
        stray = [p.name for p in Path(tmp).iterdir() if p != out_dir]
        _require(not stray, f"save wrote outside its folder: {stray}")


# -------------------------------------------------------------------------------- Judge


def _judge_script(cfg: Config, ticks: int) -> list[tuple[list[RadioUp], list[int]]]:
    """Per tick: radio-up messages in canonical order and the live set (one robot dies)."""
    n = cfg.run.robots
    rng = stream(cfg.run.seed, "testing", 0, "judge_script")
    lim = cfg.world.arena.half_size_m - 0.01
    seq = [0] * n
    dead = n - 1 if n > 1 else None
    died = ticks // 2
    out = []
    for t in range(ticks):
        live = [r for r in range(n) if not (r == dead and t >= died)]
        msgs: list[RadioUp] = []
        # The robot that dies still sent in its last tick: its messages are in, it is not live.
        for r in [r for r in range(n) if r in live or (r == dead and t == died)]:
            for _ in range(int(rng.integers(0, 3))):
                x, y = rng.uniform(-lim, lim, size=2).tolist()
                msgs.append(SampleRequest(robot=r, tick=t, seq=seq[r], x=x, y=y))
                seq[r] += 1
            if rng.random() < 0.3:
                x, y = rng.uniform(-lim, lim, size=2).tolist()
                msgs.append(Bullseye(robot=r, tick=t, seq=seq[r], x=x, y=y))
                seq[r] += 1
            if t % 5 == 0:
                x, y, th = rng.uniform(-lim, lim, size=3).tolist()
                k = int(rng.integers(0, 4))
                pts = rng.uniform(-lim, lim, size=2 * k).tolist()
                msgs.append(Telemetry(robot=r, tick=t, seq=seq[r], x=x, y=y, theta=th,
                                      mode=MODES[t % len(MODES)],  # type: ignore[arg-type]
                                      neff=float(k), particles=pts))
                seq[r] += 1
        out.append((msgs, live))
    return out


def _check_replies(replies: object, msgs: list[RadioUp], live: list[int], tick: int,
                   codec: Codec) -> None:
    where = f"handle({tick})"
    _require(isinstance(replies, list), f"{where}: replies not a list")
    assert isinstance(replies, list)
    requests = {(m.robot, m.seq): m for m in msgs if isinstance(m, SampleRequest)}
    answered: set[tuple[int, int]] = set()
    for rep in replies:
        _require(isinstance(rep, (SampleResponse, Block, StopAll)),
                 f"{where}: {type(rep).__name__} is not a radio-down message")
        _require(rep.robot in live, f"{where}: reply to robot {rep.robot}, not live")
        _require(rep.tick == tick, f"{where}: reply stamped tick {rep.tick}")
        _require(codec.decode(RadioDown, encode(rep), rep.robot) is not None,
                 f"{where}: {rep} refused on the wire")
        if isinstance(rep, SampleResponse):
            req = requests.get((rep.robot, rep.seq))
            _require(req is not None, f"{where}: response to no request ({rep.robot}, "
                     f"{rep.seq})")
            assert req is not None
            _require((rep.x, rep.y) == (req.x, req.y), f"{where}: response does not echo "
                     f"the request's pose")
            _require((rep.robot, rep.seq) not in answered, f"{where}: request answered twice")
            answered.add((rep.robot, rep.seq))
    missing = [k for k in requests if k[0] in live and k not in answered]
    _require(not missing, f"{where}: live robots' requests not answered: {missing}")


def _judge_tick(judge: Judge, t: int, msgs: list[RadioUp], live: list[int]) -> bytes:
    replies = judge.handle(t, list(msgs), list(live))
    judge.end_tick(t)
    return b"".join(encode(r) for r in replies) + repr(
        (judge.stop_reason, judge.hotspots_found)).encode()


def check_judge(factory: JudgeFactory, cfg: Config, ticks: int = 60) -> None:
    """Drive twin judges with scripted requests, claims and telemetry (one robot dying);
    check every reply and the stop/hotspot rules, bit-equal twins, that a judge restored
    from ``state()`` stored as a file continues exactly as one never checkpointed, that a
    malformed state is refused with StateError, and ``save``. Raises ContractError."""
    n = cfg.run.robots
    script = _judge_script(cfg, ticks)
    a, b = factory(cfg), factory(cfg)
    _members(a, Judge, type(a).__name__)
    codec = Codec(n)
    cut = ticks // 3
    stop, found = "", 0
    restored: Judge | None = None
    for t, (msgs, live) in enumerate(script):
        if t == cut:
            state = a.state()
            try:
                data = plain.dumps(state)
            except StateError as exc:
                raise ContractError(f"state() is not plain data: {exc}") from None
            restored = factory(cfg)
            restored.restore(plain.loads(data))
        replies = a.handle(t, list(msgs), list(live))
        a.end_tick(t)
        _check_replies(replies, msgs, live, t, codec)
        _require(isinstance(a.stop_reason, str) and a.stop_reason in STOP_REASONS,
                 f"tick {t}: stop_reason {a.stop_reason!r} not one of {STOP_REASONS}")
        _require(not stop or a.stop_reason == stop, f"tick {t}: stop_reason changed once set")
        stop = a.stop_reason
        h = a.hotspots_found
        _require(type(h) is int and h >= found, f"tick {t}: hotspots_found {h} after {found}")
        found = h
        maps, n = a.maps_state(), cfg.supervisor.grid_cells
        _require(set(maps) == {"P", "V", "B", "C"} and all(
                 np.shape(v) == (n, n) for v in maps.values()),
                 f"tick {t}: maps_state() must give P, V, B, C of shape ({n}, {n})")
        mine = b"".join(encode(r) for r in replies) + repr((stop, found)).encode()
        _require(_judge_tick(b, t, msgs, live) == mine,
                 f"tick {t}: twin judges (same config and seed, same messages) differ")
        if restored is not None:
            _require(_judge_tick(restored, t, msgs, live) == mine,
                     f"tick {t}: the judge restored at tick {cut} differs from one never "
                     f"checkpointed")
    if restored is not None:
        _require(plain.equal(restored.state(), b.state()),
                 "after the run, the restored judge's state differs from its twin's")
    good = a.state()
    for name, bad in (("{}", {}), ("a state with an unknown key", {**good, "bogus": 1}),
                      ("a state missing a key", dict(list(good.items())[1:]))):
        try:
            factory(cfg).restore(bad)
        except StateError:
            continue
        except Exception as exc:  # the contract asks StateError, nothing else
            raise ContractError(f"restore({name}) raised {type(exc).__name__}, not "
                                f"StateError: {exc}") from None
        raise ContractError(f"restore({name}) accepted it")
    with tempfile.TemporaryDirectory() as tmp:
        a.save(Path(tmp))
