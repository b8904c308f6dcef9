"""What a simulation's ``sense`` returns for one robot: the contract between a sim and the
world process, shared by ``world.sim.WorldSim`` and the test doubles of ``rant.testing``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One robot's sensors at one tick: encoders (rad since last sense), compass, GPS, IR."""

    enc_l: float
    enc_r: float
    compass: float
    gps: tuple[float, float] | None
    ir: np.ndarray
