"""Optional outputs of a finished run: PNG figures and a rerun recording.

Made after the run from its folder, so they never touch the lockstep hot path. The live
view of a run while it runs is :mod:`rant.analysis.live` (``launch.py --viewer``,
``--serve``); both draw the scene of :mod:`rant.analysis.scene`.
"""

from __future__ import annotations

from pathlib import Path


def write_extras(out: Path, *, plots: bool, rrd: str | None, viewer: bool) -> list[Path]:
    """Write figures (``plots``), a recording (``rrd`` path or, for ``viewer``, a default)."""
    written: list[Path] = []
    if plots:
        from rant.analysis.figures import make_run_figures

        written += make_run_figures(out)
    if rrd or viewer:
        from rant.analysis.recording import open_viewer, write_recording

        path = write_recording(out, Path(rrd) if rrd else out / "run.rrd")
        written.append(path)
        if viewer and not open_viewer(path):
            print(f"no display for the rerun viewer; open it with: rerun {path}")
    return written
