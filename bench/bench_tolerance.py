"""The tolerance of every sample operator's placements, checked: the answer (both arms and the
pair, as `baseplace optimize --answer-only` gives it), then the exact score at 16 points on each
reported disk's edge and at both ends of its Θ interval, against (1 − level) · the score.

Prints per operator, arm and level the radius, the Θ interval, the ellipse, what limited it and
the smallest score on the edge over the threshold (≥ 1 passes), and the tolerance's own time.

Run: python bench/bench_tolerance.py [operator_a ...]
"""

import sys

import numpy as np

from app import logs, pattern, pipeline
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import Settings
from app.simulate import SAMPLE_OPERATORS

EDGE_POINTS = 16


def check(score, t) -> float:
    """min over the disk's edge and the Θ ends of score / threshold."""
    a = np.linspace(0.0, 2 * np.pi, EDGE_POINTS, endpoint=False)
    x, y, th = t.base
    pts = np.column_stack([x + t.radius_m * np.cos(a), y + t.radius_m * np.sin(a), np.full(len(a), th)])
    pts = np.vstack([pts, [[x, y, t.theta_rad[0]], [x, y, t.theta_rad[1]]]])
    return float((score(pts) / t.threshold).min())


def main() -> None:
    ops = sys.argv[1:] or [op.name for op in SAMPLE_OPERATORS]
    settings = Settings()
    worst = np.inf
    for op in ops:
        train = logs.load(SAMPLE_LOGS / op / "train")
        trajs = {arm: train.arm(arm) for arm in ("left", "right")}
        pats = {arm: (pattern.analyze(t.positions, t.rotations, settings.workspace), None) for arm, t in trajs.items()}
        placement = pipeline.optimize(pats, trajs, settings, surrogates=False)
        for arm, r in placement.arms.items():
            score = Scorer(pats[arm][0], settings)
            for t in r.tolerance:
                ratio = check(score, t)
                worst = min(worst, ratio)
                e = t.ellipse
                print(f"{op} {arm} {t.level:.0%}: radius {t.radius_m * 100:.2f} cm, Θ {t.theta_deg[0]:.1f}° … "
                      f"{t.theta_deg[1]:.1f}°, ellipse {e.semi_axes_m[0] * 100:.2f} × {e.semi_axes_m[1] * 100:.2f} cm "
                      f"at {np.degrees(e.angle_rad):.0f}°; edge / threshold ≥ {ratio:.5f} "
                      f"({r.timings_s['tolerance']:.2f} s for all levels)")
        p = placement.pair
        if p is not None and p.feasible:
            for arm, ts in p.tolerance.items():
                score = Scorer(pats[arm][0], settings)
                for t in ts:
                    ratio = check(score, t) if t.radius_m > 0 else float("nan")
                    worst = min(worst, ratio) if t.radius_m > 0 else worst
                    print(f"{op} pair {arm} {t.level:.0%}: radius {t.radius_m * 100:.2f} cm (limited by "
                          f"{t.limited_by}), Θ {t.theta_deg[0]:.1f}° … {t.theta_deg[1]:.1f}°; edge / threshold "
                          f"{ratio:.5f}")
            print(f"{op} pair: tolerance {p.timings_s['tolerance']:.2f} s; minimum clearance at the marks "
                  f"{p.clearance['min_clearance_m'] * 100:.2f} cm")
    print(f"smallest edge / threshold: {worst:.5f} ({'passes' if worst >= 1 else 'FAILS'})")


if __name__ == "__main__":
    main()
