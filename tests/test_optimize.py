"""Optimisation on small, fast configurations that still assert real things."""

import json

import numpy as np
import pytest

from app import arm_result, cli, logs, mlp, optimize, pattern, scoring, surrogates
from app.arm_model import ArmModel
from app.base_pose import BasePose, ScoredBase
from app.grid import grid_bases, refine
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import BaseRange, Settings

SMALL = dict(samples=600, grid=12, mlp_epochs=15, svr_max_train=300, n_random=60, contour_resolution=12)


@pytest.fixture(scope="module")
def patterns():
    rec = logs.load(SAMPLE_LOGS / "operator_b" / "train")
    test = logs.load(SAMPLE_LOGS / "operator_b" / "test", frame_of=rec)
    tr, te = rec.arm("left"), test.arm("left")
    return pattern.analyze(tr.positions, tr.rotations), pattern.analyze(te.positions, te.rotations)


def test_optimum_refinement_ranges_and_validation(patterns):
    wp, wpt = patterns
    s = Settings(**SMALL)
    stages = []
    r = optimize.optimize_arm("left", wp, s, wpt, progress=lambda p: stages.append((p.label, p.fraction)))
    rng_ = s.ranges["left"]
    for pose in (r.optimum, r.refined, r.grid_exact_best):
        assert rng_.x[0] <= pose.x <= rng_.x[1]
        assert rng_.y[0] <= pose.y <= rng_.y[1]
        assert rng_.theta_deg[0] - 1e-9 <= pose.theta_deg <= rng_.theta_deg[1] + 1e-9
    assert r.refined.exact >= r.optimum.exact
    assert r.refined.exact >= r.grid_exact_best.exact  # refinement also starts from the exact grid best
    # the exact score at the reported optimum is what the scorer says
    again = Scorer(wp, s)(np.array([[r.refined.x, r.refined.y, np.radians(r.refined.theta_deg)]]))
    assert again[0] == pytest.approx(r.refined.exact, rel=1e-12)
    assert set(r.regressors) == {"lasso", "svr", "mlp"}
    assert r.regressors["lasso"]["rmse"] > r.regressors[r.best_model]["rmse"]
    assert r.random["n"] == 60 and r.random["optimum_exact"] > r.random["mean"]
    assert 0 <= r.random["optimum_percentile"] <= 100
    assert r.contour["exact"].shape == (12, 12)
    assert stages[-1] == ("left: done", 1.0)
    assert any(st == "left: sampling scores" for st, _ in stages)


@pytest.mark.slow
def test_reproducible_with_a_seed(patterns):
    wp, _ = patterns
    s = Settings(**SMALL, seed=3)
    a = optimize.optimize_arm("left", wp, s)
    b = optimize.optimize_arm("left", wp, s)
    flat_a, flat_b = _flat(a.to_dict()), _flat(b.to_dict())
    assert flat_a.keys() == flat_b.keys()
    for key, va in flat_a.items():  # computed floats: equal to rounding, never bit for bit
        assert flat_b[key] == (pytest.approx(va, rel=1e-9, abs=1e-12) if isinstance(va, float) else va), key


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def test_cancel_stops_the_work(patterns):
    wp, _ = patterns
    from app.errors import Cancelled

    with pytest.raises(Cancelled):
        optimize.optimize_arm("left", wp, Settings(**SMALL), cancel=lambda: True)


def test_refine_never_gets_worse_and_stays_inside():
    r = BaseRange(x=(0, 1), y=(0, 1), theta_deg=(0, 90))

    def score(b):  # peak just outside the range corner
        return -np.sum((b - np.array([1.2, 0.5, 0.3])) ** 2, axis=1)

    start = np.array([0.9, 0.4, 0.2])
    best, val = refine(score, start, r, grid=10)
    assert val >= score(start[None])[0]
    assert best[0] <= 1.0 and best[0] == pytest.approx(1.0)


@pytest.mark.slow
def test_cli_optimize_writes_results_that_round_trip(tmp_path):
    out = tmp_path / "out"
    settings = tmp_path / "small.json"
    settings.write_text(json.dumps(Settings(**SMALL).to_dict()))
    rc = cli.main(["optimize", str(SAMPLE_LOGS / "operator_a" / "train"), "--test",
                   str(SAMPLE_LOGS / "operator_a" / "test"), "--arm", "both", "--settings", str(settings),
                   "--alpha", "0.3", "--out", str(out)])
    assert rc == 0
    data = json.loads((out / "result.json").read_text())
    for arm in ("left", "right"):
        a = data["arms"][arm]
        assert set(a["optimum"]) >= {"x", "y", "theta_deg", "predicted", "exact"}
        assert set(a["refined"]) >= {"x", "y", "theta_deg", "exact"}
        assert set(a["random"]) >= {"n", "mean", "sd", "optimum_percentile", "improvement_pct"}
        assert set(a["regressors"]) == {"lasso", "svr", "mlp"} and "reachability" in a
        assert (out / f"contour_{arm}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        # Every result names the arm and instrument it was scored for, the default included.
        assert ArmModel.from_dict(a["model"]) == ArmModel.classic()
        assert data["recommendation"]["models"][arm] == "Classic PSM + LARGE_NEEDLE_DRIVER 400006"
    assert data["timings_s"]["total"] > 0
    s = Settings.load(out / "result.json")
    assert s.alpha == 0.3 and s == Settings(**SMALL).replace(alpha=0.3)
    html = (out / "report.html").read_text()
    assert "<b>Left arm</b> (Classic PSM + LARGE_NEEDLE_DRIVER 400006): put the remote centre" in html
    assert "data:image/png;base64" in html and "Table II" in html
    assert "Scored for both arms: Classic PSM + LARGE_NEEDLE_DRIVER 400006." in html  # the set-up sheet says it
    assert "Set-up sheet" in html and s.digest() in html and "Signature" in html
    for arm in ("left", "right"):  # each arm's tolerance and the pair's, one per level
        assert [t["level"] for t in data["arms"][arm]["tolerance"]] == list(s.tolerance_levels)
        assert [t["level"] for t in data["pair"]["tolerance"][arm]] == list(s.tolerance_levels)
        assert "Tolerance: " in html
    assert "Replay of the recorded motion" in html and "alt='right replay'" in html
    for arm in ("left", "right"):
        rep = data["replay"][arm]
        assert set(rep) == {"range centre", "optimum"}
        # At the placement recommended: both arms together (the single-arm optima collide),
        # robust to the default cart error.
        assert data["pair"]["feasible"] and data["pair"]["unconstrained"]["violations"]
        assert data["recommendation"]["kind"] == "robust pair"
        assert rep["optimum"]["base"]["x"] == pytest.approx(data["recommendation"]["bases"][arm]["x"])
        assert data["recommendation"]["bases"][arm]["x"] == pytest.approx(data["pair"]["robust"]["bases"][arm]["x"])
        assert 0 <= rep["optimum"]["near_limit_share"] <= 1 and rep["optimum"]["samples"] == 18900


@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "not valid JSON"),
        (json.dumps({"alpha": 2.0}), r"alpha must be in \[0, 1\]"),
        (json.dumps({"alhpa": 0.2}), "unknown key"),
        (json.dumps({"ranges": {"left": {"x": [0.1, 0.0], "y": [0, 1], "theta_deg": [0, 1]}}}), "low < high"),
        (json.dumps({"ranges": {"middle": {"x": [0, 1], "y": [0, 1], "theta_deg": [0, 1]}}}), "unknown arm"),
        (json.dumps({"samples": "many"}), "samples must be an integer"),
        (json.dumps([1, 2]), "JSON object"),
        (json.dumps({"weighting": "visits"}), "weighting must be one of 'voxel', 'time'"),
    ],
)
def test_bad_settings_files(tmp_path, content, message):
    f = tmp_path / "s.json"
    f.write_text(content)
    with pytest.raises(ValueError, match=message):
        Settings.load(f)
    assert cli.main(["optimize", str(SAMPLE_LOGS / "operator_a" / "test"), "--settings", str(f),
                     "--out", str(tmp_path / "o")]) == 2


def test_default_ranges_mirror_and_reach_the_workspace_at_the_centre(patterns):
    s = Settings()
    L, R = s.ranges["left"], s.ranges["right"]
    assert L.x == R.x and L.y == (-R.y[1], -R.y[0])
    assert (180 - L.theta_deg[1], 180 - L.theta_deg[0]) == R.theta_deg
    assert L.theta_deg[1] - L.theta_deg[0] == 60
    wp, _ = patterns
    from app import scoring

    assert scoring.reachability(L.center, wp.rep_positions, wp.rep_rotations, s.base_z) > 0.97


@pytest.mark.slow
def test_every_sample_operator_and_arm_beats_random_placement():
    from app import simulate

    s = Settings(**{**SMALL, "n_random": 200})
    for op in simulate.SAMPLE_OPERATORS:
        train = logs.load(SAMPLE_LOGS / op.name / "train")
        test = logs.load(SAMPLE_LOGS / op.name / "test", frame_of=train)
        for arm in ("left", "right"):
            tr, te = train.arm(arm), test.arm(arm)
            wp = pattern.analyze(tr.positions, tr.rotations)
            wpt = pattern.analyze(te.positions, te.rotations)
            r = optimize.optimize_arm(arm, wp, s, wpt)
            assert r.random["optimum_exact"] > r.random["mean"], (op.name, arm, r.random)


def test_mlp_training_caps_torch_threads():
    """torch beside the numba kernels must not oversubscribe the cores."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(4)
    try:
        X = np.random.default_rng(0).uniform(-1, 1, (300, 3))
        surrogates.TorchMLPRegressor(hidden=(8,), epochs=2).fit(X, X.sum(axis=1))
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)  # the rest of the suite keeps its own setting


def test_the_mlps_hand_written_steps_are_autograd_and_torch_adam():
    """The training writes out backprop and Adam for speed: the same seed, batches and
    learning-rate schedule through autograd and torch.optim.Adam give the same net."""
    import torch

    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, (300, 3))  # 300 samples in batches of 64: the last batch is short
    Y = np.column_stack([np.sin(3 * X).sum(axis=1), np.maximum(X[:, 0], X[:, 1])])
    mine = surrogates.mlp(hidden=(16, 24), lr=1e-2, epochs=6, batch=64, random_state=3).fit(X, Y).regressor_

    torch.manual_seed(3)
    Z = (Y - Y.mean(axis=0)) / Y.std(axis=0)
    net = mlp.relu_net(3, (16, 24), 2)
    init = [p.detach().clone() for p in net.parameters()]
    Xt, Zt = torch.as_tensor(X, dtype=torch.float32), torch.as_tensor(Z, dtype=torch.float32)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    total = 6 * 5
    warm = max(1, total // 20)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: min(1.0, (k + 1) / warm) * 0.5 * (1.0 + np.cos(np.pi * min(k, total) / total)))
    gen = torch.Generator().manual_seed(3)
    for _ in range(6):
        perm = torch.randperm(len(X), generator=gen)
        for start in range(0, len(X), 64):
            idx = perm[start : start + 64]
            opt.zero_grad()
            torch.nn.functional.mse_loss(net(Xt[idx]), Zt[idx]).backward()
            opt.step()
            sched.step()
    for p_mine, p_ref in zip(mine.net_.parameters(), net.parameters()):
        np.testing.assert_allclose(p_mine.detach().numpy(), p_ref.detach().numpy(), rtol=0, atol=2e-5)
    moved = [(a.detach() - b).abs().max().item() for a, b in zip(mine.net_.parameters(), init)]
    assert min(moved) > 1e-3  # the comparison is of trained nets, not of two initialisations


@pytest.mark.slow
def test_the_exact_grid_optimum_at_any_alpha_is_one_argmax_away(patterns):
    wp, _ = patterns
    s = Settings(**SMALL)
    r = optimize.optimize_arm("left", wp, s)
    assert r.candidates.shape == (s.grid**3, 3)  # a small grid is scored whole
    at_own = r.grid_optimum(s.alpha)
    for key in ("x", "y", "theta_deg", "exact"):
        assert getattr(at_own, key) == pytest.approx(getattr(r.grid_exact_best, key), rel=1e-12, abs=1e-12)
    grid = grid_bases(s.ranges["left"], s.grid)
    for alpha in (0.0, 1.0):
        exact = Scorer(wp, s.replace(alpha=alpha))(grid)
        best = grid[int(np.argmax(exact))]
        got = r.grid_optimum(alpha)
        assert (got.x, got.y, np.radians(got.theta_deg)) == pytest.approx(tuple(best), abs=1e-12)
        assert got.exact == pytest.approx(exact.max(), rel=1e-9) and got.alpha == alpha


@pytest.mark.slow
def test_the_optimum_at_an_alpha_is_the_refined_one_at_its_own_and_the_exact_candidates_elsewhere(patterns):
    wp, _ = patterns
    r = optimize.answer_arm("left", wp, Settings(**SMALL))
    assert r.optimum_at(r.alpha) == r.refined
    other = r.optimum_at(0.0)
    assert other == r.grid_optimum(0.0) and other.exact >= Scorer(wp, Settings(**SMALL, alpha=0.0))(
        grid_bases(Settings(**SMALL).ranges["left"], 12)).max() - 1e-9
    stored = arm_result.ArmResult.from_dict("left", r.to_dict(), r.alpha)  # as a study stores it: no grid
    assert stored.optimum_at(0.0) == stored.refined


@pytest.mark.slow
def test_on_a_large_grid_the_exact_check_of_the_surrogates_candidates_finds_the_grid_optimum(patterns):
    """Beyond EXACT_FULL_GRID bases only the surrogate's candidates are scored exactly; with a
    deliberately weak surrogate (600 samples) they still hold the whole grid's optimum."""
    wp, _ = patterns
    s = Settings(**{**SMALL, "grid": 45})  # 91,125 bases
    r = optimize.optimize_arm("left", wp, s)
    assert len(r.candidates) < 0.5 * s.grid**3 and r.grid_exact_best.checked == len(r.candidates)
    grid = grid_bases(s.ranges["left"], s.grid)
    full = Scorer(wp, s).parts(grid)
    for alpha in (0.0, 0.5, 1.0):
        total = full[:, 0] + alpha * full[:, 1]
        assert r.grid_optimum(alpha).exact == pytest.approx(total.max(), rel=1e-12), alpha
    at_settings = full[:, 0] + s.alpha * full[:, 1]
    assert r.refined.exact >= at_settings.max() - 1e-9  # refined from the whole grid's best


def test_the_mlp_trains_the_same_in_a_child_process_and_can_be_cancelled_there():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (400, 3))
    Y = np.column_stack([np.sin(3 * X).sum(axis=1), X[:, 0] * X[:, 1]])
    here = surrogates.mlp(hidden=(8, 8), epochs=20, random_state=4).fit(X, Y)
    seen = []
    there = surrogates.mlp(hidden=(8, 8), epochs=20, random_state=4, subprocess=True).fit(X, Y, progress=seen.append)
    np.testing.assert_allclose(there.predict(X), here.predict(X), rtol=0, atol=1e-5)
    assert seen and seen[-1] == 1.0
    from app.errors import Cancelled

    with pytest.raises(Cancelled):
        surrogates.TorchMLPRegressor(hidden=(8,), epochs=10_000, subprocess=True).fit(X, Y, cancel=lambda: True)


@pytest.mark.slow
def test_both_arms_side_by_side_give_what_one_after_the_other_gives(patterns):
    wp, wpt = patterns
    s = Settings(**SMALL)
    alone = optimize.optimize_arm("left", wp, s, wpt)
    both = optimize.optimize_arms({"left": (wp, wpt), "right": (wp, None)}, s)
    assert list(both) == ["left", "right"]
    for key in ("x", "y", "theta_deg", "exact"):
        assert getattr(both["left"].refined, key) == pytest.approx(getattr(alone.refined, key), rel=1e-9, abs=1e-12)
    from app.errors import Cancelled

    with pytest.raises(Cancelled):
        optimize.optimize_arms({"left": (wp, wpt), "right": (wp, None)}, s, cancel=lambda: True)


@pytest.mark.slow
def test_the_answer_is_the_exact_optimum_without_surrogates_at_every_alpha(patterns):
    """On a grid small enough to score whole: the answer (a coarse exact grid, refined) is at
    least the whole grid's best at every α, and its candidates give that at once."""
    wp, _ = patterns
    s = Settings(**dict(SMALL, grid=20))
    grid = grid_bases(s.ranges["left"], s.grid)
    full = Scorer(wp, s).parts(grid)
    stages = []
    r = optimize.answer_arm("left", wp, s, progress=lambda p: stages.append(p.label))
    assert not r.surrogates and r.optimum is None and r.regressors == {} and r.random is None
    assert r.contour["predicted"] is None and r.contour["exact"].shape == (12, 12)
    assert r.to_dict()["surrogates"] is False
    again = Scorer(wp, s)(np.array([[r.refined.x, r.refined.y, np.radians(r.refined.theta_deg)]]))
    assert again[0] == pytest.approx(r.refined.exact, rel=1e-12)
    for a in (0.0, 0.25, 0.5, 0.75, 1.0):
        best = (full[:, 0] + a * full[:, 1]).max()
        assert r.grid_optimum(a).exact >= best - 1e-9, a
    assert r.refined.exact >= (full[:, 0] + s.alpha * full[:, 1]).max() - 1e-9
    # The candidates' parts are the exact scores of those bases.
    pick = np.random.default_rng(0).choice(len(r.candidates), 50, replace=False)
    np.testing.assert_allclose(Scorer(wp, s).parts(r.candidates[pick]), r.candidate_parts[pick],
                               rtol=1e-12, atol=1e-9)
    assert {"left: answer grid", "left: answer refinement"} <= set(stages)


@pytest.mark.slow
def test_the_surrogates_keep_the_answer_unless_they_beat_it(patterns):
    from dataclasses import replace

    wp, wpt = patterns
    s = Settings(**SMALL)
    answer = optimize.answer_arm("left", wp, s)
    r = optimize.optimize_arm("left", wp, s, wpt, answer=answer)
    assert r.surrogates and set(r.regressors) == {"lasso", "svr", "mlp"}
    own = optimize.optimize_arm("left", wp, s, wpt)  # the same run, without the answer
    if own.refined.exact <= answer.refined.exact + optimize.ANSWER_KEPT_WITHIN:
        assert r.refined == answer.refined  # kept as it was: the ghost does not move
    else:
        assert r.refined.exact == pytest.approx(own.refined.exact, rel=1e-12)
    # An answer far from the optimum (the range's corner) is replaced by the better base.
    corner = np.array(s.ranges["left"].lower)
    at_corner = float(Scorer(wp, s)(corner[None])[0])
    poor = replace(answer, refined=ScoredBase(BasePose.from_array(corner), at_corner, start="exact 12³ grid"))
    better = optimize.optimize_arm("left", wp, s, wpt, answer=poor)
    assert better.refined.exact > poor.refined.exact + optimize.ANSWER_KEPT_WITHIN
    assert better.refined.start != "exact 12³ grid"
    assert len(r.candidates) > len(answer.candidates)
    np.testing.assert_array_equal(r.candidates[: len(answer.candidates)], answer.candidates)
    for a in (0.0, 1.0):
        assert r.grid_optimum(a).exact >= answer.grid_optimum(a).exact


@pytest.mark.slow
def test_the_pipeline_gives_the_answer_first_then_the_surrogates(patterns):
    from app import pipeline

    wp, wpt = patterns
    s = Settings(**SMALL)
    seen = []

    def on_answer(placement):
        seen.append(placement)
        assert not placement.complete and not placement.arms["left"].surrogates

    done = pipeline.optimize({"left": (wp, wpt)}, {}, s, on_answer=on_answer)
    assert len(seen) == 1 and done.complete and done.arms["left"].surrogates
    assert done.arms["left"].refined.exact >= seen[0].arms["left"].refined.exact
    assert done.timings_s["total"] >= done.timings_s["answer"] > 0
    only = pipeline.optimize({"left": (wp, wpt)}, {}, s, surrogates=False)
    assert only.complete and not only.arms["left"].surrogates
    assert only.arms["left"].refined == pytest.approx(seen[0].arms["left"].refined)


@pytest.mark.slow
def test_time_weighting_scores_each_pose_by_its_share_of_the_recording():
    rec = logs.load(SAMPLE_LOGS / "operator_b" / "train")
    tr = rec.arm("left")
    wp = pattern.analyze(tr.positions, tr.rotations, durations=tr.durations())
    voxel, timed = Settings(**dict(SMALL, grid=10)), Settings(**dict(SMALL, grid=10), weighting="time")
    a, b = optimize.answer_arm("left", wp, voxel), optimize.answer_arm("left", wp, timed)
    w = wp.weights("time")
    assert not np.allclose(w, 1.0)
    for r, weights in ((a, None), (b, w)):
        parts = scoring.score_poses(r.refined.base.to_array(), wp.rep_positions, wp.rep_rotations, voxel.base_z)
        assert parts.final(wp.rep_visited, voxel.alpha, weights) == pytest.approx(r.refined.exact, rel=1e-9)
    # each optimum is the better one under its own weighting
    assert Scorer(wp, timed)(b.refined.base.to_array()[None])[0] >= \
        Scorer(wp, timed)(a.refined.base.to_array()[None])[0] - 1e-9
    assert b.to_dict()["refined"] != a.to_dict()["refined"]
