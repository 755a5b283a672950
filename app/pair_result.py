"""What the two-arm placement gives (:mod:`app.pair`): the pair and, with a cart error, the pair
robust to it, with their JSON."""

from __future__ import annotations

from dataclasses import dataclass, field

from app import ports
from app import tolerance as tol
from app.base_pose import BasePose
from app.cart_error import CartError


@dataclass
class PairResult:
    """The pair optimum and what it cost; see ``to_dict`` for the JSON."""

    feasible: bool
    bases: dict  # arm → (x [m], y [m], Θ [rad])
    scores: dict  # arm → exact score at the settings' α
    unconstrained: dict  # arm → base, and "scores"
    unconstrained_violations: list[str]
    clearance: dict | None  # clearance.PairReplay.summary() at the answer (whole recording)
    constraints: dict
    message: str
    pairs_checked: int = 0
    timings_s: dict = field(default_factory=dict)
    limit_warnings: list = field(default_factory=list)  # checks.range_limit_warnings of the pair's bases
    # arm → (k, C, 2, 3) world capsule segments at k moments spread over the recording: the
    # arms' footprint for the top-down figure; not in JSON.
    footprints: dict = field(default_factory=dict, repr=False)
    # arm → one app.tolerance.Tolerance per settings.tolerance_levels, under the pair's
    # constraints (pair_tolerance); empty when no pair is feasible.
    tolerance: dict = field(default_factory=dict)
    # With the settings' cart error: the pair robust to it (robust_pair).
    robust: RobustPair | None = None

    @classmethod
    def from_dict(cls, d: dict) -> PairResult:
        """A PairResult from its JSON (``to_dict``); without footprints."""
        base = lambda b: BasePose.from_dict(b).to_array()
        u = d["unconstrained"]
        unconstrained = {arm: base(b) for arm, b in u["bases"].items()}
        unconstrained["scores"] = {arm: b["exact"] for arm, b in u["bases"].items()}
        limits = [w for w in d.get("warnings", []) if d["feasible"]]
        bases = {arm: base(b) for arm, b in d["bases"].items()}
        tolerance = {arm: [tol.Tolerance.from_dict(t, bases[arm]) for t in ts]
                     for arm, ts in d.get("tolerance", {}).items()}
        return cls(d["feasible"], bases,
                   {arm: b["exact"] for arm, b in d["bases"].items()}, unconstrained, list(u["violations"]),
                   d["clearance"], d["constraints"], d["message"], d.get("pairs_checked", 0), d.get("timings_s", {}),
                   limits, tolerance=tolerance,
                   robust=RobustPair.from_dict(d["robust"], d["constraints"]) if d.get("robust") else None)

    def warnings(self) -> list[str]:
        """What the report and the dashboard must flag: no feasible pair, or a pair base on a
        limit of its range (the constraints may want it beyond)."""
        if not self.feasible:
            return [(f"Both arms: {self.message} The placements shown are the arms' unconstrained bases, which violate "
                     f"{'; '.join(self.unconstrained_violations)}.")]
        return list(self.limit_warnings)

    @property
    def total(self) -> float:
        return float(sum(self.scores.values()))

    @property
    def unconstrained_total(self) -> float:
        return float(sum(self.unconstrained["scores"].values()))

    def to_dict(self) -> dict:
        pose = lambda b, s: BasePose.from_array(b).to_dict(exact=float(s))
        lost = self.unconstrained_total - self.total
        return {
            "feasible": self.feasible,
            "message": self.message,
            "bases": {arm: pose(self.bases[arm], self.scores[arm]) for arm in self.bases},
            "total": self.total,
            "unconstrained": {"bases": {arm: pose(self.unconstrained[arm], self.unconstrained["scores"][arm])
                                        for arm in self.bases},
                              "total": self.unconstrained_total, "violations": self.unconstrained_violations},
            "score_lost": lost,
            "score_lost_pct": 100.0 * lost / self.unconstrained_total if self.unconstrained_total else 0.0,
            "port_separation_m": ports.port_separation(self.bases["left"], self.bases["right"]),
            "clearance": self.clearance,
            "constraints": self.constraints,
            "pairs_checked": self.pairs_checked,
            "warnings": self.warnings(),
            "tolerance": {arm: [t.to_dict() for t in ts] for arm, ts in self.tolerance.items()},
            "timings_s": self.timings_s,
            **({"robust": self.robust.to_dict()} if self.robust is not None else {}),
        }


@dataclass
class RobustPair:
    """Both arms robust to a cart error (app.cart_error.CartError, each arm off its mark by up to it,
    independently): the pair whose summed worst exact score over the arms' error sets is highest,
    with every constraint holding over both error sets (:func:`robust_pair`), against the nominal
    pair. ``pair``'s scores are the worst over the search set (app.robust.SEARCH_RING); the
    reported ones, per arm: ``exact`` (on the mark) and ``worst`` (over app.robust's denser
    report set) at the robust pair, the same at the nominal pair, and whether the nominal pair
    keeps every constraint over the error (``nominal_holds``)."""

    error: CartError
    pair: PairResult
    exact: dict
    worst: dict
    nominal_exact: dict
    nominal_worst: dict
    nominal_holds: bool
    # Where no pair is robust: the nominal pair's smallest clearance [m] with both arms anywhere on
    # their error points (clearance_under_error), what the clearance would have to be lowered to.
    nominal_clearance_m: float | None = None

    @property
    def gives_up(self) -> float:
        """The summed score on the marks the robust pair gives up against the nominal pair."""
        return sum(self.nominal_exact.values()) - sum(self.exact.values())

    @property
    def gains(self) -> float:
        """The summed worst-case score the robust pair gains against the nominal pair."""
        return sum(self.worst.values()) - sum(self.nominal_worst.values())

    def to_dict(self) -> dict:
        pose = lambda b, e, w: BasePose.from_array(b).to_dict(exact=e, worst=w)  # noqa: E731
        return {"error": self.error.to_dict(), "feasible": self.pair.feasible, "message": self.pair.message,
                "bases": {arm: pose(self.pair.bases[arm], self.exact[arm], self.worst[arm]) for arm in self.exact},
                "nominal": {"bases": {arm: {"exact": self.nominal_exact[arm], "worst": self.nominal_worst[arm]}
                                      for arm in self.exact},
                            "worst": sum(self.nominal_worst.values()), "holds_under_error": self.nominal_holds,
                            **({"clearance_under_error_m": self.nominal_clearance_m}
                               if self.nominal_clearance_m is not None else {})},
                "worst": sum(self.worst.values()), "gives_up": self.gives_up, "gains": self.gains,
                "clearance": self.pair.clearance, "warnings": self.pair.warnings(),
                "tolerance": {arm: [t.to_dict() for t in ts] for arm, ts in self.pair.tolerance.items()}}

    @classmethod
    def from_dict(cls, d: dict, constraints: dict) -> RobustPair:
        """A RobustPair from its JSON (``to_dict``) and its pair's constraints; without footprints."""
        bases = {arm: BasePose.from_dict(b).to_array() for arm, b in d["bases"].items()}
        exact = {arm: float(b["exact"]) for arm, b in d["bases"].items()}
        n = d["nominal"]
        pair = PairResult(d["feasible"], bases, dict(exact), {}, [], d.get("clearance"), constraints, d["message"],
                          tolerance={arm: [tol.Tolerance.from_dict(t, bases[arm]) for t in ts]
                                     for arm, ts in d.get("tolerance", {}).items()})
        return cls(CartError(d["error"]["radius_cm"] / 100, d["error"]["theta_deg"]), pair, exact,
                   {arm: float(b["worst"]) for arm, b in d["bases"].items()},
                   {arm: float(b["exact"]) for arm, b in n["bases"].items()},
                   {arm: float(b["worst"]) for arm, b in n["bases"].items()}, bool(n["holds_under_error"]),
                   n.get("clearance_under_error_m"))

    def sentence(self) -> str:
        e = self.error
        head = f"robust to {e.radius_m * 100:g} cm and ±{e.theta_deg:g}° of cart error, both arms: "
        if not self.pair.feasible:
            return head + self.pair.message
        holds = "keeps" if self.nominal_holds else "does not keep"
        return (f"{head}summed worst "
                f"score {sum(self.worst.values()):.1f} against {sum(self.nominal_worst.values()):.1f} at the nominal "
                f"pair ({self.gains:+.1f}), giving up {self.gives_up:.1f} of the score on the marks; every constraint "
                f"holds over the error, which the nominal pair {holds}")
