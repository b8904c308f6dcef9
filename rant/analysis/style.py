"""One look for every RANT figure: fonts, sizes, colour maps, palettes and the saver.

Figures are sized for a two-column paper (IEEE: 3.5 in column, 7.16 in page) so the
9-pt text prints at 9 pt; nothing is smaller than :data:`MIN_PT`. Builders run under
:func:`styled` (matplotlib ``rc_context``, no global state, no pyplot) and every figure
is written by :func:`save`: a PNG at print resolution and a PDF (vector, TrueType fonts)
beside it. Per-robot colours are here so the rerun recording can use the same ones
(:func:`robot_rgb`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ParamSpec

import matplotlib as mpl
import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.colors import BoundaryNorm, Colormap, ListedColormap, LogNorm, to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
from matplotlib.typing import RcKeyType

# ------------------------------------------------------------------ sizes and fonts
DPI = 300  # print resolution of the PNG (journals ask for >= 300 dpi for line art + images)
FORMATS = ("png", "pdf")  # PNG for the web and the report, PDF for the paper
COLUMN_IN = 3.5  # one column of a two-column paper, inches
PAGE_IN = 7.16  # full page width of a two-column paper, inches
BASE_PT = 9.0  # body text, axis labels
TITLE_PT = 9.5
SUPTITLE_PT = 10.0
MIN_PT = 8.0  # smallest text anywhere: tick labels, legends, colorbar ticks

RC: dict[RcKeyType, Any] = {
    "font.family": "DejaVu Sans",  # ships with matplotlib: same glyphs on every machine
    "font.size": BASE_PT,
    "axes.titlesize": TITLE_PT,
    "axes.labelsize": BASE_PT,
    "xtick.labelsize": MIN_PT,
    "ytick.labelsize": MIN_PT,
    "legend.fontsize": MIN_PT,
    "legend.title_fontsize": MIN_PT,
    "figure.titlesize": SUPTITLE_PT,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.2,
    "pdf.fonttype": 42,  # TrueType in the PDF: text stays text (editable, searchable)
    "ps.fonttype": 42,
    "savefig.dpi": DPI,
    "figure.dpi": 100,
}

# ------------------------------------------------------------------ colours
# Okabe-Ito, reordered so the first five (a paper team) are the most distinct on white and
# on the grey richness backdrop; colour-blind safe. Black is left out: it marks the truth.
PALETTE: tuple[str, ...] = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#56B4E9",
                            "#E69F00", "#F0E442")
TRUTH_COLOR = "black"
TRAJECTORY_COLOR = "0.3"
PAPER_COLOR = "#C8102E"  # the paper's single-run values

RICHNESS_CMAP = "viridis"
RICHNESS_LABEL = "richness $R_g$ (normalised, 0–1)"
# Richness as a light backdrop under coloured robots: Greys from white to mid grey.
RICHNESS_BACKDROP = ListedColormap(colormaps["Greys"](np.linspace(0.0, 0.55, 256)),
                                   name="richness_backdrop")
# Visit counts: log scale from the smallest count, zero (never visited) drawn white, so a
# cell visited once is as visible as one visited a hundred times (linear inferno hid 1-5).
# plasma is cut at 0.9: its pale-yellow top end would vanish against the white zero.
VISITS_CMAP: Colormap = ListedColormap(
    colormaps["plasma"](np.linspace(0.0, 0.9, 256)), name="visits").with_extremes(
    bad="white", under="white")

# The paper's Fig. 2 mask: -1 visited background, 0 unvisited background, 1 missed blob
# cell, 2 covered blob cell; colours: background blues, missed hotspot white, covered red.
MASK_VALUES: tuple[int, ...] = (-1, 0, 1, 2)
MASK_COLORS: tuple[str, ...] = ("#7fb2e5", "#1f4e8c", "#ffffff", "#d62728")
MASK_LABELS: tuple[str, ...] = ("background, visited", "background, not visited",
                                "hotspot cell, missed", "hotspot cell, covered")
MASK_CMAP = ListedColormap(list(MASK_COLORS), name="paper_mask")
MASK_NORM = BoundaryNorm([v - 0.5 for v in MASK_VALUES] + [MASK_VALUES[-1] + 0.5],
                         MASK_CMAP.N)


def robot_color(robot: int) -> str:
    """Hex colour of robot ``robot`` (cycles after len(PALETTE)); the same in every figure."""
    return PALETTE[int(robot) % len(PALETTE)]


def robot_rgb(robot: int) -> tuple[int, int, int]:
    """Robot ``robot``'s colour as 0-255 RGB, for rerun and other non-matplotlib code."""
    r, g, b = to_rgb(robot_color(robot))
    return round(r * 255), round(g * 255), round(b * 255)


def mask_handles(edge: str = "0.2") -> list[Patch]:
    """Legend patches for the four mask categories, in MASK_VALUES order (edged: white shows)."""
    return [Patch(facecolor=c, edgecolor=edge, linewidth=0.6, label=lab)
            for c, lab in zip(MASK_COLORS, MASK_LABELS, strict=True)]


def trajectory_handle() -> Line2D:
    """Legend entry for the grey true trajectories drawn over maps."""
    return Line2D([], [], color=TRAJECTORY_COLOR, lw=0.8, label="true trajectory")


def visits_norm(grids: Sequence[np.ndarray]) -> LogNorm:
    """Log norm shared by ``grids``: from the smallest positive count to the largest."""
    pos = [g[np.isfinite(g) & (g > 0)] for g in grids]
    pos = [p for p in pos if p.size]
    lo = min((float(p.min()) for p in pos), default=1.0)
    hi = max((float(p.max()) for p in pos), default=1.0)
    return LogNorm(vmin=lo, vmax=max(hi, 2.0 * lo))


def zero_masked(grid: np.ndarray) -> np.ma.MaskedArray:
    """``grid`` with zero (never visited) cells masked, so the colour map draws them white."""
    g = np.asarray(grid, dtype=float)
    return np.ma.masked_where(~(g > 0), g)


def log_colorbar_ticks(cbar) -> None:
    """Plain-number ticks (1, 2, 5, 10, ...) on a log colorbar instead of 10^k."""
    cbar.ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    cbar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    cbar.ax.yaxis.set_minor_formatter(NullFormatter())


def arena_axes(ax: Axes, h: float) -> Axes:
    """Arena panel ``[-h, h]^2``: equal aspect, axis labels in metres."""
    ax.set_xlim(-h, h)
    ax.set_ylim(-h, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def grid_extent(h: float) -> tuple[float, float, float, float]:
    """imshow extent of a grid over the arena ``[-h, h]^2`` (row j = y, column i = x)."""
    return (-h, h, -h, h)


def cell_size_m(grid: np.ndarray, h: float) -> float:
    """Side of one grid cell in metres."""
    return 2.0 * h / max(int(np.shape(grid)[0]), 1)


def finish(fig: Figure) -> Figure:
    """Pin tick label sizes on every axes (ticks are made lazily, after the rc context)."""
    for ax in fig.axes:
        ax.tick_params(which="both", labelsize=MIN_PT)
        if hasattr(ax, "zaxis"):
            ax.zaxis.set_tick_params(labelsize=MIN_PT)
    return fig


P = ParamSpec("P")


def styled(build: Callable[P, Figure]) -> Callable[P, Figure]:
    """Decorator: run a figure builder under :data:`RC` and :func:`finish` its figure."""

    @functools.wraps(build)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> Figure:
        with mpl.rc_context(RC):
            return finish(build(*args, **kwargs))

    return wrapper


def save(fig: Figure, path: Path, formats: Sequence[str] = FORMATS) -> Path:
    """Write ``fig`` as PNG (``DPI``) and PDF beside it (same stem); returns the PNG path."""
    path = Path(path).with_suffix(".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    with mpl.rc_context(RC):
        for ext in formats:
            # no creation date in the PDF: the same figure gives the same bytes
            meta = {"CreationDate": None} if ext == "pdf" else {}
            fig.savefig(path.with_suffix(f".{ext}"), dpi=DPI, bbox_inches="tight",
                        pad_inches=0.03, metadata=meta)
    return path
