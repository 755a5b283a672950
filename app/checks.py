"""Plausibility checks that speak up: a placement shown to clinical staff must not be the
confident answer to a wrong question.

``recording_warnings`` looks at a recording placed in the world frame (at load);
``result_warnings`` at one arm's optimisation. Both return plain sentences, which the CLI
prints on stderr, the dashboard shows as notifications, and result.json (``warnings``) and
report.html (a "Warnings" box at the top) record. Duck-typed on the recording and result
objects, so this module imports neither the readers nor the optimiser.
"""

from __future__ import annotations

import numpy as np

from app import frames

MIN_REACHABILITY = 0.90  # below this share of reachable representative poses, say so


def recording_warnings(rec) -> list[str]:
    """Signs that a placed recording is not in the world frame (z up, left arm from +y)."""
    if not rec.arms:
        return []
    out = []
    if rec.estimate is not None and rec.estimate.ambiguous:
        out.append(f"{rec.source}: the recording frame could not be estimated ("
                   + "; ".join(rec.estimate.reasons) + "); its own orientation is kept. Check the placement, "
                   "or give the frame (--frame camera, --rotate, --transform)")
    stats = frames.approach(rec.arms)
    up = np.array([0.0, 0.0, 1.0])
    pooled = np.concatenate([t.rotations[:, :, 2] for t in rec.arms.values()]).mean(axis=0)
    hint = "try --frame auto" if rec.frame == "world" else "check the frame options"
    if pooled @ up > 0:
        out.append(f"{rec.source}: the tools' approach axes point upward on average (the shafts would come from "
                   f"below the patient): the recording looks like a camera-frame log: {hint}")
    y, side = frames.side_axis(stats, up)
    if y is not None and side >= frames.MIN_SIDE_SEPARATION_DEG and y[1] < 0:
        which = "the left arm enters from the right (−y) side" if "left" in stats else \
            "the right arm enters from the left (+y) side"
        out.append(f"{rec.source}: {which}, judged by where its shafts come from: the recording looks like a "
                   f"camera-frame log, or the arms are swapped: {hint} (or check --arm-map)")
    return out


def range_limit_warnings(arm: str, pose, settings, what: str = "the optimum's") -> list[str]:
    """A base (a BasePose or ScoredBase) within one grid step of a limit of the arm's range."""
    out = []
    rng_ = settings.ranges[arm]
    for key, name, fmt, (lo, hi) in (("x", "X", "{:.3f} m", rng_.x), ("y", "Y", "{:.3f} m", rng_.y),
                                     ("theta_deg", "Θ", "{:.1f}°", rng_.theta_deg)):
        step = (hi - lo) / (settings.grid - 1)
        v = float(getattr(pose, key))
        for side, limit in (("lower", lo), ("upper", hi)):
            if abs(v - limit) <= step * (1 + 1e-9):  # within one grid step
                out.append(f"{arm} arm: {what} {name} ({fmt.format(v)}) is at the {side} limit of its range "
                           f"({fmt.format(lo)} … {fmt.format(hi)}): the best placement may lie beyond it; widen "
                           f"ranges.{arm}.{key} in the settings")
    return out


def result_warnings(arm: str, result, settings) -> list[str]:
    """Low reachability, an optimum on a range limit, and improvements that mean nothing.

    result: an :class:`app.arm_result.ArmResult`; settings: the :class:`app.settings.Settings`
    it was computed with (its base range and grid step).
    """
    out = []
    reach = {"training": float(result.reachability)}
    if result.random is not None and "reachability" in result.random:
        reach["test"] = float(result.random["reachability"])
    for task, r in reach.items():
        if r < MIN_REACHABILITY:
            out.append(f"{arm} arm: only {r:.0%} of the working-pattern poses of the {task} recording are reachable "
                       f"at the optimum (less than {MIN_REACHABILITY:.0%}): the placement is not trustworthy; check "
                       "the recording frame and the base range")
    out += range_limit_warnings(arm, result.refined, settings)
    if result.random is not None and min(reach.values()) < MIN_REACHABILITY:
        out.append(f"{arm} arm: the improvement over random placement ({result.random['improvement_pct']:+.1f} %) "
                   f"is not meaningful while only {min(reach.values()):.0%} of the poses are reachable")
    return out
