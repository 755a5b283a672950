"""What the dashboard shows, computed outside it: the pose an arm is drawn with, the two arms'
clearance and contacts at the bases on screen, and the recorded motion replayed at them.

Plain functions of patterns, trajectories, bases and settings, usable from Python; the dashboard's
session and panels call them from their workers, cache what they return and only draw it.
"""

from __future__ import annotations

import numpy as np

from app import capsules, clearance, ports, replay
from app import pair as pair_search
from app.arm_model import ArmModel, default
from app.pattern import WorkingPattern
from app.scorer import Scorer
from app.scoring import PoseScores
from app.settings import Settings


def ranked_pose(wp: WorkingPattern, rank: int) -> int:
    """Index of the representative pose of a rank by visits (0: the largest cluster)."""
    vis = np.flatnonzero(wp.rep_visited)
    if len(vis) == 0:
        return 0
    order = vis[np.argsort(-wp.rep_count[vis], kind="stable")]
    return int(order[min(int(rank), len(order) - 1)])


def shown_pose(wp: WorkingPattern, parts: PoseScores, rank: int,
               model: ArmModel | None = None) -> tuple[np.ndarray, str]:
    """The joint values (6,) an arm (of ``model``; None: the default) is drawn with: the ranked
    pose's, or the middle of its joint ranges (parked) where that pose is unreachable from the
    base; and a note saying so."""
    i = ranked_pose(wp, rank)
    if len(parts.reachable) and parts.reachable[i]:
        return parts.q[i], ""
    m = model or default()
    return m.q_mid.copy(), " — the shown pose is unreachable from here (arm parked at mid-range)"


def pose_scores(wp: WorkingPattern, settings: Settings, arm: str, base) -> PoseScores:
    """Each representative pose's scores and joints from ``base`` (3,) (X [m], Y [m], Θ [rad])."""
    return Scorer(wp, settings, arm).poses(np.asarray(base, dtype=float))


def posed(wp: WorkingPattern, settings: Settings, arm: str, base, rank: int) -> np.ndarray:
    """The joint values (6,) an optimum's ghost is drawn with at ``base``: its ranked pose, or parked."""
    return shown_pose(wp, pose_scores(wp, settings, arm, base), rank, settings.arm_model(arm))[0]


def port_checks(bases: dict, settings: Settings) -> dict:
    """The port constraints at ``bases`` (arm → (3,)): {separation_m, separation_ok, inside: arm →
    whether its port lies in its allowed region}."""
    sep = ports.port_separation(bases["left"], bases["right"])
    return {"separation_m": sep, "separation_ok": settings.port_separation <= 0 or sep >= settings.port_separation,
            "inside": {arm: bool(settings.port_region(arm).contains(np.asarray(b)[None, :2])[0])
                       for arm, b in bases.items()}}


def pair_clearance(trajectories: dict, bases: dict, settings: Settings) -> clearance.PairReplay:
    """Both arms' clearance over their recordings (arm → Trajectory) at ``bases`` (arm → (3,))."""
    return clearance.pair_replay(trajectories["left"], trajectories["right"], bases["left"], bases["right"],
                                 settings.base_z, settings.replay_threshold, inside=settings.clearance_inside,
                                 min_shaft_distance=settings.min_shaft_distance,
                                 tilts={arm: settings.tilt(arm) for arm in ("left", "right")},
                                 models=settings.models())


def arm_contacts(models: dict, q: dict, bases: dict, base_z: float, settings: Settings,
                 tilts: dict) -> clearance.Contacts:
    """The capsule pairs of the two arms (arm → model, joints (k, 6) or (6,), base (3,), mount)
    closer than the settings' clearance, as drawn."""
    return clearance.contacts(capsules.per_arm(models=models), q["left"], bases["left"], q["right"], bases["right"],
                              base_z, settings.clearance, settings.clearance_inside, tilts=tilts)


def pair_at(arms: dict, patterns: dict, trajectories: dict, settings: Settings, cancel=None):
    """The optimum's pair placed again under ``settings`` (another α): app.pair.optimize_pair."""
    return pair_search.optimize_pair(arms, patterns, trajectories, settings, cancel=cancel)


def replays(trajectories: dict, bases: dict, base_z: float, mounts: dict, models: dict, ghosts: dict) -> dict:
    """arm → (the recorded motion replayed at the base on screen, at the arm's ghost or None).
    bases: arm → (3,); ghosts: arm → (BasePose, base height [m], R_tilt or None, ArmModel)."""
    out = {}
    for arm, base in bases.items():
        traj = trajectories.get(arm)
        if traj is None or not len(traj):
            continue
        cur = replay.replay(traj, base, base_z, tilt=mounts.get(arm), model=models.get(arm))
        g = ghosts.get(arm)
        out[arm] = (cur, replay.replay(traj, g[0].to_array(), g[1], tilt=g[2], model=g[3]) if g else None)
    return out


def replay_contacts(replayed: dict, index: dict, settings: Settings) -> dict:
    """group ("robots", "ghosts") → app.clearance.Contacts of both arms as replayed (parked where
    unreachable) at every moment of a shared timeline (index: arm → its sample at each moment)."""
    out = {}
    for group, which in (("robots", 0), ("ghosts", 1)):
        rs = {arm: pair[which] for arm, pair in replayed.items()}
        if any(r is None for r in rs.values()):
            continue
        q = {arm: r.parked[index[arm]] for arm, r in rs.items()}
        out[group] = arm_contacts({arm: r.model for arm, r in rs.items()}, q, {arm: r.base for arm, r in rs.items()},
                              rs["left"].base_z, settings, {arm: r.tilt for arm, r in rs.items()})
    return out
