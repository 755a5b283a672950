"""The dashboard's score maps: screened in float32, exact near their top (app.maps.score_map),
and updated from the map of another box by the poses that left and entered.

The screen's margin (maps.SCREEN_MARGIN) is what its float64 re-check covers: the float32 error
measured here on every sample operator's maps, both arms, stays inside it, and the map's best at
every α is the float64 map's, updated or not."""

import numpy as np
import pytest

from app import logs, maps, pattern
from app.pattern import Workspace
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import Settings


@pytest.fixture(scope="module")
def scorers():
    s = Settings()
    out = []
    for op in ("operator_a", "operator_b", "operator_c", "operator_d"):
        rec = logs.load(SAMPLE_LOGS / op / "train")
        for arm in ("left", "right"):
            tr = rec.arm(arm)
            wp = pattern.analyze(tr.positions, tr.rotations, s.workspace, durations=tr.durations())
            out.append((f"{op} {arm}", Scorer(wp, s, arm), s.ranges[arm]))
    return out


def test_the_float32_error_stays_inside_the_screens_margin(scorers):
    worst, flipped, n = 0.0, 0, 0
    for name, score, rng_ in scorers:
        _, _, bases = maps.xy_bases(rng_, rng_.center[2], 60)
        exact, screened = score.parts(bases), score.parts(bases, dtype=np.float32)
        assert screened.dtype == np.float64 and exact.max() > 300
        err = np.abs(screened - exact).max(axis=1)
        assert np.quantile(err, 0.99) < 1e-4, name  # rounding: ~3e-5 on scores of hundreds
        worst, flipped, n = max(worst, err.max()), flipped + int((err > 1e-3).sum()), n + len(err)
    # Beyond rounding, a pose at a joint limit can be reachable in one precision and not the
    # other (one base in 28,800 here, 1.03): the margin holds one such pose (up to 3) at a base.
    assert worst < maps.SCREEN_MARGIN and flipped <= n // 1000, (worst, flipped)


def test_a_screened_map_is_exact_at_its_top_for_every_alpha(scorers):
    for name, score, rng_ in scorers[::3]:
        theta = rng_.center[2]
        m = maps.score_map(score, rng_, theta, 40)
        xs, parts = m.xs, m.parts
        _, _, bases = maps.xy_bases(rng_, theta, 40)
        exact = score.parts(bases).reshape(parts.shape)
        assert parts.shape == (40, 40, 2) and np.array_equal(xs, np.linspace(*rng_.x, 40))
        exact_cells = np.all(np.abs(parts - exact) < 1e-9, axis=2)
        assert 0 < exact_cells.sum() < exact_cells.size, name  # a top re-scored, the rest screened
        assert np.array_equal(m.exact, exact_cells), name  # the map knows which
        np.testing.assert_allclose(maps.score_map(score, rng_, theta, 40, screen=False).parts, exact, rtol=0, atol=1e-9)
        assert np.abs(parts - exact).max() < maps.SCREEN_MARGIN, name
        for alpha in (*maps.SCREEN_ALPHAS, 0.33):
            S, S_exact = parts[..., 0] + alpha * parts[..., 1], exact[..., 0] + alpha * exact[..., 1]
            best = np.unravel_index(np.argmax(S), S.shape)
            assert exact_cells[best] and S[best] == pytest.approx(S_exact.max(), abs=1e-9), (name, alpha)


def assert_exact_at_its_top(m, exact, what):
    """m: a ScoreMap; exact (R, R, 2): the float64 map, scored whole."""
    cells = np.all(np.abs(m.parts - exact) < 1e-9, axis=2)
    assert np.all(cells[m.exact]), what  # where it says float64, it is
    assert np.abs(m.parts - exact).max() < maps.SCREEN_MARGIN, what
    for alpha in (*maps.SCREEN_ALPHAS, 0.33):
        S, S_exact = m.parts[..., 0] + alpha * m.parts[..., 1], exact[..., 0] + alpha * exact[..., 1]
        best = np.unravel_index(np.argmax(S), S.shape)
        assert m.exact[best] and S[best] == pytest.approx(S_exact.max(), abs=1e-9), (what, alpha)


@pytest.mark.parametrize("weighting", ["voxel", "time"])
def test_a_map_updated_to_another_box_is_the_map_of_that_box(weighting):
    s = Settings().replace(weighting=weighting)
    tr = logs.load(SAMPLE_LOGS / "operator_b" / "train").arm("left")
    rng_ = s.ranges["left"]
    theta = rng_.center[2]
    boxes = [Workspace(), Workspace(size=(0.22, 0.1, 0.1)), Workspace(size=(0.24, 0.08, 0.1)),
             Workspace(center=(0.02, 0.0, 0.0), size=(0.24, 0.08, 0.1)), Workspace(center=(0.0, 0.0, -0.02)),
             Workspace(center=(0.0, 0.0, -0.02), size=(0.2, 0.1, 0.12))]
    wp = pattern.analyze(tr.positions, tr.rotations, boxes[0], durations=tr.durations())
    m = maps.score_map(Scorer(wp, s, "left"), rng_, theta, 40)
    updated, scales = 0, set()
    for ws in boxes[1:]:
        wp = pattern.analyze(tr.positions, tr.rotations, ws, durations=tr.durations(), reuse=wp)
        score = Scorer(wp, s, "left")
        change = maps.pose_change(m.score, score)
        if change is not None:  # an update, not a whole scoring
            left, entered, scale = change
            assert 0 < len(left) + len(entered) < len(wp.rep_visited) / 2, ws
            assert scale == 1.0 or weighting == "time", ws
            scales.add(scale)
            updated += 1
        m = maps.score_map(score, rng_, theta, 40, previous=m)
        _, _, bases = maps.xy_bases(rng_, theta, 40)
        assert_exact_at_its_top(m, score.parts(bases).reshape(m.parts.shape), f"{weighting}, {ws}")
    assert updated >= 3  # the box moving in z by a fifth of it is scored whole
    assert weighting == "voxel" or len(scales) > 1  # time: visited voxels that left rescale the rest


def test_a_map_is_scored_whole_where_the_poses_are_not_the_previous_maps():
    s = Settings()
    tr = logs.load(SAMPLE_LOGS / "operator_a" / "train").arm("right")
    wp = pattern.analyze(tr.positions, tr.rotations, Workspace())
    score = Scorer(wp, s, "right")
    other_voxel = Scorer(pattern.analyze(tr.positions, tr.rotations, Workspace(voxel=0.025)), s, "right")
    other_seed = Scorer(pattern.analyze(tr.positions, tr.rotations, Workspace(size=(0.22, 0.1, 0.1)), seed=1), s,
                        "right")
    higher = Scorer(wp, s.replace(base_z=s.base_z + 0.01), "right")
    for after in (other_voxel, other_seed, higher):
        assert maps.pose_change(score, after) is None
    grown = Scorer(pattern.analyze(tr.positions, tr.rotations, Workspace(size=(0.2, 0.3, 0.3)), reuse=wp), s, "right")
    assert maps.pose_change(score, grown) is None  # more than half of it new: cheaper scored whole
