"""Groups the sixteen IR readings into the arcs the controller steers by (paper III-C).

The arcs come from each sensor's mounting bearing (rad, counter-clockwise from forward,
the ``bearing`` column of ``world.sensors.ir_layout``): front-left and front-right
within ``front_arc_rad`` of forward, left and right sides beyond that up to
``side_arc_rad``; rear sensors are not used for steering.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent.fsm import IrArcs
from rant.core.angles import wrap_angle
from rant.core.config import SensorSection

Picker = Callable[[Any], tuple[float, ...]]  # readings (list or array) -> an arc's readings


def _picker(idx: list[int]) -> Picker:
    """The readings of sensors ``idx`` as a tuple, in one C call (``itemgetter``)."""
    if len(idx) == 1:
        only = idx[0]
        return lambda v: (v[only],)
    return itemgetter(*idx) if idx else (lambda v: ())


@dataclass(frozen=True)
class ArcIndex:
    """Sensor indices of each arc."""

    front_left: list[int]
    front_right: list[int]
    left: list[int]
    right: list[int]
    pickers: tuple[Picker, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arcs = (self.front_left, self.front_right, self.left, self.right)
        object.__setattr__(self, "pickers", tuple(_picker(a) for a in arcs))


def arc_index(bearings: NDArray[np.float64], front_arc_rad: float,
              side_arc_rad: float) -> ArcIndex:
    """Which sensors form each arc, from their bearings (CCW from forward, rad)."""
    b = wrap_angle(np.asarray(bearings, dtype=float))
    a = np.abs(b)
    front = a <= front_arc_rad
    side = (a > front_arc_rad) & (a <= side_arc_rad)
    def pick(mask: NDArray[np.bool_]) -> list[int]:
        return [int(i) for i in np.flatnonzero(mask)]

    return ArcIndex(pick(front & (b >= 0)), pick(front & (b <= 0)), pick(side & (b > 0)),
                    pick(side & (b < 0)))


def ir_arcs(readings: Sequence[float] | NDArray[np.float64], max_value: float,
            index: ArcIndex) -> IrArcs:
    """Strongest normalised reading (0 nothing .. 1 contact) in each arc.

    The strongest raw reading is normalised: ``min(1, r / max_value)`` never decreases
    with ``r``, so that is bit for bit the strongest of the normalised readings, with one
    division per arc instead of one per sensor. Readings are validated >= 0 on receipt.
    """
    arcs = []
    for pick in index.pickers:
        vals = pick(readings)
        v = max(vals) / max_value if vals else 0.0  # readings are floats (msgspec makes them)
        arcs.append(v if v < 1.0 else 1.0)  # min(1, v)
    return IrArcs(*arcs)


def layout_bearings(sensors_cfg: SensorSection) -> NDArray[np.float64]:
    """Sensor bearings from the body spec's ``ir_layout`` rows (fwd, left, bearing)."""
    rows = np.asarray(sensors_cfg.ir_layout, dtype=np.float64)
    return rows[:, 2]
