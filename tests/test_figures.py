"""Figures: what each builder's matplotlib objects say (labels, units, legends, colorbars,
scales, draw order), what the writers put on disk (PNG at print dpi with a PDF beside it),
and that the experiment report hands every seed's value to its metric figures."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.colors import LogNorm, to_rgba
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure
from matplotlib.image import imread
from matplotlib.text import Text
from PIL import Image
from synthetic_run import results_dict, write_run

from rant.analysis import figures, stats, style
from rant.analysis.rundata import RunData, load_run, localisation_error
from rant.experiments.definitions import experiment
from rant.experiments.records import flatten
from rant.experiments.report import make_figures

UNIT = re.compile(r"\([^()]*(\bc?m\b|\bs\b|%|0–1)[^()]*\)")  # "(m)", "(samples per 0.2 m cell)"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> RunData:
    """One synthetic 3-robot run folder, read back."""
    return load_run(write_run(tmp_path_factory.mktemp("fig") / "run", robots=3))


def _draw(fig: Figure) -> Figure:
    """Lay the figure out and draw it (tick labels exist only after a draw)."""
    FigureCanvasAgg(fig).draw()
    return fig


def _colorbars(fig: Figure) -> list:
    return [ax._colorbar for ax in fig.axes if getattr(ax, "_colorbar", None) is not None]


def _panels(fig: Figure) -> list[Axes]:
    """Data axes: visible, not a colorbar."""
    return [ax for ax in fig.axes if ax.get_visible() and not hasattr(ax, "_colorbar")]


def _assert_readable(fig: Figure) -> None:
    """Every piece of visible text, tick labels included, is at least MIN_PT."""
    _draw(fig)
    small = [(t.get_text(), t.get_fontsize()) for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip() and t.get_fontsize() < style.MIN_PT]
    assert not small, small


def _assert_arena(ax: Axes) -> None:
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    assert ax.get_aspect() == 1.0


def _rgba(im, value: float) -> np.ndarray:
    return np.asarray(im.cmap(im.norm(value)))


# ------------------------------------------------------------------------ run figures


def test_every_run_figure_kind_is_labelled_with_units(run: RunData) -> None:
    builders = [figures.build_richness_2d, figures.build_richness_3d, figures.build_blob_mask,
                figures.build_visits, figures.build_particles, figures.build_localisation]
    for build in builders:
        fig = build(run)
        for ax in _panels(fig):
            assert ax.get_title() or fig.get_suptitle(), build.__name__
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert UNIT.search(label), (build.__name__, label)
        for cb in _colorbars(fig):
            assert UNIT.search(cb.ax.get_ylabel() or cb.ax.get_xlabel()), build.__name__
        _assert_readable(fig)


def test_blob_mask_legend_names_each_category_in_its_drawn_colour(run: RunData) -> None:
    fig = figures.build_blob_mask(run)
    (ax,) = fig.axes
    _assert_arena(ax)
    im = ax.images[0]
    assert set(np.unique(im.get_array())) <= set(style.MASK_VALUES)
    leg = ax.get_legend()
    assert leg is not None
    texts = [t.get_text() for t in leg.get_texts()]
    assert texts == [*style.MASK_LABELS, "true trajectory"]
    for value, patch in zip(style.MASK_VALUES, leg.get_patches(), strict=False):
        np.testing.assert_allclose(patch.get_facecolor(), _rgba(im, value))
    colours = {tuple(_rgba(im, v)) for v in style.MASK_VALUES}
    assert len(colours) == 4  # four categories, four colours
    assert "recall 40.0 %" in ax.get_title()


def test_visit_map_shows_single_visits_and_leaves_zero_white(run: RunData) -> None:
    fig = figures.build_visits(run)
    ax = _panels(fig)[0]
    _assert_arena(ax)
    im = ax.images[0]
    C = run.maps["C"]
    data = im.get_array()
    assert np.array_equal(np.ma.getmaskarray(data), C == 0)  # zero cells are not coloured
    assert im.cmap.get_bad()[:3] == pytest.approx((1.0, 1.0, 1.0))
    assert isinstance(im.norm, LogNorm) and im.norm.vmin == pytest.approx(C[C > 0].min())
    white = np.ones(3)
    one, five, top = (_rgba(im, v)[:3] for v in (1.0, 5.0, float(C.max())))
    assert np.linalg.norm(one - white) > 0.6  # a single visit stands out from unvisited
    assert np.linalg.norm(five - one) > 0.2  # 1 and 5 visits are told apart
    assert np.linalg.norm(top - white) > 0.3
    (cb,) = _colorbars(fig)
    assert "per 0.2 m" in cb.ax.get_ylabel() and "log" in cb.ax.get_ylabel()


def test_particle_clouds_drawn_above_hollow_markers_one_scale(run: RunData) -> None:
    fig = figures.build_particles(run)
    zooms = [ax for ax in _panels(fig) if ax.get_xlabel() == "Δx (cm)"]
    k = figures._snapshot_tick(run, None)
    assert len(zooms) == np.count_nonzero(run.particles.tick == k)
    arena = next(ax for ax in _panels(fig) if ax.get_xlabel() == "x (m)")
    _assert_arena(arena)
    assert len(_colorbars(fig)) == 1
    clouds = [c for ax in zooms for c in ax.collections if isinstance(c, PathCollection)]
    offsets = np.concatenate([np.asarray(c.get_offsets()) for c in clouds])
    p99 = float(np.percentile(np.abs(offsets), 99))
    for ax in zooms:
        (cloud,) = [c for c in ax.collections if isinstance(c, PathCollection)]
        markers = ax.get_lines()
        truth = next(m for m in markers if m.get_marker() == "+")
        mean = next(m for m in markers if m.get_marker() == "o")
        assert cloud.get_zorder() > truth.get_zorder()  # the cloud is not hidden
        assert mean.get_markerfacecolor() == "none"  # the mean marker is hollow
        off = cloud.get_offsets()
        lo, hi = ax.get_xlim()
        inside = (np.abs(off) <= hi).all(axis=1).mean()
        assert inside >= 0.98 and lo == -hi
        assert hi <= 2 * figures.ZOOM_MARGIN * p99 + 1e-9  # zoomed to the cloud, not beyond
    assert len({ax.get_xlim() for ax in zooms}) == 1  # one scale for all robots
    _assert_readable(fig)


def test_localisation_uses_the_shared_robot_colours(run: RunData) -> None:
    fig = figures.build_localisation(run)
    (ax,) = fig.axes
    assert ax.get_xlabel() == "sim time (s)" and ax.get_ylabel() == "position error (m)"
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(lines) == {f"robot {r}" for r in localisation_error(run)}
    for r in localisation_error(run):
        assert to_rgba(lines[f"robot {r}"].get_color()) == to_rgba(style.robot_color(r))


def test_run_figures_written_as_print_png_and_pdf(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", robots=3)
    made = figures.make_run_figures(run_dir)
    names = {p.name for p in made}
    assert names == {"richness_2d.png", "richness_3d.png", "blob_mask.png", "visits.png",
                     "particles.png", "localisation_error.png"}
    for p in made:
        assert p.parent == run_dir / "figures"
        with Image.open(p) as img:
            assert min(img.info["dpi"]) >= 299.5  # PIL rounds the stored pixels per metre
        assert p.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"
        img = imread(p)[..., :3]
        assert img.std() > 0.02, f"{p.name} looks blank"


def test_figures_skip_missing_files(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", robots=1)
    (run_dir / "particles.npz").unlink()
    (run_dir / "telemetry.npz").unlink()
    names = {p.name for p in figures.make_run_figures(run_dir, tmp_path / "f")}
    assert "particles.png" not in names and "localisation_error.png" not in names
    assert "blob_mask.png" in names


def test_localisation_error_matches_by_tick(run: RunData) -> None:
    errs = localisation_error(run)
    assert set(errs) == {0, 1, 2}
    tk, e = errs[2]
    assert tk.max() < 100  # robot 2 died at tick 100: no error after its death
    assert 0.0 < float(np.mean(e)) < 0.2  # telemetry noise is 0.05 m per axis


# ------------------------------------------------------------------------ style


def test_save_writes_the_same_pdf_twice_and_robot_colours_agree(tmp_path: Path) -> None:
    fig = Figure()
    fig.add_subplot(111).plot([0, 1], [1, 0])
    a = style.save(fig, tmp_path / "a.png").with_suffix(".pdf").read_bytes()
    b = style.save(fig, tmp_path / "b.png").with_suffix(".pdf").read_bytes()
    assert a == b  # no creation date: a re-rendered figure does not show up as changed
    rgbs = [style.robot_rgb(r) for r in range(5)]
    assert len(set(rgbs)) == 5
    assert all(np.allclose(np.array(c) / 255, to_rgba(style.robot_color(r))[:3], atol=0.003)
               for r, c in enumerate(rgbs))
    assert style.robot_color(len(style.PALETTE)) == style.robot_color(0)


# ------------------------------------------------------------------------ experiments


def test_experiment_map_panels_share_scale_legend_and_metres(run: RunData,
                                                             tmp_path: Path) -> None:
    C, mask = run.maps["C"], run.maps["mask"]
    heat = [("N=1", C * 0.2), ("N=3", C), ("N=5", C * 2)]
    fig = figures.build_visit_heatmaps(heat, "team-size: visits")
    panels = _panels(fig)
    assert [ax.get_title() for ax in panels] == ["N=1", "N=3", "N=5"]
    for ax in panels:
        _assert_arena(ax)
    norms = {id(ax.images[0].norm) for ax in panels}
    assert len(norms) == 1  # one colour scale for every condition
    assert panels[0].images[0].norm.vmin == pytest.approx(0.2 * C[C > 0].min())
    (cb,) = _colorbars(fig)
    assert cb.ax.get_ylabel().startswith("mean visits (samples per")
    _assert_readable(fig)

    fig = figures.build_mask_panels([("on", mask), ("off", mask)], "coordination: masks")
    for ax in _panels(fig):
        _assert_arena(ax)
    (leg,) = fig.legends
    assert [t.get_text() for t in leg.get_texts()] == list(style.MASK_LABELS)
    _assert_readable(fig)

    p = figures.visit_heatmaps(heat, tmp_path / "v.png")
    assert p.with_suffix(".pdf").exists()
    assert imread(p).shape[1] > 2 * imread(p).shape[0]  # three panels side by side


def test_metric_figure_shows_every_seed_and_the_t_interval(tmp_path: Path) -> None:
    on, off, one = [18.0, 21.0, 15.5, 19.0, float("nan")], [14.0, 12.5, 16.0, 15.0], [9.0]
    fig = figures.build_metric_by_condition(
        "World coverage (%)", ["on", "off", "solo"], [on, off, one],
        "coordination (run.coordination)", "coordination", paper=[18.1, 14.6, None])
    _assert_readable(fig)
    (ax,) = fig.axes
    assert ax.get_xlabel() == "coordination (run.coordination)"
    assert ax.get_ylabel() == "World coverage (%)"
    assert "coordination: World coverage (%)" in ax.get_title()
    assert "Student-t 95 % CI" in ax.get_title()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["on\nn = 4", "off\nn = 4",
                                                            "solo\nn = 1"]
    strips = [c for c in ax.collections if isinstance(c, PathCollection)]
    for c, (vals, strip) in enumerate(zip([on, off, one], strips, strict=True)):
        pts = strip.get_offsets()
        np.testing.assert_allclose(pts[:, 1], stats.finite(vals))  # every finite seed shown
        assert np.all(np.abs(pts[:, 0] - c) < 0.2)
        assert strip.get_zorder() < 3  # behind the mean
    bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(bars) == 3
    for vals, bar in zip([on, off], bars, strict=False):
        s = stats.summarize(vals)
        (y,) = bar.lines[0].get_ydata()
        assert y == pytest.approx(s.mean)
        (seg,) = bar.lines[2][0].get_segments()
        assert sorted(seg[:, 1]) == pytest.approx([s.lo, s.hi])
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["one run (seed)", figures.CI_NAME, "paper (single run)"]


def test_report_passes_each_seed_to_the_metric_figures(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    saved: dict[str, Figure] = {}

    def keep(fig: Figure, path: Path, formats: tuple[str, ...] = style.FORMATS) -> Path:
        saved[Path(path).stem] = fig
        return Path(path)

    monkeypatch.setattr(style, "save", keep)
    records = []
    for cond, red in (("on", 0.3), ("off", 0.6)):
        for seed in (1, 2, 3):
            res = results_dict(5, seed, {"redundancy": red + 0.01 * seed})
            run_dir = tmp_path / f"{cond}-{seed}"
            if seed == 1:
                write_run(run_dir, robots=2, seed=seed, ticks=40, results=res)
            records.append({"condition": cond, "status": "ok", "seed": seed,
                            "run_dir": str(run_dir), **flatten(res)})
    make_figures(experiment("coordination"), records, tmp_path / "figures")
    assert {"visits_by_condition", "masks_by_condition", "redundancy", "blob_recall"} <= set(
        saved)
    ax = saved["redundancy"].axes[0]
    assert ax.get_xlabel() == "coordination (run.coordination)"
    strips = [c for c in ax.collections if isinstance(c, PathCollection)]
    np.testing.assert_allclose(strips[0].get_offsets()[:, 1], [0.31, 0.32, 0.33])
    np.testing.assert_allclose(strips[1].get_offsets()[:, 1], [0.61, 0.62, 0.63])


# ------------------------------------------------------------------- localisation study


def test_cloud_tick_is_the_last_full_snapshot_at_or_before_t(run: RunData) -> None:
    # synthetic: a snapshot every 10 ticks (0.32 s); robot 2 of 3 dies at tick 100
    assert figures.cloud_tick(run, 1.0) == 30  # 1 s = tick 31.25: the snapshot at 30
    assert figures.cloud_tick(run, 0.32) == 10  # exactly on a snapshot's time
    assert figures.cloud_tick(run, 2.0) == 60
    # after the death only 2 robots report: the last snapshot with all 3 within 5 s
    assert figures.cloud_tick(run, 5.0) == 90
    assert figures.cloud_tick(run, 60.0) == 190  # long after: the last one (2 robots)
    assert figures.cloud_tick(run, 0.001) == 0
    assert figures.cloud_tick(RunData(**{**run.__dict__, "particles": None}), 1.0) is None


def test_cloud_comparison_tells_a_tight_cloud_from_a_spread_offset_one(run: RunData) -> None:
    pt = run.particles
    k = 30
    rows = pt.tick == k
    rng = np.random.default_rng(0)
    tel = dict(run.telemetry)  # the estimate moves 0.4 m east with its spread cloud
    tel["x"] = np.where(tel["tick"] == k, tel["x"] + 0.4, tel["x"])
    wide = RunData(**{**run.__dict__, "telemetry": tel, "particles": type(pt)(
        pt.robot, pt.tick, np.where(rows[:, None], pt.px + 0.4 + rng.normal(0, 0.3, pt.px.shape),
                                    pt.px), pt.py)})
    fig = figures.build_cloud_comparison([("pf, seed 1", run, k), ("pf-unstable, seed 1", wide, k)])
    _assert_readable(fig)
    tight_ax, wide_ax = _panels(fig)
    assert tight_ax.get_title().startswith("pf, seed 1\nt = 1.0 s")
    assert wide_ax.get_title().startswith("pf-unstable, seed 1")
    for ax in (tight_ax, wide_ax):
        assert UNIT.search(ax.get_xlabel()) and UNIT.search(ax.get_ylabel())
        clouds = [c for c in ax.collections if isinstance(c, PathCollection)]
        assert len(clouds) == np.count_nonzero(rows)  # one cloud per robot reporting at k
        truth = next(m for m in ax.get_lines() if m.get_marker() == "+")
        assert all(c.get_zorder() > truth.get_zorder() for c in clouds)
    assert wide_ax.get_xlim()[1] >= 5 * tight_ax.get_xlim()[1]  # its own, wider scale
    err = [float(ax.get_title().split("estimate off by ")[1].split(" cm")[0])
           for ax in (tight_ax, wide_ax)]
    assert err[0] < 15.0 < 30.0 < err[1]  # 5 cm telemetry noise vs a 40 cm offset
    # the hollow centre is the robot's TELEMETRY estimate, not the subsample's mean
    r0 = int(pt.robot[rows][0])
    est = figures._estimate(run, r0, k)
    truth = figures._true_pose(run, r0, k)
    centres = [ln for ln in tight_ax.get_lines() if ln.get_marker() == "o"]
    assert np.allclose(np.ravel(centres[0].get_xydata()),
                       100.0 * (np.array(est) - np.array(truth)))
    (leg,) = fig.legends
    assert leg.get_texts()[0].get_text().startswith("true pose")


def test_mae_vs_success_draws_every_run_and_marks_runs_that_never_stopped() -> None:
    s = [figures.SuccessSeries("pf", np.array([0.008, 0.01, 0.012]), np.array([4, 4, 3]),
                               np.array([0.7, 0.75, 0.6]), np.array([150.0, 160.0, np.nan]),
                               np.array([150.0, 160.0, 600.0])),
         figures.SuccessSeries("none", np.full(2, np.nan), np.zeros(2), np.zeros(2),
                               np.full(2, np.nan), np.full(2, 600.0)),
         figures.SuccessSeries("truth", np.zeros(2), np.array([4, 4]), np.array([0.8, 0.8]),
                               np.array([140.0, 145.0]), np.array([140.0, 145.0]))]
    fig = figures.build_mae_vs_success(s)
    _assert_readable(fig)
    hot, recall, stop = _panels(fig)
    for ax in (hot, recall, stop):
        assert ax.get_xscale() == "symlog" and ax.get_xlabel() == "team localisation MAE (m)"
        assert UNIT.search(ax.get_ylabel()) or "count" in ax.get_ylabel()
        assert ax.get_xlim()[0] == 0.0  # truth's 0 m is on the axis
    pts = np.concatenate([c.get_offsets() for c in recall.collections])
    assert sorted(pts[:, 1].round(6).tolist()) == [60.0, 70.0, 75.0, 80.0, 80.0]  # no 'none'
    filled, hollow = [], []
    for c in stop.collections:
        (hollow if len(c.get_facecolors()) == 0 or c.get_facecolors()[0][3] == 0
         else filled).append(np.asarray(c.get_offsets()))
    assert np.concatenate(hollow).tolist() == [[0.012, 600.0]]  # the pf run that never stopped
    assert sorted(np.concatenate(filled)[:, 1].tolist()) == [140.0, 145.0, 150.0, 160.0]
    (leg,) = fig.legends
    texts = [t.get_text() for t in leg.get_texts()]
    assert texts == ["pf (n = 3)", "truth (n = 2)", "STOP_ALL never reached (at run end)"]
