"""Wall-clock constants live in config: dead keys refused, new ones checked and used."""

from __future__ import annotations

import json

import pytest

from rant.core.config import ConfigError, load_config
from rant.net.transport import make_config


@pytest.mark.parametrize("key", ["transport.listen", "transport.connect"])
def test_dead_endpoint_keys_are_gone(key: str) -> None:
    with pytest.raises(ConfigError, match=f"unknown key '{key}'"):
        load_config(overrides=[f'{key}="tcp/127.0.0.1:7447"'])


@pytest.mark.parametrize(("override", "needle"), [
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
def test_bad_wall_clock_values_are_refused(override: str, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(overrides=[override])
    assert needle in str(info.value)


def test_zenoh_link_timing_comes_from_the_transport_section() -> None:
    cfg = load_config(overrides=["transport.keep_alives_per_lease=6",
                                 "transport.connect_retry_first_ms=70",
                                 "transport.connect_retry_max_ms=900",
                                 "transport.connect_retry_factor=1.25"])
    conf = json.loads(str(make_config(cfg.transport, [], ["tcp/127.0.0.1:7447"])))
    assert conf["transport"]["link"]["tx"]["keep_alive"] == 6
    assert conf["connect"]["retry"] == {"period_init_ms": 70, "period_max_ms": 900,
                                        "period_increase_factor": 1.25}
