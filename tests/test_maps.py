"""The dashboard's score maps: screened in float32, exact near their top (app.maps.score_map).

The screen's margin (maps.SCREEN_MARGIN) is what its float64 re-check covers: the float32 error
measured here on every sample operator's maps, both arms, stays inside it, and the map's best at
every α is the float64 map's."""

import numpy as np
import pytest

from app import logs, maps, pattern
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
        xs, ys, parts = maps.score_map(score, rng_, theta, 40)
        _, _, bases = maps.xy_bases(rng_, theta, 40)
        exact = score.parts(bases).reshape(parts.shape)
        assert parts.shape == (40, 40, 2) and np.array_equal(xs, np.linspace(*rng_.x, 40))
        exact_cells = np.all(np.abs(parts - exact) < 1e-9, axis=2)
        assert 0 < exact_cells.sum() < exact_cells.size, name  # a top re-scored, the rest screened
        np.testing.assert_allclose(maps.score_map(score, rng_, theta, 40, screen=False)[2], exact, rtol=0, atol=1e-9)
        assert np.abs(parts - exact).max() < maps.SCREEN_MARGIN, name
        for alpha in (*maps.SCREEN_ALPHAS, 0.33):
            S, S_exact = parts[..., 0] + alpha * parts[..., 1], exact[..., 0] + alpha * exact[..., 1]
            best = np.unravel_index(np.argmax(S), S.shape)
            assert exact_cells[best] and S[best] == pytest.approx(S_exact.max(), abs=1e-9), (name, alpha)
