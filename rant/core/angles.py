"""Angles: the one wrap into [-pi, pi) that world, agent and analysis all use.

Python floats stay Python floats and arrays stay arrays: the same expression runs either
way, and Python's float ``%`` rounds exactly as numpy's ``remainder`` does, so a heading
wrapped one robot at a time has the same bits as one wrapped in a batch.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np
from numpy.typing import NDArray

PI = math.pi
TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: NDArray[np.float64]) -> NDArray[np.float64]: ...


def wrap_angle(a: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    """Angle(s) wrapped into [-pi, pi), so differences of headings compare correctly."""
    return (a + PI) % TWO_PI - PI
