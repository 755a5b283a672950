"""Replay of a recorded motion on the PSM at one base: per sample, the joint values, how far
each joint is from its limits, the scores; and a summary of where and for how long the arm
is near its limits, too slow to follow, or unable to reach (pure functions, no dashboard).

A score is abstract; clinical staff understand "at this placement the wrist sits at its limit
for 40 % of the suturing". ``replay`` answers that for a trajectory (app.logs.Trajectory:
t (n,) [s], positions (n, 3) [m], rotations (n, 3, 3), world frame) at a base
(X [m], Y [m], Θ [rad]) and base height [m]; ``compare_replays`` sets two placements side
by side, e.g. the middle of the range against the optimum.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app import arm_model, scoring
from app import kinematics as kin
from app.arm_model import ArmModel
from app.base_pose import BasePose
from app.logs.recording import sample_weights

#: A joint within 10 % of its range of a limit: distance to the nearer limit < 0.1 · range,
#: i.e. its margin 1 − |q − q_mid| / half-range below 0.2.
NEAR_LIMIT_MARGIN = 0.2
#: The dVRK PSM's joint velocity limits [rad/s, rad/s, m/s, rad/s, rad/s, rad/s]: the
#: trajectory limits the dVRK sets for the PSM (jhu-dvrk/sawIntuitiveResearchKit,
#: core/components/code/mtsIntuitiveResearchKitPSM.cpp, mtsIntuitiveResearchKitPSM::Init,
#: ``m_trajectory_j.v_max``: 90°/s for outer yaw and pitch, 0.2 m/s for the insertion,
#: 3 × 360°/s for the roll and the wrist). They bound the dVRK's own joint moves; a recorded
#: motion needing more would be followed late.
VELOCITY_LIMITS = np.array([np.radians(90.0), np.radians(90.0), 0.2] + [np.radians(3 * 360.0)] * 3)
#: The tool point moving faster than this between two samples is a jump, not a motion: where
#: concatenated recordings meet, or a tracking glitch. No joint rate is taken across it.
JUMP_SPEED = 1.0  # m/s
LOW_PERCENTILE = 10.0  # default LM / AM threshold: this percentile of the optimum's replay
WORST_MOMENTS = 5
WORST_MOMENTS_APART_S = 1.0  # the worst moments are at least this far apart


@dataclass(frozen=True)
class Replay:
    """One trajectory replayed at one base; arrays over the n samples.

    q (n, 6) are the joint values ik gives (roll in (−π, π]); margins (n, 6) each joint's
    1 − |q − q_mid| / half-range (1 in the middle, 0 at a limit, < 0 beyond); min_margin and
    min_joint the smallest margin and its joint; joint_margin, lm, am and total (JM + LM + AM,
    0 where unreachable) the scores of :func:`app.scoring.score_poses`; velocity (n − 1, 6)
    the joint rates between consecutive samples [rad/s, m/s], the roll unwrapped, NaN where
    either sample is unreachable, the tool jumps (faster than JUMP_SPEED) or a new recording
    starts (trajectory.breaks); jumps counts those gaps; tilt the mount's R_tilt (None: upright);
    model the arm's app.arm_model.ArmModel.
    """

    t: np.ndarray
    base: tuple[float, float, float]
    base_z: float
    q: np.ndarray
    reachable: np.ndarray
    margins: np.ndarray
    min_margin: np.ndarray
    min_joint: np.ndarray
    joint_margin: np.ndarray
    lm: np.ndarray
    am: np.ndarray
    total: np.ndarray
    velocity: np.ndarray
    jumps: int
    tilt: np.ndarray | None = None
    breaks: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # the trajectory's (Trajectory.breaks)
    model: ArmModel = field(default_factory=arm_model.default)

    @property
    def parked(self) -> np.ndarray:
        """(n, 6) joint values to draw: q where reachable, else the middle of the model's range."""
        return np.where(self.reachable[:, None], self.q, self.model.q_mid)

    @property
    def near_limit(self) -> np.ndarray:
        """(n, 6) bool: reachable and the joint within 10 % of its range of a limit."""
        return self.reachable[:, None] & (self.margins < NEAR_LIMIT_MARGIN)

    def summary(self, lm_threshold: float | None = None, am_threshold: float | None = None) -> dict:
        """Shares of time, stretches, velocities and the worst moments (see README "Replay").

        The LM / AM thresholds default to the LOW_PERCENTILE of this replay's own reachable
        samples; compare_replays passes the optimum's, so both placements use the same ones.
        """
        w = sample_weights(self.t, self.breaks)
        total_time = float(w.sum())

        def share(mask) -> float:
            return float(w[mask].sum() / total_time) if total_time > 0 else 0.0

        ok = self.reachable
        lm_thr = float(_percentile(self.lm[ok]) if lm_threshold is None else lm_threshold)
        am_thr = float(_percentile(self.am[ok]) if am_threshold is None else am_threshold)
        near = self.near_limit
        any_near = near.any(axis=1)
        run, length = longest_run(any_near, w)
        valid = ~np.isnan(self.velocity).any(axis=1)
        over = np.abs(np.nan_to_num(self.velocity)) > VELOCITY_LIMITS
        n_valid = int(valid.sum())
        return {
            "base": BasePose.from_array(self.base).to_dict(z=self.base_z),
            "model": self.model.label,
            "samples": int(len(self.t)),
            "duration_s": total_time,
            "unreachable_share": share(~ok),
            "near_limit_share": share(any_near),
            "near_limit_share_per_joint": {name: share(near[:, j]) for j, name in enumerate(kin.JOINT_NAMES)},
            "longest_near_limit": {"start_s": float(self.t[run.start]) if length else 0.0, "duration_s": length,
                                   "joints": [kin.JOINT_NAMES[j] for j in np.flatnonzero(near[run].any(axis=0))]},
            "low_lm_share": share(ok & (self.lm < lm_thr)),
            "low_am_share": share(ok & (self.am < am_thr)),
            "lm_threshold": lm_thr,
            "am_threshold": am_thr,
            "mean_score": float(np.average(self.total, weights=w)) if total_time > 0 else float(self.total.mean()),
            "max_velocity": {name: (float(np.nanmax(np.abs(self.velocity[:, j]))) if n_valid else 0.0)
                             for j, name in enumerate(kin.JOINT_NAMES)},
            "velocity_limits": dict(zip(kin.JOINT_NAMES, VELOCITY_LIMITS.tolist())),
            "over_velocity_share": (float((over & valid[:, None]).any(axis=1).sum() / n_valid) if n_valid else 0.0),
            "jumps": self.jumps,
            "over_velocity_share_per_joint": {name: (float((over[:, j] & valid).sum() / n_valid) if n_valid else 0.0)
                                              for j, name in enumerate(kin.JOINT_NAMES)},
            "worst_moments": self.worst_moments(),
        }

    def worst_moments(self, k: int = WORST_MOMENTS, apart_s: float = WORST_MOMENTS_APART_S) -> list[dict]:
        """The k samples with the lowest score (unreachable first, then the smallest joint
        margin), at least ``apart_s`` apart, in order of badness."""
        picked = lowest_apart(self.t, np.lexsort((self.min_margin, self.total)), k, apart_s)  # by total, ties by margin
        return [{"t_s": float(self.t[i]), "score": float(self.total[i]), "reachable": bool(self.reachable[i]),
                 "min_margin": float(self.min_margin[i]), "joint": kin.JOINT_NAMES[int(self.min_joint[i])]}
                for i in picked]


def replay(trajectory, base, base_z: float, *, min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE,
           tilt=None, model=None) -> Replay:
    """Replay a trajectory at ``base`` (X [m], Y [m], Θ [rad]) and height ``base_z`` [m], on a
    mount tilted by ``tilt`` (3, 3) where given, with the arm's model (app.arm_model.ArmModel;
    None: Classic + 400006): its joint limits set the margins.

    Vectorised: one pass of the scoring kernel over all samples, then array arithmetic.
    """
    t = np.asarray(trajectory.t, dtype=float)
    if len(t) == 0:
        raise ValueError("replay: the trajectory has no samples")
    if np.any(np.diff(t) < 0):
        raise ValueError("replay: the trajectory's times must not decrease")
    base = tuple(float(v) for v in np.asarray(base, dtype=float).ravel())
    model = scoring.validate_model(model)
    parts = scoring.score_poses(np.array(base), trajectory.positions, trajectory.rotations, base_z,
                                min_shaft_distance=min_shaft_distance, tilt=tilt, model=model)
    q = parts.q
    margins = 1.0 - np.abs(q - model.q_mid) / model.q_half_range
    min_joint = np.argmin(margins, axis=1)
    # Rates along the motion: unwrap the roll, which ik reports in (−π, π].
    q_path = q.copy()
    q_path[:, 3] = np.unwrap(q[:, 3])
    dt = np.diff(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        velocity = np.diff(q_path, axis=0) / dt[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.linalg.norm(np.diff(np.asarray(trajectory.positions), axis=0), axis=1) / dt
    jump = ~(speed <= JUMP_SPEED)  # also where dt = 0
    jump[np.asarray(getattr(trajectory, "breaks", ()), dtype=int) - 1] = True  # one recording ends, the next starts
    velocity[~(parts.reachable[:-1] & parts.reachable[1:]) | jump] = np.nan
    return Replay(t=t, base=base, base_z=float(base_z), q=q, reachable=parts.reachable, margins=margins,
                  min_margin=margins[np.arange(len(t)), min_joint], min_joint=min_joint,
                  joint_margin=parts.joint_margin, lm=parts.lm, am=parts.am, total=parts.total, velocity=velocity,
                  jumps=int(jump.sum()), tilt=None if tilt is None else np.asarray(tilt, dtype=float),
                  breaks=np.asarray(getattr(trajectory, "breaks", ()), dtype=int), model=model)


def compare_replays(a: Replay, b: Replay, names=("current", "optimum")) -> dict:
    """Both summaries with the same LM / AM thresholds (the LOW_PERCENTILE of ``b``, e.g. the
    optimum), keyed by ``names``."""
    lm_thr, am_thr = _percentile(b.lm[b.reachable]), _percentile(b.am[b.reachable])
    return {names[0]: a.summary(lm_thr, am_thr), names[1]: b.summary(lm_thr, am_thr)}


def comparison_rows(comparison: dict) -> list[tuple[str, ...]]:
    """The side-by-side table of a comparison: (figure, value per placement…) rows of text."""
    s = list(comparison.values())
    names = list(comparison)
    pct = lambda v: f"{100 * v:.1f} %"  # noqa: E731
    rows = [("base X, Y [cm], Θ [°]", *(f"{x['base']['x'] * 100:.1f}, {x['base']['y'] * 100:.1f}, "
                                        f"{x['base']['theta_deg']:.1f}" for x in s)),
            ("time unreachable", *(pct(x["unreachable_share"]) for x in s)),
            ("time with a joint within 10 % of a limit", *(pct(x["near_limit_share"]) for x in s))]
    for j in kin.JOINT_NAMES:
        if any(x["near_limit_share_per_joint"][j] > 0 for x in s):
            rows.append((f"  {j}", *(pct(x["near_limit_share_per_joint"][j]) for x in s)))
    rows += [("longest stretch near a limit", *(f"{x['longest_near_limit']['duration_s']:.1f} s from "
                                                f"{x['longest_near_limit']['start_s']:.1f} s" if
                                                x['longest_near_limit']['duration_s'] else "none" for x in s)),
             (f"time with LM < {s[-1]['lm_threshold']:.3f}", *(pct(x["low_lm_share"]) for x in s)),
             (f"time with AM < {s[-1]['am_threshold']:.3f}", *(pct(x["low_am_share"]) for x in s)),
             ("joint moves over the dVRK's velocity limits", *(pct(x["over_velocity_share"]) for x in s)),
             ("mean score per sample (0 … 3)", *(f"{x['mean_score']:.3f}" for x in s))]
    return [("", *names)] + rows


def lowest_apart(t: np.ndarray, order: np.ndarray, k: int = WORST_MOMENTS,
                 apart_s: float = WORST_MOMENTS_APART_S) -> list[int]:
    """The first k samples of ``order`` (worst first) that lie at least ``apart_s`` apart."""
    picked: list[int] = []
    for i in order:
        if all(abs(t[i] - t[j]) >= apart_s for j in picked):
            picked.append(int(i))
            if len(picked) == k:
                break
    return picked


def _percentile(values: np.ndarray) -> float:
    return float(np.percentile(values, LOW_PERCENTILE)) if len(values) else 0.0


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) indices of the runs of True in mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def longest_run(mask: np.ndarray, w: np.ndarray) -> tuple[slice, float]:
    """The longest run of True by time (sample weights w): its slice and duration [s]."""
    starts, ends = _runs(mask)
    if len(starts) == 0:
        return slice(0, 0), 0.0
    cum = np.concatenate([[0.0], np.cumsum(w)])
    durations = cum[ends] - cum[starts]
    i = int(np.argmax(durations))
    return slice(int(starts[i]), int(ends[i])), float(durations[i])
