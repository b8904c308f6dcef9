"""Referee: sampling, blocking, BULLSEYE validation, STOP_ALL, determinism, saved files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rant.analysis.evaluate import blob_coverage_mask, evaluate_run
from rant.core.config import load_config
from rant.core.messages import Block, Bullseye, SampleRequest, SampleResponse, StopAll, Telemetry
from supervisor.referee import Referee

CENTRES = [[-3.0, 3.0], [3.0, 3.0], [-3.0, -1.0], [3.0, -1.0]]
EXACT = (f"supervisor.blob_centers_m={CENTRES}", "supervisor.sample_noise_sigma=0.0",
         "supervisor.gradient_noise_sigma=0.0", "supervisor.field_noise_sigma=0.0")
LIVE = [0, 1, 2]


def _ref(*extra: str, seed: int = 4, exact: bool = True) -> Referee:
    return Referee(load_config(overrides=[*(EXACT if exact else ()), *extra]), seed)


def _req(robot: int, seq: int, x: float, y: float, tick: int = 0) -> SampleRequest:
    return SampleRequest(robot=robot, tick=tick, seq=seq, x=x, y=y)


def _claim(robot: int, seq: int, x: float, y: float, tick: int = 0) -> Bullseye:
    return Bullseye(robot=robot, tick=tick, seq=seq, x=x, y=y)


def test_sample_response_is_field_value_and_gradient() -> None:
    """Noise off: R and grad R are R_g and its central difference at the requested cell."""
    ref = _ref()
    ramp = np.add.outer(0.02 * np.arange(50), 0.01 * np.arange(50))  # 0.02 j + 0.01 i
    ref.field.R[:] = ramp
    (resp,) = ref.handle(5, [_req(1, 9, 0.3, -2.1)], LIVE)
    i, j = ref.field.grid.index(0.3, -2.1)
    assert isinstance(resp, SampleResponse)
    assert (resp.robot, resp.tick, resp.seq, resp.x, resp.y) == (1, 5, 9, 0.3, -2.1)
    assert resp.r == pytest.approx(ramp[j, i])
    assert (resp.gx, resp.gy) == pytest.approx((0.01 / 0.2, 0.02 / 0.2))
    assert not resp.blocked
    assert ref.maps.C[j, i] == 1 and ref.maps.V[j, i] and ref.maps.P[j, i] == 1.0


def _noisy_responses(seed: int, n: int = 400) -> tuple[np.ndarray, float]:
    """``n`` noisy answers at one point from a referee of run seed ``seed``, and R_g there.

    The field is pinned (``field_seed``, fixed centres, no field noise), so only the
    sample-noise stream can tell two seeds apart.
    """
    ref = _ref("supervisor.sample_noise_sigma=0.05", "supervisor.gradient_noise_sigma=0.05",
               "supervisor.field_seed=0", seed=seed)
    x, y = CENTRES[0]
    out = ref.handle(0, [_req(0, k, x, y) for k in range(n)], LIVE)
    i, j = ref.field.grid.index(x, y)
    return np.array([(r.r, r.gx, r.gy) for r in out]), float(ref.field.R[j, i])


def test_sample_noise_is_seeded() -> None:
    """Noise comes from the run seed: the same seed gives the same draws bit for bit, another
    seed other draws; both scatter around R_g with the configured sigma."""
    a, r_true = _noisy_responses(seed=4)
    b, r_same = _noisy_responses(seed=4)
    c, r_other = _noisy_responses(seed=5)
    assert r_same == r_true == r_other  # one field: the differences below are the noise's
    assert np.array_equal(a, b)
    # Another seed: every value and gradient component differs (a float draw repeating
    # by chance has probability ~0); the point's gradient noise is seeded too.
    assert not np.any(a == c)
    for rs in (a[:, 0], c[:, 0]):
        assert np.mean(rs) == pytest.approx(r_true, abs=0.01)
        assert np.std(rs) == pytest.approx(0.05, rel=0.15)
    # The two seeds' noise is independent, not a shifted copy: correlation near 0.
    assert abs(np.corrcoef(a[:, 0], c[:, 0])[0, 1]) < 0.2


def test_bullseye_validation_blocks_and_rejects() -> None:
    """A claim near an undiscovered blob counts once; duplicates and false claims are refused."""
    ref = _ref()
    out = ref.handle(10, [_claim(2, 0, -2.7, 3.2)], LIVE)
    assert ref.hotspots_found == 1
    assert [type(r) for r in out] == [Block] * 3
    assert [r.robot for r in out] == LIVE
    assert all((r.x, r.y, r.r, r.tick) == (-3.0, 3.0, 0.8, 10) for r in out)
    # duplicate (same blob, other robot) and false claim (nowhere near a blob)
    out = ref.handle(11, [_claim(0, 0, -3.1, 2.9), _claim(1, 0, 0.0, 0.0)], LIVE)
    assert out == []
    assert ref.hotspots_found == 1
    assert ref.rejected == {"duplicate": 1, "false": 1}
    # just outside the validation radius is false
    ref.handle(12, [_claim(1, 1, 3.0 + 0.61, 3.0)], LIVE)
    assert ref.rejected["false"] == 2 and ref.hotspots_found == 1
    assert ref.validated[0]["blob"] == 0 and ref.validated[0]["tick"] == 10


def test_blocked_disc_returns_zero() -> None:
    """After a block, samples inside the disc read R = 0, grad = 0; outside is untouched."""
    ref = _ref()
    ref.handle(0, [_claim(0, 0, 3.0, -1.0)], LIVE)
    i, j = ref.field.grid.index(3.0, -1.0)
    assert ref.maps.B[j, i]
    inside, edge, outside = ref.handle(1, [_req(0, 1, 3.1, -0.9), _req(0, 2, 3.5, -1.0),
                                           _req(0, 3, 3.0, -2.0)], LIVE)
    for r in (inside, edge):
        assert r.blocked and r.r == 0.0 and r.gx == 0.0 and r.gy == 0.0
    assert not outside.blocked and outside.r > 0.1 and outside.gy > 0.1
    assert ref.counts["blocked_samples"] == 2
    assert ref.maps.C.sum() == 3  # blocked samples are still samples


def test_coordination_off_counts_hotspots_without_blocking() -> None:
    """Coordination off: claims still validated, but no BLOCK, no B disc, no pheromone cue."""
    ref = _ref("run.coordination=false")
    out = ref.handle(0, [_claim(0, 0, 3.0, -1.0)], LIVE)
    assert out == [] and ref.hotspots_found == 1 and not ref.maps.B.any()
    a, b = ref.handle(1, [_req(0, 1, 3.0, -1.0), _req(1, 1, 3.0, -1.0)], LIVE)
    assert a.r > 0.9 and not a.blocked
    assert b.pheromone == 0.0 and (b.pgx, b.pgy) == (0.0, 0.0)
    assert ref.maps.P.max() == 2.0  # P is still kept, for the record


def test_pheromone_cue_with_coordination() -> None:
    """The response carries the pheromone already at the cell and its gradient."""
    ref = _ref()
    g = ref.field.grid
    ref.handle(0, [_req(0, 0, *g.center(20, 20)), _req(0, 1, *g.center(21, 20))], LIVE)
    for t in range(10):
        ref.end_tick(t)
    (r,) = ref.handle(10, [_req(1, 0, *g.center(20, 20))], LIVE)
    assert r.pheromone == pytest.approx(0.995**10)
    assert r.pgx == pytest.approx(0.995**10 / 0.4)  # (P[20, 21] - P[20, 19]) / (2 dx)
    assert r.pgy == 0.0
    assert ref.maps.P[20, 20] == pytest.approx(1 + 0.995**10)  # deposited after answering


def test_stop_all_after_four_hotspots() -> None:
    """The fourth validated hotspot sends STOP_ALL to every live robot, once."""
    ref = _ref()
    claims = [_claim(k % 3, k, x, y) for k, (x, y) in enumerate(CENTRES)]
    ref.handle(0, claims[:3], LIVE)
    assert ref.stop_reason == ""
    out = ref.handle(7, [claims[3]], [0, 2])
    stops = [r for r in out if isinstance(r, StopAll)]
    assert [s.robot for s in stops] == [0, 2]
    assert all(s.hotspots == 4 and s.reason == "all_hotspots" for s in stops)
    assert ref.stop_reason == "all_hotspots" and ref.stop_tick == 7
    assert not any(isinstance(r, StopAll) for r in ref.handle(8, [], [0, 2]))


def test_dead_robot_gets_no_reply() -> None:
    """A request from a robot no longer live is recorded but not answered."""
    ref = _ref()
    assert ref.handle(0, [_req(1, 0, 0.0, 0.0)], [0, 2]) == []
    assert ref.maps.samples == 1


def _script(ref: Referee) -> list[list[object]]:
    """A fixed little mission: samples, telemetry, claims, over 30 ticks."""
    rng = np.random.default_rng(0)
    out = []
    for t in range(30):
        msgs: list[SampleRequest | Bullseye | Telemetry] = []
        for robot in LIVE:
            x, y = rng.uniform(-4.5, 4.5, size=2)
            msgs.append(_req(robot, t, float(x), float(y), t))
            msgs.append(Telemetry(robot=robot, tick=t, seq=t, x=float(x), y=float(y),
                                  theta=0.1, mode="EXPLORE", neff=100.0,
                                  particles=[float(x), float(y)] * 3))
        if t % 10 == 5:
            cx, cy = ref.field.centres_m[t // 10]
            msgs.append(_claim(0, 100 + t, float(cx) + 0.1, float(cy)))
        out.append(ref.handle(t, msgs, LIVE))
        ref.end_tick(t)
    return out


def test_determinism_with_noise() -> None:
    """Same config, seed and inputs -> identical replies and maps; another seed differs."""
    a, b, c = (_ref(seed=s, exact=False) for s in (3, 3, 4))
    ra, rb, rc = _script(a), _script(b), _script(c)
    assert ra == rb
    assert np.array_equal(a.maps.P, b.maps.P) and np.array_equal(a.field.R, b.field.R)
    assert ra != rc


def test_field_seed_pins_the_field() -> None:
    """supervisor.field_seed >= 0 gives one field for every run seed."""
    a = _ref("supervisor.field_seed=7", seed=1, exact=False)
    b = _ref("supervisor.field_seed=7", seed=2, exact=False)
    assert np.array_equal(a.field.R, b.field.R)


def test_save_and_evaluate(tmp_path: Path) -> None:
    """save() writes the run files; evaluate_run() turns them into results blocks."""
    cfg = load_config(overrides=list(EXACT))
    (tmp_path / "config.toml").write_text(cfg.to_toml(), encoding="utf-8")
    ref = Referee(cfg, 4)
    _script(ref)
    ref.save(tmp_path)
    ticks = np.arange(30)
    # truth: every estimate off by 0.3 m in x, robot 2 dead from tick 20
    with np.load(tmp_path / "telemetry.npz") as tel:
        tx = np.full((3, 30), np.nan)
        ty = np.full((3, 30), np.nan)
        tx[tel["robot"], tel["tick"]] = tel["x"] + 0.3
        ty[tel["robot"], tel["tick"]] = tel["y"]
        assert tel["mode"].tolist() == [0] * 90
    tx[2, 20:] = ty[2, 20:] = np.nan
    np.savez(tmp_path / "trajectories_true.npz", ticks=ticks, x=tx, y=ty,
             theta=np.zeros_like(tx))
    res = evaluate_run(tmp_path)
    m, loc = res["metrics"], res["localisation"]
    assert m["samples"] == 90 and res["hotspots_found"] == 3
    assert m["covered_cells"] == int(ref.maps.V.sum())
    assert m["redundancy"] == pytest.approx(1 - m["covered_cells"] / 90)
    assert m["blocked_fraction"] == pytest.approx(ref.maps.B.mean())
    assert loc["mae_m"] == pytest.approx(0.3) and loc["max_m"] == pytest.approx(0.3)
    assert loc["per_robot"]["2"]["samples"] == 20
    assert res["time_to_stop_all_s"] is None
    expected_keys = {"world_coverage", "blob_recall", "precision", "f1", "accuracy",
                     "blobs_detected", "redundancy", "visit_entropy", "blocked_fraction",
                     "blob_cells", "blob_cells_covered", "covered_cells", "samples"}
    assert set(m) == expected_keys
    json.dumps(res)  # plain JSON types only
    hot = json.loads((tmp_path / "hotspots.json").read_text())
    assert [v["tick"] for v in hot["validated"]] == [5, 15, 25]
    with np.load(tmp_path / "maps.npz") as maps:
        assert np.array_equal(maps["mask"], blob_coverage_mask(tmp_path))
        assert set(np.unique(maps["mask"])) <= {-1, 0, 1, 2}
    with np.load(tmp_path / "particles.npz") as p, np.load(tmp_path / "telemetry.npz") as tel:
        assert p["px"].shape == p["py"].shape == (90, 3)
        assert p["robot"].tolist() == LIVE * 30
        assert np.array_equal(p["px"][:, 0], tel["x"]) and np.array_equal(p["py"][:, 2], tel["y"])


def test_evaluate_without_telemetry_gives_null_localisation(tmp_path: Path) -> None:
    """localisation 'none': no samples, no telemetry -> recall 0 and null localisation."""
    cfg = load_config(overrides=["run.localisation=none"])
    (tmp_path / "config.toml").write_text(cfg.to_toml(), encoding="utf-8")
    ref = Referee(cfg, 1)
    ref.handle(0, [], LIVE)
    ref.save(tmp_path)
    np.savez(tmp_path / "trajectories_true.npz", ticks=np.arange(3), x=np.zeros((3, 3)),
             y=np.zeros((3, 3)), theta=np.zeros((3, 3)))
    res = evaluate_run(tmp_path)
    assert res["metrics"]["samples"] == 0 and res["metrics"]["blob_recall"] == 0.0
    assert res["metrics"]["precision"] is None
    assert res["localisation"]["mae_m"] is None and res["localisation"]["per_robot"] == {}


def test_time_to_stop_all(tmp_path: Path) -> None:
    """time_to_stop_all_s = STOP_ALL tick x period."""
    cfg = load_config(overrides=list(EXACT))
    ref = Referee(cfg, 1)
    ref.handle(11125, [_claim(0, k, x, y) for k, (x, y) in enumerate(CENTRES)], LIVE)
    ref.save(tmp_path)
    (tmp_path / "config.toml").write_text(cfg.to_toml(), encoding="utf-8")
    assert evaluate_run(tmp_path)["time_to_stop_all_s"] == pytest.approx(356.0)
