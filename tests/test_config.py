"""Config: every default present and documented, strict refusal of bad keys, exit code 2."""

from __future__ import annotations

import re
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from rant.core.config import ConfigError, config_from_dict, load_config, with_overrides

ROOT = Path(__file__).resolve().parents[1]


def test_defaults_load_and_round_trip_through_toml(tmp_path: Path) -> None:
    cfg = load_config()
    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    assert load_config(path) == cfg
    assert config_from_dict(cfg.to_dict()) == cfg


def test_every_default_has_a_comment() -> None:
    text = resources.files("rant.core").joinpath("default.toml").read_text()
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if re.match(r"^[a-z_]+\s*=", line):
            above = lines[i - 1].strip() if i else ""
            assert "#" in line or above.startswith("#"), f"undocumented: {line}"


@pytest.mark.parametrize(("override", "needle"), [
    ("run.robotz=3", "unknown key 'run.robotz'"),
    ("run.robots=\"five\"", "'run.robots' must be an integer"),
    ("run.weather=\"snow\"", "'run.weather' must be one of"),
    ("agent.pf.alpha=1.5", "'agent.pf.alpha' must be in [0, 1]"),
    ("world.arena.rock_radius_m=[1.0]", "must have 2 elements"),
    ("clock.period_s=true", "'clock.period_s' must be a number"),
    # Endpoints are the launcher's flags, not config: the old keys are gone.
    ("transport.listen=\"tcp/127.0.0.1:7447\"", "unknown key 'transport.listen'"),
    ("transport.connect=\"tcp/127.0.0.1:7447\"", "unknown key 'transport.connect'"),
    # Wall-clock pacing and grace periods.
    ("clock.rejoin_hello_period_s=0", "'clock.rejoin_hello_period_s' must be positive"),
    ("clock.ready_repeat_s=-1", "'clock.ready_repeat_s' must be positive"),
    ("clock.progress_period_s=0", "'clock.progress_period_s' must be positive"),
    ("clock.poll_s=0", "'clock.poll_s' must be positive"),
    ("clock.world_poll_s=0", "'clock.world_poll_s' must be positive"),
    ("clock.launcher_poll_s=0", "'clock.launcher_poll_s' must be positive"),
    ("clock.progress_line_s=0", "'clock.progress_line_s' must be positive"),
    ("faults.stop_grace_s=-1", "'faults.stop_grace_s' must not be negative"),
    ("faults.kill_grace_s=-1", "'faults.kill_grace_s' must not be negative"),
    ("faults.stop_linger_s=-1", "'faults.stop_linger_s' must not be negative"),
    ("transport.keep_alives_per_lease=0", "'transport.keep_alives_per_lease' must be at least 1"),
    ("transport.connect_retry_first_ms=0", "'transport.connect_retry_first_ms' must be at least 1"),
    ("transport.connect_retry_max_ms=10", "'transport.connect_retry_max_ms' must be at least"),
    ("transport.connect_retry_factor=0.5", "'transport.connect_retry_factor' must be at least 1"),
])
def test_bad_overrides_are_refused_with_the_key_named(override: str, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(overrides=[override])
    assert needle in str(info.value)


def test_bad_file_names_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text("[world.robot]\nmass_kg = \"heavy\"\n")
    with pytest.raises(ConfigError, match=r"mine\.toml: 'world\.robot\.mass_kg' must be a number"):
        load_config(path)
    path.write_text("[wrld]\nx = 1\n")
    with pytest.raises(ConfigError, match=r"mine\.toml: unknown key 'wrld'"):
        load_config(path)


def test_overrides_layer_in_order() -> None:
    cfg = with_overrides(load_config(overrides=["run.robots=3"]), ["run.robots=4"])
    assert cfg.run.robots == 4


@pytest.mark.parametrize("argv", [
    ["launch.py", "--robots", "0"],
    ["launch.py", "--weather", "snow"],
    ["launch.py", "--radio-loss", "1.5"],
    ["launch.py", "--set", "run.nothing=1"],
    ["launch.py", "--config", "/nonexistent.toml"],
])
def test_launch_bad_arguments_exit_2(argv: list[str]) -> None:
    proc = subprocess.run([sys.executable, *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "error" in proc.stderr


def test_agent_bad_robot_id_exits_2() -> None:
    proc = subprocess.run([sys.executable, "-m", "agent", "--robot-id", "9"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "--robot-id 9 is outside" in proc.stderr
