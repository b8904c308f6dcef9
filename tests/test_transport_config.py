"""make_config: the Zenoh link timing comes from config, not from literals in the code."""

from __future__ import annotations

import json

from rant.core.config import load_config
from rant.net.transport import make_config


def test_zenoh_link_timing_comes_from_the_transport_section() -> None:
    cfg = load_config(overrides=["transport.lease_ms=2500",
                                 "transport.keep_alives_per_lease=6",
                                 "transport.connect_retry_first_ms=70",
                                 "transport.connect_retry_max_ms=900",
                                 "transport.connect_retry_factor=1.25"])
    conf = json.loads(str(make_config(cfg.transport, [], ["tcp/127.0.0.1:7447"])))
    assert conf["transport"]["link"]["tx"]["lease"] == 2500
    assert conf["transport"]["link"]["tx"]["keep_alive"] == 6
    assert conf["connect"]["retry"] == {"period_init_ms": 70, "period_max_ms": 900,
                                        "period_increase_factor": 1.25}
    assert conf["connect"]["endpoints"] == ["tcp/127.0.0.1:7447"]
