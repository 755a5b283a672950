"""The one placement staff set up (issue 34): the pair robust to the cart error where both arms
are placed and a cart error is set, else the pair, else each arm's own; with its room, and its
move from the recorded set-up.

:func:`recommend` picks it from an optimisation's results; the panel, the Set-up view, the sheet,
report.html and result.json (its ``recommendation`` key) all show this one value, and
:func:`from_result` reads it back from a result.json. Pure functions, no scoring.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from app import move, ports
from app import tolerance as tol
from app.base_pose import BasePose

ROBUST_PAIR, PAIR, EACH_ARM = "robust pair", "pair", "each arm"


@dataclass(frozen=True)
class Recommendation:
    """The recommended placement at α ``alpha``: arm → BasePose ``bases`` with their exact
    ``scores`` on the mark, and with a cart error (app.cart_error.CartError) the ``worst`` exact score
    over it; ``tolerance``: arm → [app.tolerance.Tolerance] (the settings' levels; empty where it
    was not computed); ``notes``: what it is and what it could not keep, in words; ``moves``:
    app.move.setup_moves from the recorded set-up (empty without one)."""

    kind: str
    alpha: float
    bases: dict
    scores: dict
    tolerance: dict = field(default_factory=dict)
    error: object = None
    worst: dict = field(default_factory=dict)
    notes: tuple = ()
    moves: dict = field(default_factory=dict)
    # arm → the radius [m] at the first level around the arm's own optimum: whether the score's
    # shape, rather than the constraints, is what leaves little room.
    own_room_m: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)  # arm → the label of the arm and instrument it is scored for

    def with_moves(self, moves: dict) -> Recommendation:
        return replace(self, moves=dict(moves))

    @property
    def arrays(self) -> dict:
        """arm → (3,) X [m], Y [m], Θ [rad]."""
        return {arm: b.to_array() for arm, b in self.bases.items()}

    def headline(self) -> str:
        """What it is, in a line."""
        both = "both arms" if len(self.bases) > 1 else f"the {next(iter(self.bases))} arm"
        if self.kind == ROBUST_PAIR:
            e = self.error
            return (f"Place {both} here: every constraint holds with the cart up to {e.radius_m * 100:g} cm and "
                    f"±{e.theta_deg:g}° off its mark (α = {self.alpha:.2f}).")
        if self.kind == PAIR:
            return f"Place {both} here: the best pair under the clearance and port constraints (α = {self.alpha:.2f})."
        return f"Place {both} here: each arm's own best placement (α = {self.alpha:.2f})."

    def arm_line(self, arm: str) -> str:
        """'left port: X −0.9 cm, Y 3.2 cm, Θ −25.3° · room ± 1.0 cm, ±7° (1 %) · score 655.0'."""
        b = self.bases[arm]
        line = f"{arm} port: X {b.x * 100:.1f} cm, Y {b.y * 100:.1f} cm, Θ {b.theta_deg:.1f}°"
        ts = self.tolerance.get(arm, [])
        if ts:
            line += f" · room {room_cell(ts[0])} ({ts[0].level:.0%})"
        return line + f" · score {self.scores[arm]:.1f}" + (f" (worst {self.worst[arm]:.1f})" if arm in self.worst
                                                            else "")

    def room_lines(self) -> list[str]:
        """Where an arm has less room than the cart error (or 1 cm) at the first level: what sets
        it, and what to relax."""
        goal = self.error.radius_m if self.error is not None and self.error.radius_m > 0 else ROOM_GOAL_M
        out = []
        for arm, ts in self.tolerance.items():
            if not ts or ts[0].radius_m >= goal - 5e-5:
                continue
            t = ts[0]
            wider = next((u for u in ts[1:] if u.radius_m >= goal - 5e-5), None)
            if t.limited_by == "score":
                why = (f"the {arm} arm's score falls by {t.level:.0%} within {t.radius_m * 100:.1f} cm of its mark "
                       f"(at the same Θ)")
                own = self.own_room_m.get(arm)
                if own is not None and own < goal - 5e-5:
                    why += f", as it does within {own * 100:.1f} cm of the arm's own best: the score's shape"
                elif own is not None and self.kind != EACH_ARM:
                    why += (f"; its own best has {own * 100:.1f} cm, but the two-arm constraints"
                            + (" under the cart error" if self.error is not None else "")
                            + " hold it where the score is steeper")
                if arm in self.worst and self.scores[arm]:
                    drop = 1.0 - self.worst[arm] / self.scores[arm]
                    why += (f"; over the whole cart error it stays within {drop:.1%} (worst {self.worst[arm]:.1f}), "
                            "and every constraint holds there")
                relax = f"accept {wider.level:.0%} (room {room_cell(wider)})" if wider is not None else \
                    "accept a larger score level"
            else:
                why = f"{t.limited_by} leaves the {arm} port {t.radius_m * 100:.1f} cm"
                relax = f"relax {t.limited_by}" + (f", or accept {wider.level:.0%} (room {room_cell(wider)})"
                                                   if wider is not None else "")
            out.append(f"{why}: {relax}.")
        return out

    def models_line(self) -> str:
        """'Scored for the left arm: Classic PSM + LARGE_NEEDLE_DRIVER 400006; the right arm: …'."""
        labels = [self.models[arm] for arm in self.bases if arm in self.models]
        if len(set(labels)) == 1:
            return f"Scored for {'both arms' if len(labels) > 1 else f'the {next(iter(self.bases))} arm'}: {labels[0]}."
        return "Scored for " + "; ".join(f"the {arm} arm: {self.models[arm]}" for arm in self.bases
                                         if arm in self.models) + "."

    def instructions(self) -> list[str]:
        """From the recorded set-up, in plain words (app.move.move_lines); empty without one."""
        return move.move_lines(self.moves) if self.moves else []

    def to_dict(self) -> dict:
        d = {"kind": self.kind, "alpha": self.alpha,
             "bases": {arm: b.to_dict(exact=float(self.scores[arm]),
                                      **({"worst": float(self.worst[arm])} if arm in self.worst else {}))
                       for arm, b in self.bases.items()},
             "tolerance": {arm: [t.to_dict() for t in ts] for arm, ts in self.tolerance.items()},
             "cart_error": None if self.error is None else self.error.to_dict(),
             "headline": self.headline(), "notes": list(self.notes), "room": self.room_lines(),
             "models": dict(self.models)}
        if self.moves:
            d["move"] = self.moves
            d["instructions"] = self.instructions()
        return d


#: Without a cart error, the room an arm should have at the first level.
ROOM_GOAL_M = 0.01


def room_cell(t: tol.Tolerance) -> str:
    """A tolerance in a few characters: "± 1.4 cm, ±6°", or what leaves no room."""
    if t.radius_m < 1e-4:
        return f"none ({t.limited_by.removeprefix('the ')})"
    return f"± {t.radius_m * 100:.1f} cm, ±{min(t.theta_margin_deg):.0f}°"


def recommend(results: dict, pair, settings) -> Recommendation:
    """The recommendation of an optimisation: results (arm → app.arm_result.ArmResult), pair (its
    app.pair_result.PairResult or None) at settings (app.settings.Settings, its α, cart error and each
    arm's model, which it names)."""
    rec = _recommend(results, pair, settings)
    return replace(rec, models={arm: settings.arm_model(arm).label for arm in rec.bases})


def _recommend(results: dict, pair, settings) -> Recommendation:
    error, alpha = settings.cart_error, float(settings.alpha)
    notes = []
    own = {arm: r.tolerance[0].radius_m for arm, r in results.items() if r.tolerance}
    if pair is not None:
        rp = pair.robust
        if rp is not None and rp.pair.feasible:
            notes.append(f"Robust to {error.radius_m * 100:g} cm and ±{error.theta_deg:g}° of cart error: it gives "
                         f"up {rp.gives_up:.1f} of the summed score on the marks against the nominal pair, which "
                         + ("keeps" if rp.nominal_holds else "does not keep") + " every constraint over that error.")
            return Recommendation(ROBUST_PAIR, alpha, _poses(rp.pair.bases), dict(rp.exact), dict(rp.pair.tolerance),
                                  error, dict(rp.worst), tuple(notes), own_room_m=own)
        if rp is not None:
            notes.append(f"No pair keeps every constraint with the cart {error.radius_m * 100:g} cm and "
                         f"±{error.theta_deg:g}° off its mark ({rp.pair.message}) This is the nominal pair"
                         + (": " + "; ".join(_relax(pair, rp, settings)) if pair.feasible else "") + ".")
        if pair.feasible:
            return Recommendation(PAIR, alpha, _poses(pair.bases), {a: float(v) for a, v in pair.scores.items()},
                                  dict(pair.tolerance), None, {}, tuple(notes), own_room_m=own)
        notes.append(f"No pair meets the two-arm constraints: {pair.message} Each arm's own placement is shown; "
                     f"together they violate {'; '.join(pair.unconstrained_violations)}.")
    bases, scores, tolerance, worst = {}, {}, {}, {}
    for arm, r in results.items():
        if r.robust is not None:
            bases[arm], scores[arm], worst[arm] = r.robust.base, r.robust.exact, r.robust.worst
        else:
            bases[arm], scores[arm] = r.refined.base, r.refined.exact
            tolerance[arm] = list(r.tolerance)
    if worst:
        notes.append(f"Robust to {error.radius_m * 100:g} cm and ±{error.theta_deg:g}° of cart error: within it the "
                     "score stays at least the worst shown.")
    return Recommendation(EACH_ARM, alpha, bases, scores, tolerance, error if worst else None, worst, tuple(notes),
                          own_room_m=own)


def _relax(pair, rp, settings) -> list[str]:
    """What to relax, and by how much, for the nominal (feasible) ``pair`` to keep its
    constraints over the cart error that no pair keeps them over (rp: app.pair_result.RobustPair)."""

    e, out = rp.error, []
    sep = ports.port_separation(pair.bases["left"], pair.bases["right"])
    if settings.port_separation > 0 and sep < settings.port_separation + 2 * e.radius_m:
        room = sep - 2 * e.radius_m
        out.append(f"its ports are {sep * 100:.1f} cm apart, so the separation holds {e.radius_m * 100:g} cm off "
                   + (f"only if lowered to {room * 100:.1f} cm" if room > 0 else "only if it is off"))
    c = rp.nominal_clearance_m
    if c is not None and settings.clearance is not None and c < settings.clearance:
        out.append(f"off by the cart error its arms come within {c * 100:.1f} cm, so lower the clearance to that"
                   if c > 0 else f"off by the cart error its arms overlap by {-c * 100:.1f} cm")
    return out + [f"or place the cart more exactly than {e.radius_m * 100:g} cm and ±{e.theta_deg:g}°"]


def from_result(d: dict) -> dict:
    """arm → BasePose a result.json recommends: its ``recommendation``, or in a file written
    before it had one the pair's bases where feasible, else each arm's refined optimum."""
    if isinstance(d.get("recommendation"), dict):
        return {arm: BasePose.from_dict(b) for arm, b in d["recommendation"]["bases"].items()}
    pair = d.get("pair")
    if isinstance(pair, dict) and pair.get("feasible"):
        return {arm: BasePose.from_dict(b) for arm, b in pair["bases"].items()}
    return {arm: BasePose.from_dict(a["refined"]) for arm, a in d["arms"].items()}


def _poses(bases: dict) -> dict:
    return {arm: BasePose.from_array(np.asarray(b, dtype=float)) for arm, b in bases.items()}
