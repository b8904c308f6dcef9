"""Run one short mission from Python, read it back, and tabulate it with pandas.

    python examples/quickstart.py [OUT_DIR]

Two robots, 30 simulated seconds (a few seconds of wall time on a laptop). The same
mission from the command line is ``python launch.py --robots 2 --seed 5 --duration 30``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import rant


def main(out: Path) -> None:
    """Run, print a few metrics, reload the folder and show the one-row table."""
    res = rant.run(robots=2, seed=5, duration_s=30, out=out, quiet=True,
                   overrides=["agent.pf.alpha=0.7"])
    print(f"stop reason      {res.stop_reason} after {res.sim_time_s:.0f} s simulated")
    print(f"hotspots found   {res.hotspots_found}")
    print(f"world coverage   {100 * res.metrics.world_coverage:.1f} %")
    print(f"blob recall      {100 * res.metrics.blob_recall:.1f} %")
    print(f"PF error (MAE)   {res.localisation.mae_m:.3f} m")
    print(f"made by          rant {res.rant_version}, commit {res.git_commit}")
    again = rant.load(out)  # the same Results, read from the run folder
    assert again == res
    frame = res.to_frame()
    print(frame[["robots", "seed", "metrics.f1", "localisation.rmse_m"]].to_string(index=False))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/quickstart"))
