"""The world's end of the body link: one SENSORS packet per live robot per tick.

A robot in a process of its own gets its packet on ``robot/<k>/sensors``; robots hosted
several to a process get theirs bundled on ``host/<h>/sensors`` (rant.core.bundle). The
digest records every packet as if sent on the robot's own key, so results do not see the
bundling.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rant.core import bundle
from rant.core.config import Config
from rant.core.contract import SensorReading
from rant.core.keys import Keys
from rant.core.messages import Sensors
from rant.net.radio import Counters, counted
from rant.net.transport import Node


class SensorLink:
    """Publishes each tick's SENSORS, per robot or bundled per host."""

    def __init__(self, cfg: Config, node: Node, keys: Keys, counters: Counters) -> None:
        self.node = node
        self.keys = keys
        self.counters = counters
        self.oracle = cfg.run.localisation == "truth"
        self.pubs = [node.publisher(keys.sensors(r), express=True)
                     for r in range(cfg.run.robots)]
        self.host_pubs: dict[int, Any] = {}

    def publish(self, tick: int, live: list[int], readings: Sequence[SensorReading],
                n_down: list[int], poses: list[tuple[float, float, float]],
                host_of: dict[int, int]) -> None:
        """SENSORS(tick) of every live robot; ``poses`` (true) go out only in truth mode."""
        bundles: dict[int, list[bytes]] = {}
        for r, true_pose in zip(live, poses, strict=True):
            rd = readings[r]
            gps = None if rd.gps is None else [float(rd.gps[0]), float(rd.gps[1])]
            truth = [float(v) for v in true_pose] if self.oracle else None
            msg = Sensors(tick=tick, robot=r, enc_l=float(rd.enc_l), enc_r=float(rd.enc_r),
                          compass=float(rd.compass), ir=rd.ir.tolist(), n_down=n_down[r],
                          gps=gps, truth=truth)
            payload = counted(self.keys.sensors(r), msg, self.counters)
            host = host_of.get(r, -1)
            if host < 0:
                self.pubs[r].put(payload)
            else:
                bundles.setdefault(host, []).append(payload)
        for host, payloads in bundles.items():
            pub = self.host_pubs.get(host)
            if pub is None:
                pub = self.host_pubs[host] = self.node.publisher(
                    self.keys.host_sensors(host), express=True)
            pub.put(bundle.pack(payloads))
