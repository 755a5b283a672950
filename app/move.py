"""From the recorded set-up to the recommendation: how far to move each arm's port, which way,
and how far to turn the arm; and what that changes, in score and on the recorded motion.

A recording that says where its arms were (a ROS bag: ``Recording.placements``) gives the
lab's own set-up. :func:`setup_moves` compares it with a recommended base per arm, in the
world frame (z up; +y towards the left arm's side, as app.frames defines it), and
:func:`move_lines` says it in words for the CLI and the report. Pure functions.
"""

from __future__ import annotations

import numpy as np

from app import kinematics as kin
from app import replay
from app.base_pose import BasePose
from app.scorer import Scorer

#: The paper's base is upright. A recorded RCM tilted more than this is scored on its tilted
#: mount (recorded_tilts: Settings.base_tilt); one tilted less, as upright.
TILT_WARNING_DEG = 5.0
REPLAY_NAMES = ("recorded set-up", "recommendation")


def setup_moves(recorded: dict, recommended: dict, base_z: float, scores: dict | None = None) -> dict:
    """arm → the move from ``recorded`` (arm → Recording.placements entry) to ``recommended``
    (arm → BasePose, at height base_z [m]) for the arms in both: ``from``, ``to``, ``dx_cm``,
    ``dy_cm``, ``distance_cm``, ``dz_cm`` (the height), ``dtheta_deg`` (in (−180, 180],
    positive counter-clockwise seen from above), ``tilt_deg`` (recorded), and with ``scores``
    (arm → (score at the recorded set-up, score at the recommendation)) ``score_recorded``,
    ``score_recommended``."""
    out = {}
    for arm in [a for a in recommended if a in recorded]:
        r, b = recorded[arm], recommended[arm]
        dx, dy = (b.x - r["x"]) * 100, (b.y - r["y"]) * 100
        dtheta = (b.theta_deg - r["theta_deg"] + 180.0) % 360.0 - 180.0
        m = {"from": dict(r), "to": b.to_dict(height_m=float(base_z)), "dx_cm": dx, "dy_cm": dy,
             "distance_cm": float(np.hypot(dx, dy)), "dz_cm": (base_z - r["height_m"]) * 100,
             "dtheta_deg": 180.0 if dtheta == -180.0 else dtheta, "tilt_deg": r["tilt_deg"]}
        if scores is not None and arm in scores:
            m["score_recorded"], m["score_recommended"] = (float(v) for v in scores[arm])
        out[arm] = m
    return out


def recommended_moves(recorded: dict, bases: dict, scores: dict, patterns: dict, trajectories: dict,
                      settings) -> dict:
    """:func:`setup_moves` from the recorded set-up (arm → Recording.placements entry) to the
    recommendation (arm → BasePose ``bases`` with their exact ``scores``), with the exact score at
    the recorded set-up (on its own height, from the arm's training WorkingPattern in
    ``patterns``) and the recorded motion (arm → Trajectory) replayed at both (``replay``)."""
    recommended = {arm: b for arm, b in bases.items() if arm in recorded}
    both = {}
    for arm in recommended:
        r = recorded[arm]
        at_recorded = Scorer(patterns[arm], settings.replace(base_z=r["height_m"]), arm)(
            BasePose.from_dict(r).to_array()[None])[0]
        both[arm] = (at_recorded, scores[arm])
    moves = setup_moves(recorded, recommended, settings.base_z, both)
    for arm, m in moves.items():
        m["replay"] = replay_comparison(trajectories[arm], recorded[arm], recommended[arm], settings.base_z,
                                        min_shaft_distance=settings.min_shaft_distance, tilt=settings.tilt(arm),
                                        model=settings.arm_model(arm))
    return moves


def recorded_tilts(recorded: dict) -> dict:
    """arm → R_tilt (3 × 3 rows) of a recorded set-up (arm → Recording.placements entry) for the
    arms tilted more than TILT_WARNING_DEG: the ``base_tilt`` settings that score them as
    recorded."""
    return {arm: r["R_tilt"] for arm, r in recorded.items() if r["tilt_deg"] > TILT_WARNING_DEG}


def with_recorded_tilts(settings, recorded: dict):
    """The settings with the recorded set-up's tilts (:func:`recorded_tilts`), unless they set
    base_tilt themselves; unchanged where nothing is tilted."""
    tilts = recorded_tilts(recorded)
    return settings.replace(base_tilt=tilts) if tilts and not settings.base_tilt else settings


def recorded_models(recs) -> dict:
    """arm → the app.arm_model.ArmModel the recordings say it had (a bag's tool_type, joint values
    and local poses: app.logs.instruments.choose); ValueError where two recordings disagree."""
    out, where = {}, {}
    for rec in recs:
        for arm, m in rec.models.items():
            if arm in out and out[arm] != m:
                raise ValueError(f"{arm} arm: the recordings disagree on its arm and instrument ({out[arm].label} in "
                                 f"{where[arm]}, {m.label} in {rec.source}): read them apart, or give the model "
                                 "(--arm-type, --instrument or --dvrk-config)")
            out[arm], where[arm] = m, rec.source
    return out


def with_recorded_models(settings, recs):
    """The settings with each arm's model as the recordings say it (:func:`recorded_models`) where
    the settings set none for it; unchanged where the recordings say nothing but the default."""
    found = {arm: m for arm, m in recorded_models(recs).items() if arm not in settings.arm_models}
    if not any(not m.is_default for m in found.values()):
        return settings
    return settings.replace(arm_models={**settings.arm_models, **found})


def tilt_note(arm: str, r: dict, settings) -> str:
    """How an arm's recorded tilt is scored, in words."""
    if settings.tilt(arm) is not None:
        return f"tilt {r['tilt_deg']:.1f}° from vertical: scored on that tilted mount"
    return f"tilt {r['tilt_deg']:.1f}° from vertical, scored upright"


def move_lines(moves: dict) -> list[str]:
    """The moves in words, one line per arm, then a line per warning."""
    lines, warnings = [], []
    for arm, m in moves.items():
        steps = [f"{abs(v):.1f} cm {words[v > 0]}" for v, words in
                 ((m["dx_cm"], ("along the table towards −x", "along the table towards +x")),
                  (m["dy_cm"], ("towards the right arm's side (−y)", "towards the left arm's side (+y)")))
                 if abs(v) >= 0.05]
        where = " and ".join(steps) + f" ({m['distance_cm']:.1f} cm in all)" if steps else "stays where it is"
        sense = "counter-clockwise" if m["dtheta_deg"] > 0 else "clockwise"
        turn = (f"turn the arm {abs(m['dtheta_deg']):.1f}° {sense} seen from above" if abs(m["dtheta_deg"]) >= 0.05
                else "keep its heading")
        line = f"{arm} arm: the port {'moves ' + where if steps else where}; {turn}"
        if abs(m["dz_cm"]) >= 0.05:
            line += f"; {'raise' if m['dz_cm'] > 0 else 'lower'} the port {abs(m['dz_cm']):.1f} cm"
        if "score_recorded" in m:
            s0, s1 = m["score_recorded"], m["score_recommended"]
            line += f". Score {s0:.1f} → {s1:.1f} ({100 * (s1 - s0) / abs(s0) if s0 else 0.0:+.1f} %)"
        lines.append(line + ".")
        if m["tilt_deg"] > TILT_WARNING_DEG:
            warnings.append(f"{arm} arm: the recorded remote centre is tilted {m['tilt_deg']:.1f}° from vertical; "
                            "both placements are scored on that tilted mount (the paper's base is upright)")
    return lines + [f"⚠ {w}" for w in warnings]


def replay_comparison(trajectory, recorded: dict, recommended: BasePose, base_z: float, *,
                      min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE, tilt=None, model=None) -> dict:
    """The recorded motion replayed at the recorded set-up (its own height) and at the
    recommendation (at base_z [m]), both on the arm's mount (tilt: its R_tilt where tilted) with
    the arm's model (None: Classic + 400006): app.replay.compare_replays under REPLAY_NAMES."""
    here = replay.replay(trajectory, BasePose.from_dict(recorded).to_array(), recorded["height_m"],
                         min_shaft_distance=min_shaft_distance, tilt=tilt, model=model)
    there = replay.replay(trajectory, recommended.to_array(), base_z, min_shaft_distance=min_shaft_distance,
                          tilt=tilt, model=model)
    return replay.compare_replays(here, there, names=REPLAY_NAMES)
