"""Run configuration: frozen dataclasses loaded from TOML, strictly checked.

Defaults live in exactly one place, ``rant/core/default.toml`` (each key with its unit and
reason). A preset shipped in the package (``rant/core/presets/NAME.toml``), a user file and
``section.key=value`` overrides are laid over it, in that order; an unknown or ill-typed key
raises :class:`ConfigError` naming the key and the file it came from.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import tomllib
import types
import typing
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import tomli_w

DEFAULT_SOURCE = "rant/core/default.toml"
# The config layout this rant reads (``schema_version`` in default.toml says when it
# changes). A file without the key is schema 1; a file with a higher one is refused.
CONFIG_SCHEMA_VERSION = 1


class ConfigError(ValueError):
    """A configuration file or override is wrong; the message says what and where."""


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class RunSection:
    seed: int
    robots: int
    duration_s: float
    weather: Literal["clear", "fog", "rain"]
    localisation: Literal["pf", "none", "odometry", "gps", "truth"]
    coordination: bool
    run_id: str
    out: str
    fallback_out: str
    agents_per_process: int
    deployment: Literal["processes", "one-process"]


@dataclass(frozen=True)
class ClockSection:
    mode: Literal["lockstep", "realtime"]
    period_s: float
    realtime_factor: float
    startup_timeout_s: float
    message_timeout_s: float
    hello_period_s: float
    rejoin_hello_period_s: float
    ready_repeat_s: float
    progress_period_s: float
    link_check_s: float
    poll_s: float
    world_poll_s: float
    launcher_poll_s: float
    progress_line_s: float
    one_process_idle_s: float
    config_query_s: float
    join_notice_s: float
    outputs_query_s: float
    outputs_poll_s: float
    live_stats_s: float


@dataclass(frozen=True)
class TransportSection:
    mode: Literal["peer", "client"]
    zenoh_config: str
    lease_ms: int
    keep_alives_per_lease: int
    connect_retry_first_ms: int
    connect_retry_max_ms: int
    connect_retry_factor: float
    outputs_chunk_bytes: int
    outputs_max_bytes: int


@dataclass(frozen=True)
class FaultsSection:
    stall_timeout_s: float
    checkpoint_period_s: float
    supervisor_restart_timeout_s: float
    supervisor_restarts: int
    reconnect_timeout_s: float
    stop_grace_s: float
    kill_grace_s: float
    stop_linger_s: float
    outputs_timeout_s: float


@dataclass(frozen=True)
class Weather:
    speed_factor: float
    slip_sigma: float
    motion_noise_factor: float
    sample_period_s: float
    gradient_gain: float
    radio_loss: float


@dataclass(frozen=True)
class WeatherTable:
    clear: Weather
    fog: Weather
    rain: Weather

    def get(self, name: str) -> Weather:
        """The parameters of weather ``name`` (clear, fog or rain)."""
        return typing.cast(Weather, getattr(self, name))


@dataclass(frozen=True)
class ArenaSection:
    half_size_m: float
    wall_thickness_m: float
    rocks: int
    trees: int
    rock_radius_m: tuple[float, float]
    tree_radius_m: tuple[float, float]
    obstacle_clearance_m: float
    layout_attempts: int
    spawn_center_m: tuple[float, float]
    spawn_radius_m: float
    spawn_spacing_m: float
    spawn_jitter_m: float
    spawn_heading_rad: float
    spawn_heading_jitter_rad: float
    terrain_cells: int
    terrain_roughness: float


@dataclass(frozen=True)
class RobotSection:
    length_m: float
    width_m: float
    wheel_radius_m: float
    track_m: float
    mass_kg: float
    max_speed_mps: float
    max_wheel_accel_radps2: float
    friction: float
    slip_mean_ratio: float
    slip_correlation_s: float
    slip_max_ratio: float


@dataclass(frozen=True)
class SensorSection:
    gps_sigma_m: float
    gps_period_s: float
    gps_dropout: float
    gps_outage_mean_s: float
    compass_sigma_rad: float
    ir_range_m: float
    ir_corner_range_m: float
    ir_max_value: float
    ir_noise_sigma: float
    ir_response_exponent: float
    ir_layout: tuple[tuple[float, float, float], ...]
    ir_corner: tuple[int, ...]


@dataclass(frozen=True)
class WorldSection:
    physics_substeps: int
    truth_period_ticks: int
    collision_slop_m: float
    contact_push_out: float
    arena: ArenaSection
    robot: RobotSection
    sensors: SensorSection


@dataclass(frozen=True)
class PFSection:
    particles: int
    alpha: float
    init_sigma_xy_m: float
    init_sigma_theta_rad: float
    motion_k_d: float
    motion_k_theta: float
    motion_floor_xy_m: float
    motion_floor_theta_rad: float
    gps_sigma_m: float
    heading_sigma_rad: float
    motion_k_theta_per_m: float
    reinit_gate_sigma: float


@dataclass(frozen=True)
class FSMSection:
    base_fwd_mps: float
    osc_period_s: float
    osc_sigma_radps: float
    blob_enter_val: float
    blob_exit_val: float
    blob_exit_count: int
    recover_speed_mps: float
    recover_min_dist_m: float
    recover_timeout_s: float
    stuck_pos_eps_m: float
    stuck_time_s: float
    max_turn_radps: float
    steer_saturation_rad: float
    ir_front_threshold: float
    ir_hard_stop: float
    ir_turn_gain_radps: float
    ir_corner_threshold: float
    ir_corner_boost: float
    ir_side_threshold: float
    ir_side_gain_radps: float
    ir_front_arc_rad: float
    ir_side_arc_rad: float
    wall_margin_m: float
    wall_gain_radps: float
    band_inner_m: float
    band_outer_m: float
    band_width_m: float
    band_gain_radps: float
    repel_margin_m: float
    repel_gain_radps: float
    forbid_radius_m: float
    forbid_when_uncoordinated: bool
    pheromone_gain_radps: float
    pheromone_grad_scale: float
    blob_speed_mps: float
    blob_heading_gain_radps: float
    blob_edge_boost: float
    blob_reach_m: float
    blob_grad_eps: float
    blob_min_speed_frac: float
    blob_timeout_s: float
    bullseye_min_val: float
    bullseye_patience: int
    bullseye_improve_eps: float
    survey_start_val: float
    survey_radius_m: float
    survey_pitch_m: float
    survey_speed_mps: float
    survey_lookahead_m: float
    survey_timeout_s: float
    unstuck_reverse_s: float
    unstuck_reverse_mps: float
    unstuck_turn_s: float
    unstuck_turn_radps: float
    unstuck_forward_mps: float


@dataclass(frozen=True)
class AgentSection:
    telemetry_period_s: float
    telemetry_particles: int
    response_timeout_s: float
    belief_cells: int
    belief_cell_m: float
    pf: PFSection
    fsm: FSMSection


@dataclass(frozen=True)
class SupervisorSection:
    snapshot_period_s: float
    grid_cells: int
    field_seed: int
    blob_count: int
    blob_sigma_cells: float
    blob_centers_m: tuple[tuple[float, float], ...]
    blob_min_separation_m: float
    blob_spawn_clearance_m: float
    blob_wall_margin_m: float
    field_noise_sigma: float
    blob_threshold: float
    sample_noise_sigma: float
    gradient_noise_sigma: float
    evaporation: float
    evaporation_step_s: float
    block_radius_m: float
    bullseye_radius_m: float
    hotspots_to_stop: int

    def __post_init__(self) -> None:
        """Range checks of the supervisor keys (the type checks are done by the loader)."""
        bad = []
        if self.grid_cells < 3:
            bad.append(("grid_cells", "must be at least 3"))
        if self.field_seed < -1:
            bad.append(("field_seed", "must be -1 (use the run seed) or a seed >= 0"))
        if self.blob_count < 1:
            bad.append(("blob_count", "must be at least 1"))
        if not 0.0 < self.blob_threshold < 1.0:
            bad.append(("blob_threshold", "must be in (0, 1)"))
        for key in ("blob_sigma_cells", "block_radius_m", "bullseye_radius_m"):
            if getattr(self, key) <= 0:
                bad.append((key, "must be positive"))
        for key in ("blob_min_separation_m", "blob_spawn_clearance_m", "blob_wall_margin_m",
                    "field_noise_sigma", "sample_noise_sigma", "gradient_noise_sigma"):
            if getattr(self, key) < 0:
                bad.append((key, "must not be negative"))
        if self.hotspots_to_stop < 1:
            bad.append(("hotspots_to_stop", "must be at least 1"))
        if bad:
            key, msg = bad[0]
            raise ConfigError(f"'supervisor.{key}' {msg}")


@dataclass(frozen=True)
class ExperimentsSection:
    """Statistics of experiment reports (not read by a run)."""

    alpha: float
    normality_alpha: float
    noninferiority_margin: float

    def __post_init__(self) -> None:
        """Range checks: levels in (0, 1), the margin in [0, 1)."""
        for key in ("alpha", "normality_alpha"):
            if not 0.0 < getattr(self, key) < 1.0:
                raise ConfigError(f"'experiments.{key}' must be in (0, 1)")
        if not 0.0 <= self.noninferiority_margin < 1.0:
            raise ConfigError("'experiments.noninferiority_margin' must be in [0, 1)")


@dataclass(frozen=True)
class Config:
    schema_version: int
    run: RunSection
    clock: ClockSection
    transport: TransportSection
    faults: FaultsSection
    weather: WeatherTable
    world: WorldSection
    agent: AgentSection
    supervisor: SupervisorSection
    experiments: ExperimentsSection

    @property
    def active_weather(self) -> Weather:
        """Weather parameters of the run's selected weather."""
        return self.weather.get(self.run.weather)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (tuples as lists), the shape of the TOML file."""
        return _to_plain(dataclasses.asdict(self))

    def to_toml(self) -> str:
        """The resolved configuration as TOML text, loadable with :func:`load_config`."""
        return tomli_w.dumps(self.to_dict())


# ----------------------------------------------------------------------------- loading

_RUN_ID_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def _to_plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_to_plain(v) for v in obj]
    return obj


def _merge(base: dict[str, Any], over: dict[str, Any], source: str, prefix: str,
           origin: dict[str, str]) -> None:
    """Lay ``over`` onto ``base`` in place; keys must already exist in ``base``."""
    for key, value in over.items():
        dotted = f"{prefix}{key}"
        if key not in base:
            known = ", ".join(sorted(base))
            raise ConfigError(f"{source}: unknown key '{dotted}' (known here: {known})")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: '{dotted}' must be a table, got {value!r}")
            _merge(base[key], value, source, dotted + ".", origin)
        else:
            base[key] = value
            origin[dotted] = source


def _convert(tp: Any, value: Any, key: str, origins: dict[str, str]) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert it (lists to tuples)."""
    origin = get_origin(tp)
    source = origins.get(key.split("[")[0], DEFAULT_SOURCE)
    where = f"{source}: '{key}'"
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where} must be a table")
        return _build(typing.cast(type, tp), value, key + ".", origins)
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"{where} must be one of {list(choices)}, got {value!r}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be an array, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]", origins) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where} must have {len(args)} elements, got {len(value)}")
        return tuple(_convert(a, v, f"{key}[{i}]", origins)
                     for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where} must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    if isinstance(tp, types.UnionType):  # pragma: no cover - not used by the schema
        raise ConfigError(f"{where}: unions are not supported")
    raise ConfigError(f"{where}: unsupported type {tp!r}")


def _build(cls: type, data: dict[str, Any], prefix: str, origins: dict[str, str]) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    names = {f.name for f in dataclasses.fields(cls)}
    source = origins.get("", DEFAULT_SOURCE)
    for extra in sorted(set(data) - names):
        raise ConfigError(f"{source}: unknown key '{prefix}{extra}'")
    for f in dataclasses.fields(cls):
        if f.name not in data:
            raise ConfigError(f"{source}: missing key '{prefix}{f.name}'")
        kwargs[f.name] = _convert(hints[f.name], data[f.name], prefix + f.name, origins)
    return cls(**kwargs)


# Read once, when this module (and so its dataclasses) is imported: a long-lived process (an
# experiment runner evaluating run after run) keeps defaults that match the classes it
# loaded, even when the checkout's default.toml gains a key while it runs.
_DEFAULT_TEXT = resources.files("rant.core").joinpath("default.toml").read_text(encoding="utf-8")


def default_dict() -> dict[str, Any]:
    """The shipped defaults (as this process imported them) as a fresh nested dict."""
    return tomllib.loads(_DEFAULT_TEXT)


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``section.key=value`` (value in TOML syntax, bare words taken as strings)."""
    if "=" not in text:
        raise ConfigError(f"override '{text}': expected section.key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"override '{text}': empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def override(key: str, value: Any) -> str:
    """``section.key=value`` with ``value`` written as TOML, so any path or text survives."""
    return f"{key}={tomli_w.dumps({'v': value}).split('=', 1)[1].strip()}"


def _nest(path: list[str], value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {path[-1]: value}
    for part in reversed(path[:-1]):
        out = {part: out}
    return out


PRESET_SOURCE = "preset '{name}' (rant/core/presets/{name}.toml)"


def available_presets() -> list[str]:
    """Names of the presets shipped in ``rant/core/presets/`` (``--preset NAME``)."""
    folder = resources.files("rant.core").joinpath("presets")
    if not folder.is_dir():
        return []
    return sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".toml"))


def preset_dict(name: str) -> dict[str, Any]:
    """The preset ``name`` as a nested dict; :class:`ConfigError` listing the known ones."""
    known = available_presets()
    if name not in known:
        raise ConfigError(f"unknown preset '{name}' (available: {', '.join(known) or 'none'})")
    text = resources.files("rant.core").joinpath("presets", f"{name}.toml").read_text(
        encoding="utf-8")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # pragma: no cover - shipped files are tested
        raise ConfigError(f"{PRESET_SOURCE.format(name=name)}: not valid TOML: {exc}") from exc


def check_schema(layer: dict[str, Any], source: str) -> None:
    """Refuse ``layer`` (one file or override, as parsed) if it names a newer config schema.

    Checked before the layer is merged: a newer file's renamed or new keys would otherwise
    be reported one by one as unknown, hiding the one thing to mend.
    """
    version = layer.get("schema_version")
    if isinstance(version, int) and not isinstance(version, bool) and (
            version > CONFIG_SCHEMA_VERSION):
        raise ConfigError(
            f"{source}: written for config schema_version {version}, but this rant reads "
            f"schema_version {CONFIG_SCHEMA_VERSION} and older; run it with the newer rant "
            "that wrote it, or rewrite it for this one (keys and units: "
            f"{DEFAULT_SOURCE}) and set schema_version = {CONFIG_SCHEMA_VERSION}")


def load_config(path: str | Path | None = None, overrides: typing.Sequence[str] = (),
                preset: str | None = None) -> Config:
    """Defaults < ``preset`` (shipped TOML) < the file at ``path`` < ``section.key=value``."""
    data = default_dict()
    origin: dict[str, str] = {}
    if preset:
        _merge(data, preset_dict(preset), PRESET_SOURCE.format(name=preset), "", origin)
    if path:
        p = Path(path)
        try:
            user = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise ConfigError(f"config file {p} does not exist") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
        check_schema(user, str(p))
        _merge(data, user, str(p), "", origin)
    for text in overrides:
        keys, value = parse_override(text)
        check_schema(_nest(keys, value), f"override '{text}'")
        _merge(data, _nest(keys, value), f"override '{text}'", "", origin)
    cfg = _build(Config, data, "", origin)
    _check(cfg, origin)
    return typing.cast(Config, cfg)


def _check(cfg: Config, origin: dict[str, str]) -> None:
    """Range checks that the type system cannot express."""

    def fail(key: str, msg: str) -> None:
        raise ConfigError(f"{origin.get(key, DEFAULT_SOURCE)}: '{key}' {msg}")

    if not 1 <= cfg.schema_version <= CONFIG_SCHEMA_VERSION:
        fail("schema_version", f"must be between 1 and {CONFIG_SCHEMA_VERSION} (the config "
             f"layouts this rant reads), got {cfg.schema_version}")
    if not 1 <= cfg.run.robots <= 500:
        fail("run.robots", f"must be between 1 and 500, got {cfg.run.robots}")
    if cfg.run.agents_per_process < 1:
        fail("run.agents_per_process", "must be at least 1")
    if cfg.run.duration_s <= 0:
        fail("run.duration_s", "must be positive")
    if cfg.run.seed < 0:
        fail("run.seed", "must be a non-negative integer")
    if cfg.run.run_id and not _RUN_ID_RE.match(cfg.run.run_id):
        fail("run.run_id", "may hold only letters, digits, '_', '-', '.' (1-64 characters)")
    if cfg.faults.stall_timeout_s <= 0:
        fail("faults.stall_timeout_s", "must be positive")
    if cfg.faults.checkpoint_period_s <= 0:
        fail("faults.checkpoint_period_s", "must be positive")
    if cfg.faults.supervisor_restarts < 0:
        fail("faults.supervisor_restarts", "must be 0 or more")
    if cfg.clock.period_s <= 0:
        fail("clock.period_s", "must be positive")
    if cfg.clock.realtime_factor <= 0:
        fail("clock.realtime_factor", "must be positive")
    for key in ("rejoin_hello_period_s", "ready_repeat_s", "progress_period_s", "link_check_s",
                "poll_s", "world_poll_s", "launcher_poll_s", "progress_line_s",
                "config_query_s", "join_notice_s", "outputs_query_s", "outputs_poll_s"):
        if getattr(cfg.clock, key) <= 0:
            fail(f"clock.{key}", "must be positive")
    if cfg.clock.live_stats_s < 0:
        fail("clock.live_stats_s", "must not be negative (0 turns live statistics off)")
    for key in ("stop_grace_s", "kill_grace_s", "stop_linger_s", "outputs_timeout_s"):
        if getattr(cfg.faults, key) < 0:
            fail(f"faults.{key}", "must not be negative")
    t = cfg.transport
    for key in ("lease_ms", "keep_alives_per_lease", "connect_retry_first_ms",
                "outputs_chunk_bytes", "outputs_max_bytes"):
        if getattr(t, key) < 1:
            fail(f"transport.{key}", "must be at least 1")
    if t.connect_retry_max_ms < t.connect_retry_first_ms:
        fail("transport.connect_retry_max_ms", "must be at least connect_retry_first_ms")
    if t.outputs_chunk_bytes > 64 * 2**20:  # rant.core.messages.OUTPUT_CHUNK_MAX
        fail("transport.outputs_chunk_bytes", "must be at most 67108864 (64 MiB)")
    if t.connect_retry_factor < 1.0:
        fail("transport.connect_retry_factor", "must be at least 1")
    for name in ("clear", "fog", "rain"):
        w = cfg.weather.get(name)
        if not 0.0 <= w.radio_loss < 1.0:
            fail(f"weather.{name}.radio_loss", "must be in [0, 1)")
        if w.sample_period_s <= 0:
            fail(f"weather.{name}.sample_period_s", "must be positive")
    if cfg.agent.pf.particles < 1:
        fail("agent.pf.particles", "must be at least 1")
    if not 0.0 <= cfg.agent.pf.alpha <= 1.0:
        fail("agent.pf.alpha", "must be in [0, 1]")
    if not 0.0 < cfg.supervisor.evaporation <= 1.0:
        fail("supervisor.evaporation", "must be in (0, 1]")
    if not 0.0 <= cfg.world.sensors.gps_dropout < 1.0:
        fail("world.sensors.gps_dropout", "must be in [0, 1) (the fraction of fixes lost)")
    if cfg.world.sensors.gps_outage_mean_s < 0:
        fail("world.sensors.gps_outage_mean_s", "must be 0 (fixes lost one by one) or a time in s")
    if cfg.supervisor.evaporation_step_s < 0:
        fail("supervisor.evaporation_step_s", "must be 0 (one tick) or a positive time in s")
    if cfg.supervisor.snapshot_period_s <= 0:
        fail("supervisor.snapshot_period_s", "must be positive")
    if cfg.world.physics_substeps < 1:
        fail("world.physics_substeps", "must be at least 1")


def with_overrides(cfg: Config, overrides: typing.Sequence[str]) -> Config:
    """A copy of ``cfg`` with further ``section.key=value`` overrides applied."""
    data = cfg.to_dict()
    origin: dict[str, str] = {}
    for text in overrides:
        keys, value = parse_override(text)
        _merge(data, _nest(keys, value), f"override '{text}'", "", origin)
    out = typing.cast(Config, _build(Config, data, "", origin))
    _check(out, origin)
    return out


def config_from_dict(data: dict[str, Any], source: str = "dict") -> Config:
    """Build a Config from a complete nested dict (as written by :meth:`Config.to_dict`)."""
    cfg = typing.cast(Config, _build(Config, data, "", {"": source}))
    _check(cfg, {})
    return cfg


# ------------------------------------------------------------------- the handshake's digest

# Keys that may differ between the processes of one run: where a process writes and how it
# reaches the network (paths and links of its own host), how robots are packed into
# processes (results are identical by design, tests/test_oneprocess.py), the wall-clock
# patience of each process's own loop (never simulated time, never results), and the
# report statistics a run does not read. Every other key must be the world's, or the run
# is not the one its seed and config name; a key added to the schema is checked unless it
# is listed here.
PER_PROCESS_KEYS = frozenset({
    "schema_version",  # the file's layout, not the run: configs of two layouts may agree
    "run.out", "run.fallback_out", "run.agents_per_process", "run.deployment",
    "transport.*",
    "clock.startup_timeout_s", "clock.message_timeout_s", "clock.hello_period_s",
    "clock.rejoin_hello_period_s", "clock.ready_repeat_s", "clock.progress_period_s",
    "clock.link_check_s", "clock.poll_s", "clock.world_poll_s", "clock.launcher_poll_s",
    "clock.progress_line_s",
    "clock.one_process_idle_s", "clock.config_query_s", "clock.join_notice_s",
    "clock.outputs_query_s", "clock.outputs_poll_s",
    "clock.live_stats_s",
    "faults.supervisor_restart_timeout_s", "faults.supervisor_restarts",
    "faults.reconnect_timeout_s", "faults.stop_grace_s", "faults.kill_grace_s",
    "faults.stop_linger_s", "faults.outputs_timeout_s",
    "experiments.*",
})


def _flat(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _shared(key: str) -> bool:
    """True for a key every process of a run must agree on (not in PER_PROCESS_KEYS)."""
    return key not in PER_PROCESS_KEYS and f"{key.split('.')[0]}.*" not in PER_PROCESS_KEYS


def shared_values(cfg: Config) -> dict[str, Any]:
    """The config's keys that every process of a run must share, flat (``run.seed``)."""
    return {k: v for k, v in _flat(cfg.to_dict()).items() if _shared(k)}


def config_digest(cfg: Config) -> str:
    """A short digest of :func:`shared_values`, carried by HELLO and READY (16 hex)."""
    text = json.dumps(shared_values(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def config_diff(ours: Config, theirs: Config) -> list[str]:
    """The shared keys whose values differ between two configs, sorted (``run.seed``)."""
    a, b = shared_values(ours), shared_values(theirs)
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))


def config_from_toml(text: str, overrides: typing.Sequence[str] = (),
                     source: str = "the run's config") -> Config:
    """Load a config from TOML text (as :meth:`Config.to_toml` writes it), then overrides."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    check_schema(data, source)
    base = default_dict()
    origin: dict[str, str] = {}
    _merge(base, data, source, "", origin)
    for item in overrides:
        keys, value = parse_override(item)
        _merge(base, _nest(keys, value), f"override '{item}'", "", origin)
    cfg = typing.cast(Config, _build(Config, base, "", origin))
    _check(cfg, origin)
    return cfg
