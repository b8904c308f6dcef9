"""Topology: endpoints derived from --listen, and same-host connect addresses."""

from __future__ import annotations

import pytest

from rant.net.topology import Topology


def test_supervisor_listens_on_the_next_port_of_the_same_host() -> None:
    t = Topology.from_listen("tcp/10.1.2.3:7447")
    assert t.supervisor == "tcp/10.1.2.3:7448"
    assert t.agent_args() == ([], ["tcp/10.1.2.3:7447", "tcp/10.1.2.3:7448"])


def test_any_interface_is_reached_over_loopback_on_the_same_host() -> None:
    t = Topology.from_listen("tls/0.0.0.0:9000")
    assert t.world == "tls/0.0.0.0:9000"
    assert t.world_local == "tls/127.0.0.1:9000"
    assert t.supervisor_args() == (["tls/0.0.0.0:9001"], ["tls/127.0.0.1:9000"])


@pytest.mark.parametrize("bad", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/:7447",
                                 "tcp/host:port"])
def test_malformed_endpoints_are_refused(bad: str) -> None:
    with pytest.raises(ValueError, match="proto/host:port"):
        Topology.from_listen(bad)
