"""The environment state of the run's weather (paper II-C): published and written down."""

from __future__ import annotations

from pathlib import Path

import msgspec

from rant.core.config import Config
from rant.core.files import write_json_atomic
from rant.core.messages import EnvState


def env_state(cfg: Config) -> EnvState:
    """The environment state message of the run's weather."""
    w = cfg.active_weather
    return EnvState(weather=cfg.run.weather, speed_factor=w.speed_factor,
                    slip_sigma=w.slip_sigma, motion_noise_factor=w.motion_noise_factor,
                    sample_period_s=w.sample_period_s, gradient_gain=w.gradient_gain,
                    radio_loss=w.radio_loss)


def write_environment_state(cfg: Config, out: Path) -> None:
    """``environment_state.json`` in the run folder, written atomically."""
    write_json_atomic(out / "environment_state.json", msgspec.to_builtins(env_state(cfg)))
