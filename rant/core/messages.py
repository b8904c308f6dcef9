"""Every message RANT puts on the wire, as typed msgspec Structs encoded as msgpack maps.

The wire is plain msgpack: each payload is a map with a ``type`` tag (the paper's names
for paper messages) and named fields, so any msgpack reader can decode it. Decoding here
validates type, ranges and finiteness (msgspec constraints reject NaN and inf), and
:class:`Codec` adds the run-level checks (robot id known, sender matches its key).
Nothing that fails validation leaves :meth:`Codec.decode`: it returns ``None``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, ClassVar, Literal

import msgspec
import numpy as np
from msgspec import Meta

from rant.core import bundle

# Bounds are generous sanity limits, not physics: they keep hostile numbers out.
Coord = Annotated[float, Meta(ge=-100.0, le=100.0)]  # m, world frame
Angle = Annotated[float, Meta(ge=-1000.0, le=1000.0)]  # rad, any winding
Speed = Annotated[float, Meta(ge=-1000.0, le=1000.0)]  # rad/s or m/s
Value = Annotated[float, Meta(ge=-1e6, le=1e6)]  # richness, gradients, pheromone
Unit = Annotated[float, Meta(ge=0.0, le=1.0)]  # probability or fraction
Tick = Annotated[int, Meta(ge=0, le=2**40)]
RobotId = Annotated[int, Meta(ge=0, le=100_000)]
Count = Annotated[int, Meta(ge=0, le=1_000_000)]
Text = Annotated[str, Meta(max_length=64)]
Reading = Annotated[float, Meta(ge=0.0, le=1e5)]  # IR counts
# rant.core.config.config_digest: 16 lowercase hex; "" only from a process that sends none
Digest = Annotated[str, Meta(max_length=16, pattern="^[0-9a-f]*$")]

IR_SENSORS = 16
Mode = Literal["EXPLORE", "BLOB", "RECOVER", "UNSTUCK", "IDLE"]  # a robot's FSM mode


class _Msg(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="type"):
    """Base of every message: frozen, strict, tagged.

    Subclasses inherit ``frozen`` at run time but say ``frozen=True`` again for the type
    checker: PEP 681's dataclass_transform does not pass it down (msgspec issue 657).
    """


# ------------------------------------------------------------------ body link (lossless)


class Sensors(_Msg, tag="SENSORS", frozen=True):
    """World -> its agent, once per tick: what the robot's own sensors read at ``tick``.

    ``n_down`` is how many radio-down messages the supervisor published to this robot in
    tick ``tick - 1``; the agent waits for exactly that many before acting on ``tick``.
    ``truth`` is set only in the ``truth`` localisation mode (an oracle, for upper bounds).
    """

    tick: Tick
    robot: RobotId
    enc_l: Angle  # rad of left wheel rotation since the previous tick
    enc_r: Angle  # rad of right wheel rotation since the previous tick
    compass: Angle  # rad, heading from +y towards +x, with noise
    ir: Annotated[list[Reading], Meta(min_length=IR_SENSORS, max_length=IR_SENSORS)]
    n_down: Count
    gps: Annotated[list[Coord], Meta(min_length=2, max_length=2)] | None = None
    truth: Annotated[list[Angle], Meta(min_length=3, max_length=3)] | None = None


class WheelCmd(_Msg, tag="WHEEL_CMD", frozen=True):
    """Agent -> world: wheel speeds (rad/s) for ``tick``; ends the agent's tick.

    It doubles as the agent's "done" for the clock: ``n_up`` is how many radio messages the
    agent published in ``tick``, so the supervisor, which gets it relayed in the world's
    TICK (:class:`TickCommands`), waits for exactly that many. One message instead of two
    halves the agent's per-tick clock traffic.
    """

    tick: Tick
    robot: RobotId
    left: Speed
    right: Speed
    n_up: Count = 0


# ---------------------------------------------------------------- clock (lossless)


class Hello(_Msg, tag="HELLO", frozen=True):
    """World or supervisor -> all, repeated until everyone is ready (join handshake)."""

    role: Literal["world", "supervisor"]
    robots: Count
    config: Digest = ""  # digest of the sender's shared config keys (the handshake's check)
    # The world's tick once its run is going (-1 before): a live agent has always stepped up
    # to it, so one that has not is out of the run and asks to rejoin (agent.process).
    tick: Annotated[int, Meta(ge=-1, le=2**40)] = -1
    # The sender's Zenoh session id (hex; "" if not told): a receiver linked to it directly
    # sees from its own links when it goes, where a liveliness DELETE can fail to come.
    zid: Annotated[str, Meta(max_length=32, pattern="^[0-9a-f]*$")] = ""


class Ready(_Msg, tag="READY", frozen=True):
    """Any process -> world/supervisor: my subscriptions are up and I have heard hellos."""

    role: Literal["agent", "supervisor"]
    id: RobotId
    # The lowest robot id of the agent's process when it hosts several robots (their body
    # link is bundled on host/<host>/...), -1 for a process of its own.
    host: Annotated[int, Meta(ge=-1, le=100_000)] = -1
    # Digest of the sender's shared config keys: the world admits only its own digest.
    config: Digest = ""


class RunConfig(_Msg, tag="RUN_CONFIG", frozen=True):
    """World -> a querying agent (``rant/<run>/config``): the run's resolved config."""

    run_id: Text
    toml: Annotated[str, Meta(max_length=1_000_000)]  # Config.to_toml() of the world
    config: Digest  # its digest, so the agent can check what it loaded


# ------------------------------------------------ an agent's outputs at the end (lossless)

Sha256 = Annotated[str, Meta(min_length=64, max_length=64, pattern="^[0-9a-f]*$")]
OUTPUT_CHUNK_MAX = 64 * 2**20  # bytes: the largest chunk a receiver decodes at all
OUTPUT_FILES_MAX = 1000  # files in one robot's outputs: a sanity bound


class OutputFile(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One file of a robot's outputs: its path under the run folder, size and SHA-256."""

    path: Annotated[str, Meta(min_length=1, max_length=256)]
    size: Annotated[int, Meta(ge=0, le=2**40)]
    sha256: Sha256


class OutputsOffer(_Msg, tag="OUTPUTS_OFFER", frozen=True):
    """Agent -> world (a query on ``outputs/<robot>``): the files it wrote at the end, and
    the bundle (``rant.net.outputs``) that carries them in ``chunks`` pieces."""

    robot: RobotId
    digest: Sha256  # SHA-256 of the whole bundle
    size: Annotated[int, Meta(ge=0, le=2**40)]
    chunks: Count
    files: Annotated[list[OutputFile], Meta(max_length=OUTPUT_FILES_MAX)]


class OutputsChunk(_Msg, tag="OUTPUTS_CHUNK", frozen=True):
    """Agent -> world (a query on ``outputs/<robot>``): piece ``index`` of the offered bundle."""

    robot: RobotId
    digest: Sha256
    index: Count
    data: Annotated[bytes, Meta(max_length=OUTPUT_CHUNK_MAX)]


class OutputsAnswer(_Msg, tag="OUTPUTS_ANSWER", frozen=True):
    """World -> the asking agent: ``present`` (already in the run folder, nothing to send),
    ``send`` (chunk ``next`` is wanted), ``stored`` (written into the run folder) or
    ``refused`` (``reason`` says why; the agent stops trying)."""

    robot: RobotId
    digest: Sha256
    status: Literal["present", "send", "stored", "refused"]
    next: Count = 0
    reason: Annotated[str, Meta(max_length=400)] = ""


OutputsQuery = OutputsOffer | OutputsChunk


class TickCommands(_Msg, tag="TICK", frozen=True):
    """World -> supervisor, once every live agent's command of ``tick`` is in: the tick's
    ``live`` robots and their commands, each the WHEEL_CMD bytes as the agent sent them.

    The world relays the agents' ends of tick (and so their ``n_up`` counts) as it relays
    the supervisor's ``n_down`` in SENSORS: each agent sends one WHEEL_CMD, to the world
    alone, and the supervisor gets one message a tick instead of one per robot and a TICK.
    """

    tick: Tick
    live: Annotated[list[RobotId], Meta(max_length=100_000)]
    cmds: Annotated[list[Annotated[bytes, Meta(max_length=4096)]], Meta(max_length=100_000)]


class Resync(_Msg, tag="RESYNC", frozen=True):
    """World -> a restarted supervisor: tick ``tick`` with its live set and the agents'
    commands of it received so far (each the WHEEL_CMD bytes as the agent sent them).

    The new supervisor may have subscribed after TICK(t) went out, or joined before every
    command was in, so the world, which holds them, repeats them on a key of its own:
    every key keeps one writer. Idempotent at the supervisor (first of each kept).
    """

    tick: Tick
    live: Annotated[list[RobotId], Meta(max_length=100_000)]
    cmds: Annotated[list[Annotated[bytes, Meta(max_length=4096)]], Meta(max_length=100_000)]


class SupervisorDone(_Msg, tag="SUPERVISOR_DONE", frozen=True):
    """Supervisor -> world: tick handled; ``n_down[k]`` radio messages went to robot k."""

    tick: Tick
    n_down: Annotated[list[Count], Meta(max_length=100_000)]
    stop: Literal["", "all_hotspots"] = ""
    hotspots: Count = 0


class Stop(_Msg, tag="STOP", frozen=True):
    """World -> all: the run ends after ``tick`` for ``reason``; write outputs and exit."""

    tick: Tick
    reason: Literal["all_hotspots", "time_limit", "interrupted"]


class Progress(_Msg, tag="PROGRESS", frozen=True):
    """World -> launcher, a few times a second: how far the run is."""

    tick: Tick
    total: Tick
    live: Count
    hotspots: Count


class Truth(_Msg, tag="TRUTH", frozen=True):
    """World -> evaluator/recorder: true poses of every robot at ``tick`` (never to agents).

    One message per tick for the whole team (NaN is not allowed, so a robot not in the run
    any more is left out of ``robots``).
    """

    tick: Tick
    robots: Annotated[list[RobotId], Meta(max_length=100_000)]
    x: Annotated[list[Coord], Meta(max_length=100_000)]
    y: Annotated[list[Coord], Meta(max_length=100_000)]
    theta: Annotated[list[Angle], Meta(max_length=100_000)]


# ------------------------------------------------------------------- radio (lossy)


class SampleRequest(_Msg, tag="SAMPLE_REQUEST", frozen=True):
    """Robot -> supervisor: sample the richness at my estimated pose (paper II-D)."""

    robot: RobotId
    tick: Tick
    seq: Count
    x: Coord
    y: Coord


class Bullseye(_Msg, tag="BULLSEYE", frozen=True):
    """Robot -> supervisor: I believe a hotspot centre is at (x, y)."""

    robot: RobotId
    tick: Tick
    seq: Count
    x: Coord
    y: Coord


class Telemetry(_Msg, tag="TELEMETRY", frozen=True):
    """Robot -> supervisor: pose estimate, FSM mode and a subsample of particles."""

    robot: RobotId
    tick: Tick
    seq: Count
    x: Coord
    y: Coord
    theta: Angle
    mode: Mode
    neff: Annotated[float, Meta(ge=0.0, le=1e6)] = 0.0
    particles: Annotated[list[Coord], Meta(max_length=2000)] = []


class SampleResponse(_Msg, tag="SAMPLE_RESPONSE", frozen=True):
    """Supervisor -> robot: noisy R and grad R at the request, plus pheromone cues."""

    robot: RobotId
    tick: Tick
    seq: Count  # seq of the request answered
    x: Coord
    y: Coord
    r: Value
    gx: Value
    gy: Value
    blocked: bool = False
    pheromone: Value = 0.0
    pgx: Value = 0.0
    pgy: Value = 0.0


class Block(_Msg, tag="BLOCK", frozen=True):
    """Supervisor -> robot: a confirmed hotspot disc of radius ``r`` is now forbidden."""

    robot: RobotId
    tick: Tick
    x: Coord
    y: Coord
    r: Annotated[float, Meta(gt=0.0, le=100.0)]


class StopAll(_Msg, tag="STOP_ALL", frozen=True):
    """Supervisor -> robot: the mission is over."""

    robot: RobotId
    tick: Tick
    reason: Text
    hotspots: Count


class EnvState(_Msg, tag="ENV", frozen=True):
    """Supervisor -> all: the weather in force and its parameters (paper II-C)."""

    weather: Literal["clear", "fog", "rain"]
    speed_factor: Annotated[float, Meta(gt=0.0, le=10.0)]
    slip_sigma: Annotated[float, Meta(ge=0.0, le=10.0)]
    motion_noise_factor: Annotated[float, Meta(gt=0.0, le=100.0)]
    sample_period_s: Annotated[float, Meta(gt=0.0, le=1000.0)]
    gradient_gain: Annotated[float, Meta(ge=0.0, le=100.0)]
    radio_loss: Unit


# ------------------------------------------------------------- observers (never lockstep)

MAP_CELLS_MAX = 1000  # cells per side: a sanity bound, the paper's grid is 50
MapBytes = Annotated[bytes, Meta(max_length=4 * MAP_CELLS_MAX * MAP_CELLS_MAX)]


class MapsSnapshot(_Msg, tag="MAPS", frozen=True):
    """Supervisor -> observers (live viewer), every snapshot period: the shared maps at ``tick``.

    Each map is a ``cells x cells`` grid as float32 little-endian bytes, row j = y, column
    i = x (the layout of ``maps.npz``): ``P`` pheromone, ``V`` visited (0/1), ``B`` blocked
    (0/1), ``C`` confirmed samples per cell, ``visits`` and ``covered`` (0/1) as in
    ``maps_timeline.npz``. :meth:`of` builds one from arrays, :meth:`arrays` gives them back.
    Decoding checks every length and that values are finite, non-negative and 0/1 for masks.
    Only observers subscribe: it never takes part in the lockstep clock.
    """

    MAPS: ClassVar[tuple[str, ...]] = ("P", "V", "B", "C", "visits", "covered")
    MASKS: ClassVar[tuple[str, ...]] = ("V", "B", "covered")

    tick: Tick
    sim_time_s: Annotated[float, Meta(ge=0.0, le=1e9)]
    cells: Annotated[int, Meta(ge=1, le=MAP_CELLS_MAX)]
    P: MapBytes
    V: MapBytes
    B: MapBytes
    C: MapBytes
    visits: MapBytes
    covered: MapBytes

    @classmethod
    def of(cls, tick: int, sim_time_s: float, maps: Mapping[str, np.ndarray]) -> MapsSnapshot:
        """A snapshot from square arrays named as :attr:`MAPS` (any numeric or bool dtype)."""
        grids = {k: np.asarray(maps[k]) for k in cls.MAPS}
        cells = grids["P"].shape[0]
        for name, g in grids.items():
            if g.shape != (cells, cells):
                raise ValueError(f"map {name} has shape {g.shape}, expected ({cells}, {cells})")
        data = {k: np.ascontiguousarray(g, dtype="<f4").tobytes() for k, g in grids.items()}
        return cls(tick=tick, sim_time_s=sim_time_s, cells=cells, **data)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every map as a (cells, cells) float32 array (read-only views of the payload)."""
        shape = (self.cells, self.cells)
        return {k: np.frombuffer(getattr(self, k), dtype="<f4").reshape(shape)
                for k in self.MAPS}

    def valid(self) -> bool:
        """Lengths match ``cells``; values finite and non-negative; masks only 0 or 1."""
        size = 4 * self.cells * self.cells
        if any(len(getattr(self, k)) != size for k in self.MAPS):
            return False
        for name, g in self.arrays().items():
            if not (np.isfinite(g).all() and (g >= 0).all()):
                return False
            if name in self.MASKS and not ((g == 0) | (g == 1)).all():
                return False
        return True


RadioUp = SampleRequest | Bullseye | Telemetry
RadioDown = SampleResponse | Block | StopAll
ClockMsg = Hello | Ready | TickCommands | SupervisorDone | Stop | Progress

_encoder = msgspec.msgpack.Encoder()


def _robot_only() -> frozenset[type]:
    """Message types whose run-level check is the robot id alone (:meth:`Codec._run_checks`
    has nothing else for them): decoded without its chain of isinstance tests."""
    special = (MapsSnapshot, Ready, SupervisorDone, TickCommands, Resync)
    todo, out = list(_Msg.__subclasses__()), set()
    while todo:
        tp = todo.pop()
        todo.extend(tp.__subclasses__())
        if "robot" in tp.__struct_fields__ and not issubclass(tp, special):
            out.add(tp)
    return frozenset(out)


_ROBOT_ONLY = _robot_only()
_WITH_LIVE = (TickCommands, Resync)  # messages naming the live robots; a tuple made once


def encode(msg: _Msg) -> bytes:
    """Encode any message as a msgpack map with its ``type`` tag."""
    return _encoder.encode(msg)


class Codec:
    """Validating decoder for one run: typed decode, then run-level checks.

    ``decode`` never raises on bad input: it returns ``None`` and bumps ``invalid``.
    """

    def __init__(self, robots: int) -> None:
        self.robots = robots
        self.invalid = 0
        self._decoders: dict[object, msgspec.msgpack.Decoder] = {}

    def _decoder(self, tp: object) -> msgspec.msgpack.Decoder:
        dec = self._decoders.get(tp)
        if dec is None:
            dec = msgspec.msgpack.Decoder(tp)
            self._decoders[tp] = dec
        return dec

    def unbundle(self, data: bytes) -> list[bytes]:
        """The payloads of a bundle (``rant.core.bundle``); none, counted invalid, if ill-formed.

        Each payload is then decoded and checked like one that came on its own key.
        """
        payloads = bundle.unpack(data)
        if payloads is None:
            self.invalid += 1
            return []
        return payloads

    def decode(self, tp: object, data: bytes, sender: int | None = None) -> object | None:
        """Decode ``data`` as ``tp`` (a Struct type or union); ``None`` if invalid.

        ``sender`` is the robot id taken from the key the payload arrived on; when given,
        a message claiming another robot id is refused (no forging other robots).
        """
        try:
            msg = self._decoder(tp).decode(data)
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError, TypeError,
                OverflowError, RecursionError):
            self.invalid += 1
            return None
        if type(msg) in _ROBOT_ONLY:  # the per-tick traffic: only the robot id to check
            robot = msg.robot
            if robot >= self.robots or (sender is not None and robot != sender):
                self.invalid += 1
                return None
            return msg
        if not self._run_checks(msg, sender):
            self.invalid += 1
            return None
        return msg

    def _run_checks(self, msg: object, sender: int | None) -> bool:
        if isinstance(msg, MapsSnapshot):
            return msg.valid()
        robot = getattr(msg, "robot", None)
        if robot is not None:
            if robot >= self.robots:
                return False
            if sender is not None and robot != sender:
                return False
        if isinstance(msg, Ready) and msg.role == "agent" and (
                msg.id >= self.robots or msg.host > msg.id):
            return False
        if isinstance(msg, SupervisorDone) and len(msg.n_down) != self.robots:
            return False
        return not (isinstance(msg, _WITH_LIVE) and any(r >= self.robots for r in msg.live))
