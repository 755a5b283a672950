"""Both arms together: the placement of the pair that maximises S_left + S_right subject to
the arms' clearance over the recording, the ports' separation and the allowed port regions.

Each arm's optimisation (:func:`app.optimize.optimize_arm`) leaves the exact scores of its
grid candidates. The pair search takes each arm's best PAIR_TOP of them plus its refined
optimum, orders every pair by its summed score, and walks down that order until a pair meets
every constraint: the separation and the regions are checked on all pairs at once, the
clearance by a compiled kernel on a search set of samples (those where the unconstrained
optimum comes closest, and an even spread), and the first pair that passes is then checked on
every sample of the recording. A sample where it fails joins the search set and the walk goes
on, so the answer is exact about the constraints on the whole recording. The best feasible
pair is then refined locally, one arm at a time, under the same checks.

With every constraint met by the two single-arm optima, the pair is those optima, unchanged.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from app import _kernels, checks, clearance, optimize, ports, robust, scoring
from app import tolerance as tol
from app.base_pose import BasePose
from app.cart_error import CartError
from app.errors import Cancelled
from app.grid import grid_bases
from app.optimize import Scorer
from app.progress import DONE, Progress
from app.settings import Settings

PAIR_TOP = 200  # candidates per arm by score …
PAIR_CELLS = (8, 8, 4)  # … plus the best in each cell of the range (X, Y, Θ): the top ones cluster at the optimum
SEARCH_SAMPLES = 400  # recording samples in the search set (half closest, half spread)
BATCH = 256  # pairs per kernel call
REFINE_ROUNDS = 3
REFINE_POINTS = 5  # per axis and round, around the current base
FOOTPRINT_MOMENTS = 40
# The pair's tolerance (pair_tolerance): both arms off their marks at once, each at this many
# points of its disk's edge and at its Θ interval's ends, every combination …
TOLERANCE_DIRECTIONS = 8
# … on the samples where the pair comes closest (up to this many) and an even spread of as
# many again; the worst combination is then checked on every sample. Where the clearance
# fails, both disks and Θ intervals shrink by bisection on a common factor (to 1/2⁴).
TOLERANCE_SAMPLES = 300
TOLERANCE_BISECTIONS = 4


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


def candidate_indices(bases: np.ndarray, total: np.ndarray, rng_, top: int = PAIR_TOP,
                      cells=PAIR_CELLS) -> np.ndarray:
    """Indices of an arm's pair candidates among its exactly scored bases (K, 3) with scores
    (K,): the ``top`` best, then the best of each cell of a cells-grid over the range, so that
    bases far from the single-arm optimum are there when the constraints push the arms apart."""
    order = np.argsort(-total, kind="stable")
    lo, hi = np.array(rng_.lower), np.array(rng_.upper)
    ijk = np.clip(((bases - lo) / (hi - lo) * cells).astype(int), 0, np.array(cells) - 1)
    cell = np.ravel_multi_index(ijk.T, cells)[order]
    _, first = np.unique(cell, return_index=True)
    picked = np.concatenate([order[:top], order[np.sort(first)]])
    _, keep = np.unique(picked, return_index=True)
    return picked[np.sort(keep)]


class _Arm:
    """One arm's side of the search: its candidate bases, their scores, and their capsule
    segments on the search samples (computed when first needed)."""

    def __init__(self, arm, trajectory, index, bases, scores, settings: Settings):
        self.arm, self.traj, self.index = arm, trajectory, index  # index: aligned samples of the recording
        self.bases, self.scores = np.asarray(bases, dtype=float), np.asarray(scores, dtype=float)
        self.settings = settings
        self.tilt = settings.tilt(arm)  # the arm's mount
        self.model = settings.arm_model(arm)  # its arm and instrument
        self.capsules = clearance.model(self.model)
        self.samples = np.zeros(0, dtype=int)
        self.seg = np.zeros((0, 0, len(self.capsules.links), 7))
        self.done = np.zeros(0, dtype=bool)

    def use_samples(self, samples: np.ndarray) -> None:
        """Search on these aligned samples from now on (cached segments are dropped). The
        store has room for the refinement's candidates (np.empty: untouched rows cost nothing)."""
        self.samples = samples
        room = len(self.bases) + REFINE_ROUNDS * REFINE_POINTS**3
        # float32 halves the store; the answer is verified in float64 on every sample.
        self.seg = np.empty((max(room, len(self.seg)), len(samples), len(self.capsules.links), 7), dtype=np.float32)
        self.done = np.zeros(len(self.seg), dtype=bool)

    def add(self, bases, scores) -> np.ndarray:
        """Append candidates; returns their indices."""
        start = len(self.bases)
        self.bases = np.concatenate([self.bases, np.asarray(bases, dtype=float).reshape(-1, 3)])
        self.scores = np.concatenate([self.scores, np.asarray(scores, dtype=float).ravel()])
        if len(self.bases) > len(self.seg):  # more than the room left: grow, keeping what is done
            more = len(self.bases) - len(self.seg)
            self.seg = np.concatenate([self.seg, np.empty((more,) + self.seg.shape[1:])])
            self.done = np.concatenate([self.done, np.zeros(more, dtype=bool)])
        return np.arange(start, len(self.bases))

    def segments(self, idx) -> np.ndarray:
        """The (K, T, C, 7) segment store, filled for candidates ``idx``."""
        todo = [i for i in np.unique(idx) if not self.done[i]]
        if todo:
            self.seg[todo] = self.packed(self.bases[todo], self.samples)
            self.done[todo] = True
        return self.seg

    def packed(self, bases, samples) -> np.ndarray:
        """(k, T, C, 7) kernel rows of the arm at each of ``bases`` (k, 3) on aligned ``samples`` (T,)."""
        s, at = self.settings, self.index[samples]
        q = np.concatenate([self.q(b, at) for b in bases])
        seg, keep = clearance.flagged(self.capsules, q, np.repeat(bases, len(at), axis=0), s.base_z,
                                      s.clearance_inside, self.tilt)
        return clearance.packed(seg, keep).reshape(len(bases), len(at), -1, 7)

    def q(self, base, samples) -> np.ndarray:
        s = self.settings
        return clearance.arm_q(self.traj, base, s.base_z, samples, s.min_shaft_distance, self.tilt, self.model)


def _pair_clearance(L: np.ndarray, R: np.ndarray, radius: tuple, pairs: np.ndarray, stop_below: float):
    """The kernel, or its numpy equivalent (one pair at a time) where numba is missing; radius:
    the left and the right arm's capsule radii."""
    out = np.empty(len(pairs))
    if scoring.HAVE_NUMBA:
        scoring.launch(_kernels.pair_clearance, L, R, *radius, np.ascontiguousarray(pairs, dtype=np.int64),
                       float(stop_below), out)
        return out
    for k, (i, j) in enumerate(pairs):
        a, b = L[i], R[j]  # (T, C, 7): ends and keep flag
        out[k] = clearance.capsule_distances(a[..., :6].reshape(a.shape[:2] + (2, 3)), a[..., 6] > 0,
                                             b[..., :6].reshape(b.shape[:2] + (2, 3)), b[..., 6] > 0, *radius).min()
    return out


class _Search:
    """The constraint checks for the pair search and its refinement."""

    def __init__(self, left: _Arm, right: _Arm, settings: Settings, regions, error=None):
        self.left, self.right, self.s = left, right, settings
        self.regions = regions
        self.radius = (left.capsules.radius, right.capsules.radius)
        self.checked = 0
        self.n_aligned = len(left.index)
        # With a cart error (app.cart_error.CartError) every constraint must hold over both arms'
        # error sets: their points (error_points) for the regions and the clearance.
        self.error = error

    @staticmethod
    def where(k: int, replayed: clearance.PairReplay) -> str:
        """Aligned sample k of a replay of the pair, in words (a team's search says whose)."""
        return f"at {replayed.t[k]:.1f} s"

    def static_ok(self, bl: np.ndarray, br: np.ndarray) -> np.ndarray:
        """Separation and regions, for arrays of bases (k, 3); with a cart error, for every
        point of both error sets (the ports may then come 2R closer)."""
        if self.error is None:
            ok = self.regions["left"].contains(bl[:, :2]) & self.regions["right"].contains(br[:, :2])
            spare = 0.0
        else:
            xy = self.error.offsets(TOLERANCE_DIRECTIONS, thetas=1)[:, :2]
            ok = np.ones(len(bl), dtype=bool)
            for arm, b in (("left", bl), ("right", br)):
                inside = self.regions[arm].contains((b[:, None, :2] + xy[None]).reshape(-1, 2))
                ok &= inside.reshape(len(b), len(xy)).all(axis=1)
            spare = 2.0 * self.error.radius_m
        if self.s.port_separation > 0:
            ok &= np.hypot(bl[:, 0] - br[:, 0], bl[:, 1] - br[:, 1]) >= self.s.port_separation + spare
        return ok

    def holds_under_error(self, bl, br, verify: bool = True) -> bool:
        """Whether the clearance holds at every combination of both arms' error points on the
        search samples (and with ``verify`` the worst combination on every sample); True without
        a cart error."""
        if self.error is None or self.s.clearance is None:
            return True
        # First the ports pushed towards each other, at every Θ end: where a pair that fails
        # mostly fails, at 9 combinations instead of 729.
        bl, br = np.asarray(bl, dtype=float), np.asarray(br, dtype=float)
        u = (br[:2] - bl[:2]) / max(float(np.hypot(*(br[:2] - bl[:2]))), 1e-12) * self.error.radius_m
        dtheta = np.radians(self.error.theta_deg) * np.array([-1.0, 0.0, 1.0])
        facing = [np.column_stack([np.tile(b[:2] + sign * u, (3, 1)), b[2] + dtheta])
                  for b, sign in ((bl, 1.0), (br, -1.0))]
        return (_clear_under(self, *facing, self.left.samples, verify=False)
                and _clear_under(self, error_points(bl, self.error), error_points(br, self.error), self.left.samples,
                                 verify=verify))

    def first_feasible(self, pairs: np.ndarray, cancel=None) -> int | None:
        """Index into ``pairs`` (k, 2) (in order of preference) of the first pair meeting every
        constraint on the whole recording; None if none does."""
        if self.s.clearance is None:
            return 0 if len(pairs) else None
        start = 0
        while start < len(pairs):
            if cancel is not None and cancel():
                raise Cancelled("pair search cancelled")
            batch = pairs[start : start + BATCH]
            L, R = self.left.segments(batch[:, 0]), self.right.segments(batch[:, 1])
            values = _pair_clearance(L, R, self.radius, batch, self.s.clearance)
            self.checked += len(batch)
            passing = np.flatnonzero(values >= self.s.clearance)
            resume = start + len(batch)
            for k in passing:
                i, j = batch[k]
                if not self.holds_under_error(self.left.bases[i], self.right.bases[j], verify=False):
                    continue  # clear on its marks, not over the cart error (on the search samples already)
                full = self.full(self.left.bases[i], self.right.bases[j])
                if full.distance.distance.min() >= self.s.clearance:
                    if self.holds_under_error(self.left.bases[i], self.right.bases[j]):
                        return start + int(k)
                    continue
                # Failed on samples outside the search set (or by float32 rounding): add its worst
                # ones and go on after it, on the new search set.
                self.use_samples(np.argsort(full.distance.distance)[:20])
                resume = start + int(k) + 1
                break
            start = resume
        return None

    def full(self, bl, br) -> clearance.PairReplay:
        """The clearance of a pair on every aligned sample."""
        s = self.s
        return clearance.pair_replay(self.left.traj, self.right.traj, bl, br, s.base_z,
                                     s.clearance if s.clearance is not None else ports.CLEARANCE,
                                     inside=s.clearance_inside, min_shaft_distance=s.min_shaft_distance,
                                     tilts={"left": self.left.tilt, "right": self.right.tilt},
                                     models={"left": self.left.model, "right": self.right.model})

    def use_samples(self, samples) -> None:
        """Search on these aligned samples, in this order (the kernel stops a pair at its first
        failing one, so the likeliest failures go first); new ones join at the front."""
        samples = np.asarray(samples, dtype=int)
        merged = np.concatenate([samples, self.left.samples[~np.isin(self.left.samples, samples)]])
        _, first = np.unique(merged, return_index=True)
        for arm in (self.left, self.right):
            arm.use_samples(merged[np.sort(first)])


@dataclass
class Side:
    """One arm's input to the pair search: its unconstrained optimum (3,) and its value there,
    its exactly scored candidate bases (K, 3) with their values (K,), and the exact value
    function ((M, 3) bases → (M,)) the refinement uses. The values are what the pair's sum
    adds up: an operator's score at α, or a team's objective (app.team)."""

    optimum: np.ndarray
    optimum_value: float
    candidates: np.ndarray
    values: np.ndarray
    value: object


def optimize_pair(results: dict, patterns: dict, trajectories: dict, settings: Settings, progress=None,
                  cancel=None, top: int = PAIR_TOP) -> PairResult:
    """The best placement of both arms under the settings' pair constraints.

    results: arm → app.optimize.ArmResult (with its exact candidates); patterns: arm → the
    training WorkingPattern it was optimised on; trajectories: arm → the training
    app.logs.Trajectory (world frame; the two are aligned in time, clearance.align).
    Scores are exact, at settings.alpha, which may differ from the arms' own (the exact grid
    parts serve every α; each arm's unconstrained optimum is then its grid optimum there).
    """
    s = settings
    sides = {}
    for arm in ("left", "right"):
        r, scorer = results[arm], Scorer(patterns[arm], s, arm)
        optimum = r.optimum_at(s.alpha).to_array()
        sides[arm] = Side(optimum, float(scorer(optimum[None])[0]), r.candidates,
                          scoring.combine(r.candidate_parts, s.alpha), scorer)
    return search_pair(sides, trajectories, s, progress, cancel, top)


def search_pair(sides: dict, trajectories: dict, settings: Settings, progress=None, cancel=None,
                top: int = PAIR_TOP, where=None, lost_in_words=None, optima="The single-arm optima",
                error=None) -> PairResult:
    """The pair of bases with the highest summed value (arm → :class:`Side`) that meets the
    settings' pair constraints over the aligned ``trajectories`` (arm → app.logs.Trajectory).

    where(k, replayed): aligned sample k of a replayed pair (clearance.PairReplay) in words for
    the messages (default "at T s");
    lost_in_words(lost, unconstrained total): what the constraints cost, in words (default:
    "L of the summed score (P %)"); optima: what the sides' optima are, to begin a sentence;
    error: an app.cart_error.CartError over which every constraint must hold (:meth:`_Search.static_ok`,
    :meth:`_Search.holds_under_error`); the result then has no tolerance (the error set is its own).
    """
    t_start = time.perf_counter()
    timings = {}
    s = settings
    report = (lambda f: progress(Progress("pair", "search", f))) if progress is not None else (lambda f: None)
    report(0.0)
    il, ir = clearance.align(trajectories["left"].t, trajectories["right"].t)
    scorers = {arm: side.value for arm, side in sides.items()}
    regions = {arm: s.port_region(arm) for arm in ("left", "right")}

    arms = {}
    for arm, index in (("left", il), ("right", ir)):
        side = sides[arm]
        best = candidate_indices(side.candidates, side.values, s.ranges[arm], top)
        bases = np.vstack([np.asarray(side.optimum, dtype=float)[None], side.candidates[best]])
        scores = np.concatenate([[side.optimum_value], side.values[best]])
        arms[arm] = _Arm(arm, trajectories[arm], index, bases, scores, s)
    left, right = arms["left"], arms["right"]
    search = _Search(left, right, s, regions, error)
    if where is not None:
        search.where = where
    unconstrained = {"left": left.bases[0], "right": right.bases[0],
                     "scores": {"left": float(left.scores[0]), "right": float(right.scores[0])}}
    constraints = {"clearance_m": s.clearance, "port_separation_m": s.port_separation, "inside": s.clearance_inside,
                   "port_regions": {arm: regions[arm].to_list() for arm in regions}}

    # The unconstrained pair: what it violates, and the samples where it comes closest.
    t0 = time.perf_counter()
    free = search.full(left.bases[0], right.bases[0])
    violations = _violations(search, free, left.bases[0], right.bases[0])
    search.use_samples(_search_samples(free.distance.distance))
    if error is not None and not violations:
        off = f"{error.radius_m * 100:g} cm and ±{error.theta_deg:g}° off their marks"
        if not search.static_ok(left.bases[:1], right.bases[:1])[0]:
            violations.append(f"the port separation or the regions {off}")
        if not search.holds_under_error(left.bases[0], right.bases[0]):
            violations.append(f"the clearance {off}")
    timings["unconstrained_check"] = time.perf_counter() - t0
    report(0.1)

    t0 = time.perf_counter()
    if not violations:
        bases = {"left": left.bases[0], "right": right.bases[0]}
        message = f"{optima} already meet every constraint: the pair is those bases, nothing given up."
        result = PairResult(True, bases, dict(unconstrained["scores"]), unconstrained, [], free.summary(),
                            constraints, message, 1)
        timings["search"] = time.perf_counter() - t0
        return _finish(result, search, timings, t_start, progress, scorers)

    # Every pair, best summed score first; separation and regions at once.
    i_left, j_right = np.meshgrid(np.arange(len(left.bases)), np.arange(len(right.bases)), indexing="ij")
    i_left, j_right = i_left.ravel(), j_right.ravel()
    keep = search.static_ok(left.bases[i_left], right.bases[j_right])
    n_static = int(keep.sum())
    i_left, j_right = i_left[keep], j_right[keep]
    ranked = np.argsort(-(left.scores[i_left] + right.scores[j_right]), kind="stable")
    pairs = np.column_stack([i_left[ranked], j_right[ranked]])
    k = search.first_feasible(pairs, cancel)
    timings["search"] = time.perf_counter() - t0
    report(0.7)
    if k is None:
        message = _infeasible_message(search, len(left.bases) * len(right.bases), n_static)
        result = PairResult(False, {"left": left.bases[0], "right": right.bases[0]}, dict(unconstrained["scores"]),
                            unconstrained, violations, free.summary(), constraints, message, search.checked)
        return _finish(result, search, timings, t_start, progress, scorers)

    # Refine one arm at a time with the other fixed, under the same checks.
    t0 = time.perf_counter()
    i, j = pairs[k]
    best = {"left": (left.bases[i], float(left.scores[i])), "right": (right.bases[j], float(right.scores[j]))}
    steps = {arm: (np.array(s.ranges[arm].upper) - np.array(s.ranges[arm].lower)) / max(s.grid - 1, 1)
             for arm in best}
    for _ in range(REFINE_ROUNDS):
        for arm, other in (("left", "right"), ("right", "left")):
            base, score = best[arm]
            axes = [np.clip(np.linspace(b - h, b + h, REFINE_POINTS), lo, hi) for b, h, lo, hi in
                    zip(base, steps[arm], s.ranges[arm].lower, s.ranges[arm].upper)]
            local = np.unique(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3), axis=0)
            local_scores = scorers[arm](local)
            better = local_scores > score
            if not better.any():
                continue
            local, local_scores = local[better], local_scores[better]
            o = np.argsort(-local_scores, kind="stable")
            local, local_scores = local[o], local_scores[o]
            fixed = np.repeat(best[other][0][None], len(local), axis=0)
            bl, br = (local, fixed) if arm == "left" else (fixed, local)
            ok = search.static_ok(bl, br)
            if not ok.any():
                continue
            local, local_scores = local[ok], local_scores[ok]
            new = arms[arm].add(local, local_scores)
            fixed_index = i if other == "left" else j
            cand = np.column_stack([np.full(len(new), fixed_index), new]) if arm == "right" else \
                np.column_stack([new, np.full(len(new), fixed_index)])
            m = search.first_feasible(cand, cancel)
            if m is not None:
                best[arm] = (arms[arm].bases[new[m]], float(local_scores[m]))
                if arm == "left":
                    i = new[m]
                else:
                    j = new[m]
        for arm in steps:
            steps[arm] = steps[arm] * 2.0 / (REFINE_POINTS - 1)
    timings["refine"] = time.perf_counter() - t0
    bases = {arm: best[arm][0] for arm in best}
    scores = {arm: best[arm][1] for arm in best}
    final = search.full(bases["left"], bases["right"])
    free_total = sum(unconstrained["scores"].values())
    lost_words = (lost_in_words or _lost_in_words)(free_total - sum(scores.values()), free_total)
    message = (f"{optima} violate {'; '.join(violations)}. The best pair that meets every "
               f"constraint gives up {lost_words}.")
    result = PairResult(True, bases, scores, unconstrained, violations, final.summary(), constraints, message,
                        search.checked)
    return _finish(result, search, timings, t_start, progress, scorers)


def _search_samples(d: np.ndarray) -> np.ndarray:
    """The search set for a pair whose clearance over the aligned samples is ``d``: the
    SEARCH_SAMPLES // 2 closest and an even spread, closest first (the kernel stops a pair at its
    first failing sample)."""
    n = len(d)
    closest = np.argsort(d, kind="stable")[: SEARCH_SAMPLES // 2]
    initial = np.unique(np.concatenate([closest, np.linspace(0, n - 1, min(n, SEARCH_SAMPLES - len(closest)))
                                        .astype(int)]))
    return initial[np.argsort(d[initial], kind="stable")]


def _lost_in_words(lost: float, total: float) -> str:
    return f"{lost:.1f} of the summed score ({100 * lost / total if total else 0.0:.1f} %)"


def _finish(result: PairResult, search: _Search, timings: dict, t_start: float, progress, scorers) -> PairResult:
    """Footprints, range-limit warnings, the tolerance and timings of a result; the progress stage ends."""
    if result.feasible and result.unconstrained_violations:  # the single-arm optima are warned about already
        for arm, b in result.bases.items():
            result.limit_warnings += checks.range_limit_warnings(arm, BasePose.from_array(b), search.s,
                                                                 "the pair placement's")
    n = search.n_aligned
    moments = np.linspace(0, n - 1, min(n, FOOTPRINT_MOMENTS)).astype(int)
    for arm in (search.left, search.right):
        base = result.bases[arm.arm]
        q = arm.q(base, arm.index[moments])
        result.footprints[arm.arm] = arm.capsules.segments(q, base, search.s.base_z, tilt=arm.tilt)
    if result.feasible and search.error is None:
        t0 = time.perf_counter()
        result.tolerance = pair_tolerance(search, result.bases, result.scores, scorers, search.s.tolerance_levels)
        timings["tolerance"] = time.perf_counter() - t0
    result.timings_s = {**timings, "total": time.perf_counter() - t_start}
    if progress is not None:
        progress(Progress("pair", "search", 1.0))
        progress(Progress("pair", DONE, 1.0))
    return result


def pair_tolerance(search: _Search, bases: dict, scores: dict, scorers: dict, levels, error=None) -> dict:
    """arm → one :class:`app.tolerance.Tolerance` per level for a feasible pair of ``bases``
    (arm → (3,)) with exact ``scores`` (arm → float).

    Each arm's region keeps its own score within the level of its score in the pair, with its
    port inside its region. Then the joint constraints, with both arms off at once: the ports'
    separation when both disks' edges face each other (the radii shrink to fit it), and the
    clearance over the recording at every combination of TOLERANCE_DIRECTIONS points of each
    disk's edge and its Θ interval's ends (where the worst fails, both disks and Θ intervals
    shrink by a common factor, found by bisection). With ``error`` (app.cart_error.CartError: a pair
    robust to it keeps the clearance over it) each arm's region is first cut to the error (its
    radius and ±Θ_err), and grows from there as far as the clearance allows, so that one arm's
    wide region never shrinks the other's below the error. See TOLERANCE_SAMPLES for the samples."""
    s = search.s
    out = {"left": [], "right": []}
    samples = _tolerance_samples(search, bases) if s.clearance is not None else None
    for level in levels:
        t = {}
        for arm in out:
            region = search.regions[arm]
            v = tol.tolerance(scorers[arm], bases[arm], level, allowed=lambda b, r=region: r.contains(b[:, :2]),
                              reference=scores[arm])
            edge = _edge(v, 1.05)[:, :2]
            t[arm] = replace(v, limited_by=f"the {arm} port region") if not region.contains(edge).all() else v
        room = ports.port_separation(bases["left"], bases["right"]) - s.port_separation
        reach = t["left"].radius_m + t["right"].radius_m
        if s.port_separation > 0 and reach > room:
            t = {arm: tol.shrunk(v, max(room, 0.0) / reach, "the port separation", theta=False) for arm, v in t.items()}
        if s.clearance is not None and not _clear_off_mark(search, t, samples):
            turned = None if error is None else {arm: _within(v, error) for arm, v in t.items()}
            if turned is not None and _clear_off_mark(search, turned, samples):
                f = _bisect(lambda f, n=turned, w=t: _clear_off_mark(search, _between(n, w, f), samples), known=0.0)
                t = _between(turned, t, f)
            else:
                start = turned or t
                t = _shrunk(start, _bisect(lambda f, s0=start: _clear_off_mark(search, _shrunk(s0, f), samples)))
        for arm in out:
            out[arm].append(t[arm])
    return out


def _bisect(holds, known: float | None = None) -> float:
    """The largest factor in [0, 1] (to 2⁻ᵀᴼᴸᴱᴿᴬᴺᶜᴱ_ᴮᴵˢᴱᶜᵀᴵᴼᴺˢ) at which ``holds(factor)``, given that it
    fails at 1; ``known``: a factor where it holds already (else the smallest is tried, and a pair
    on its limit that fails there too gets 0 without bisection)."""
    lo, hi = (2.0 ** -TOLERANCE_BISECTIONS, 1.0) if known is None else (known, 1.0)
    if known is None and not holds(lo):
        return 0.0
    while hi - lo > 2.0 ** -TOLERANCE_BISECTIONS:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return lo


def _shrunk(t: dict, factor: float) -> dict:
    return {arm: tol.shrunk(v, factor, "the clearance") for arm, v in t.items()}


def _within(t: tol.Tolerance, error) -> tol.Tolerance:
    """t cut to a cart error (app.cart_error.CartError): its radius to the error's, its Θ interval to
    ±Θ_err around its base."""
    h = np.radians(error.theta_deg)
    lo, hi = max(t.theta_rad[0], t.base[2] - h), min(t.theta_rad[1], t.base[2] + h)
    r = min(t.radius_m, error.radius_m)
    # The radius is what the port is placed by: "score" stays what limits it unless it was cut.
    return replace(t, radius_m=r, theta_rad=(lo, hi), limited_by="the clearance" if r < t.radius_m else t.limited_by)


def _between(narrow: dict, wide: dict, f: float) -> dict:
    """The tolerances a fraction f of the way from ``narrow``'s radii and Θ intervals to ``wide``'s."""
    return {arm: replace(narrow[arm], radius_m=(1 - f) * narrow[arm].radius_m + f * wide[arm].radius_m,
                         theta_rad=tuple((1 - f) * a + f * b for a, b in zip(narrow[arm].theta_rad,
                                                                             wide[arm].theta_rad)))
            for arm in narrow}


def _edge(t: tol.Tolerance, scale: float = 1.0) -> np.ndarray:
    """(TOLERANCE_DIRECTIONS, 3) bases on the edge of t's disk (times ``scale``), at t's Θ."""
    a = np.linspace(0.0, 2 * np.pi, TOLERANCE_DIRECTIONS, endpoint=False)
    r = t.radius_m * scale
    return np.column_stack([t.base[0] + r * np.cos(a), t.base[1] + r * np.sin(a), np.full(len(a), t.base[2])])


def _off_mark(t: tol.Tolerance) -> np.ndarray:
    """The bases an arm is checked at off its mark: its disk's edge and its Θ interval's ends."""
    x, y, _ = t.base
    return np.vstack([_edge(t), [[x, y, t.theta_rad[0]], [x, y, t.theta_rad[1]]]])


def _tolerance_samples(search: _Search, bases: dict) -> np.ndarray:
    """The aligned samples of the joint checks: where the pair at its marks comes closest, and a spread."""
    d = search.full(bases["left"], bases["right"]).distance.distance
    n = len(d)
    closest = np.argsort(d, kind="stable")[:TOLERANCE_SAMPLES]
    return np.unique(np.concatenate([closest, np.linspace(0, n - 1, min(n, TOLERANCE_SAMPLES)).astype(int)]))


def _clear_off_mark(search: _Search, t: dict, samples: np.ndarray) -> bool:
    """Whether every combination of both arms' off-mark bases keeps the clearance on ``samples``,
    and the worst one on every sample of the recording."""
    return _clear_under(search, _off_mark(t["left"]), _off_mark(t["right"]), samples)


def error_points(base, error) -> np.ndarray:
    """(27, 3) the points of a cart error (app.cart_error.CartError) around ``base`` (3,) at which
    the pair's constraints are checked: the centre and TOLERANCE_DIRECTIONS points of the disk's
    edge, each at −Θ_err, 0 and +Θ_err."""
    return np.asarray(base, dtype=float)[None] + error.offsets(TOLERANCE_DIRECTIONS, thetas=3)


def _clear_under(search: _Search, off_left: np.ndarray, off_right: np.ndarray, samples: np.ndarray,
                 verify: bool = True) -> bool:
    """Whether every combination of the left arm at ``off_left`` (k, 3) and the right at
    ``off_right`` (l, 3) keeps the clearance on ``samples``, and (with ``verify``) the worst one
    on every sample."""
    return _worst_clearance(search, off_left, off_right, samples, verify, search.s.clearance) >= search.s.clearance


def _worst_clearance(search: _Search, off_left: np.ndarray, off_right: np.ndarray, samples: np.ndarray,
                     verify: bool = True, stop_below: float = -np.inf) -> float:
    """The smallest clearance [m] over every combination of the left arm at ``off_left`` (k, 3)
    and the right at ``off_right`` (l, 3) on ``samples``, and (with ``verify``) of the worst
    combination on every sample; a combination stops at its first sample below ``stop_below``
    (its value is then below it, not its minimum)."""
    rows = {arm.arm: arm.packed(off, samples).astype(np.float32)
            for arm, off in ((search.left, off_left), (search.right, off_right))}
    pairs = np.stack(np.meshgrid(np.arange(len(off_left)), np.arange(len(off_right)), indexing="ij"),
                     axis=-1).reshape(-1, 2)
    values = _pair_clearance(rows["left"], rows["right"], search.radius, pairs, stop_below)
    worst = float(values.min())
    if worst < stop_below or not verify:
        return worst
    i, j = pairs[int(np.argmin(values))]
    return min(worst, float(search.full(off_left[i], off_right[j]).distance.distance.min()))


def clearance_under_error(trajectories: dict, bases: dict, settings: Settings, error) -> float:
    """The smallest clearance [m] of a pair of bases (arm → (3,)) with each arm anywhere on its
    cart error's points (:func:`error_points`), over the recording: the worst combination on the
    samples where the pair comes closest and a spread, then on every sample."""
    search = _nominal_search(trajectories, bases, settings)
    return _worst_clearance(search, error_points(bases["left"], error), error_points(bases["right"], error),
                            _tolerance_samples(search, bases))


def _violations(search: _Search, free: clearance.PairReplay, bl, br) -> list[str]:
    """The constraints a pair of bases breaks, in words."""
    s, out = search.s, []
    sep = ports.port_separation(bl, br)
    if s.port_separation > 0 and sep < s.port_separation:
        out.append(f"the port separation ({sep * 100:.1f} cm < {s.port_separation * 100:.1f} cm)")
    for arm, b in (("left", bl), ("right", br)):
        if not search.regions[arm].contains(np.asarray(b)[None, :2])[0]:
            out.append(f"the {arm} port region")
    if s.clearance is not None:
        d = free.distance.distance
        if d.min() < s.clearance:
            k = int(np.argmin(d))
            share = float(np.mean(d < s.clearance))
            out.append(f"the clearance ({d.min() * 100:.1f} cm < {s.clearance * 100:.1f} cm {search.where(k, free)}, "
                       f"{free.distance.left_link[k]} against {free.distance.right_link[k]}; "
                       f"{share:.1%} of the samples)")
    return out


def _infeasible_message(search: _Search, n_pairs: int, n_static: int) -> str:
    s = search.s
    if n_static == 0:
        what = []
        if s.port_separation > 0:
            what.append(f"ports {s.port_separation * 100:.1f} cm apart")
        return (f"No feasible pair: among the {n_pairs:,} candidate pairs none has "
                f"{' inside the port regions and '.join(what) or 'both ports inside their regions'}; "
                "the separation or the regions bind. Widen the ranges or regions, or lower the separation.")
    return (f"No feasible pair: {n_static:,} of the {n_pairs:,} candidate pairs meet the separation and the "
            f"regions, and none of them keeps {s.clearance * 100:.1f} cm of clearance between the arms over the "
            "whole recording; the clearance binds. Lower it, or widen the ranges.")



def clearance_map(arm_name: str, trajectory, index, bases, other_trajectory, other_index, other_base,
                  settings: Settings, samples) -> np.ndarray:
    """(M,) the smallest clearance [m] between arm ``arm_name`` at each of ``bases`` (M, 3) and the
    other arm at ``other_base``, over the aligned ``samples`` of their recordings (index,
    other_index: clearance.align's pairing). For the dashboard's score-map shading; the
    compiled kernel, no early stop."""
    other_name = "right" if arm_name == "left" else "left"
    arm = _Arm(arm_name, trajectory, index, bases, np.zeros(len(bases)), settings)
    other = _Arm(other_name, other_trajectory, other_index, np.asarray(other_base, dtype=float)[None], np.zeros(1),
                 settings)
    samples = np.asarray(samples, dtype=int)
    for a in (arm, other):
        a.use_samples(samples)
    pairs = np.column_stack([np.arange(len(bases)), np.zeros(len(bases), dtype=int)])
    return _pair_clearance(arm.segments(pairs[:, 0]), other.segments([0]), (arm.capsules.radius, other.capsules.radius),
                           pairs, -np.inf)


def robust_pair(results: dict, patterns: dict, trajectories: dict, settings: Settings, nominal: PairResult,
                cancel=None) -> RobustPair:
    """Both arms robust to the settings' cart error: :func:`search_pair` on each arm's worst exact
    score over its error set (app.robust: the grid's minimum filter for the candidates, the exact
    worst over the search set for the start, the arm's robust base, and the refinement), with the
    separation, the regions and the clearance checked over both error sets. results and
    patterns as :func:`optimize_pair`; nominal: the nominal pair it is compared with."""
    s, error = settings, settings.cart_error
    if error is None:
        raise ValueError("a robust pair needs a cart error (robust_radius, robust_theta_deg)")
    n = min(optimize.ANSWER_GRID, s.grid)
    sides, scorers = {}, {}
    for arm in ("left", "right"):
        r, score = results[arm], Scorer(patterns[arm], s, arm)
        grid = grid_bases(s.ranges[arm], n)
        known = r.candidates is not None and len(r.candidates) >= len(grid) and np.array_equal(r.candidates[:len(grid)],
                                                                                              grid)
        total = scoring.combine(r.candidate_parts[:len(grid)], s.alpha) if known else score(grid)
        value = robust.worst_case(score, error)
        start = (r.robust.base.to_array() if r.robust is not None and r.robust.error == error
                 else robust.robust_optimum(score, grid, total, (n,) * 3, s.ranges[arm], error,
                                            r.optimum_at(s.alpha).to_array()).base.to_array())
        sides[arm] = Side(start, float(value(start[None])[0]), grid,
                          robust.filtered_worst(total, (n,) * 3, s.ranges[arm], error), value)
        scorers[arm] = score
    result = search_pair(sides, trajectories, s, cancel=cancel, optima="The arms' robust bases", error=error,
                         lost_in_words=lambda lost, total: f"{lost:.1f} of the summed worst-case score "
                                                           f"({100 * lost / total if total else 0.0:.1f} %)")
    report = error.offsets(robust.REPORT_RING, robust.REPORT_RINGS, robust.REPORT_THETAS)
    at = lambda arm, b: (float(scorers[arm](np.asarray(b)[None])[0]),  # noqa: E731
                         float(robust.worst(scorers[arm], b, report)[0]))
    mine = {arm: at(arm, result.bases[arm]) for arm in scorers}
    theirs = {arm: at(arm, nominal.bases[arm]) for arm in scorers}
    if result.feasible:
        # How far off the robust pair may be with the score on its marks as the reference: the
        # constraints hold over the cart error by construction; the score's level may bind first.
        t0 = time.perf_counter()
        result = replace(result, tolerance=pair_tolerance(_nominal_search(trajectories, result.bases, s),
                                                          result.bases, {a: v[0] for a, v in mine.items()},
                                                          scorers, s.tolerance_levels, error))
        result.timings_s["tolerance"] = time.perf_counter() - t0
    holds = nominal.feasible and _holds_under_error(trajectories, nominal.bases, s, error)
    # Where none is robust: how far the clearance would have to come down for the nominal pair.
    below = (clearance_under_error(trajectories, nominal.bases, s, error)
             if not result.feasible and nominal.feasible and s.clearance is not None else None)
    return RobustPair(error, result, {a: v[0] for a, v in mine.items()}, {a: v[1] for a, v in mine.items()},
                      {a: v[0] for a, v in theirs.items()}, {a: v[1] for a, v in theirs.items()}, holds, below)


def _holds_under_error(trajectories: dict, bases: dict, settings: Settings, error) -> bool:
    """Whether a pair of bases (arm → (3,)) keeps the separation, the regions and the clearance over
    both arms' cart-error sets, checked as the robust search checks them."""
    search = _nominal_search(trajectories, bases, settings, error)
    bl, br = (np.asarray(bases[arm], dtype=float) for arm in ("left", "right"))
    return bool(search.static_ok(bl[None], br[None])[0]) and search.holds_under_error(bl, br)


def _nominal_search(trajectories: dict, bases: dict, settings: Settings, error=None) -> _Search:
    """The constraint checks of one pair of bases (arm → (3,)), searching on the samples where
    it comes closest; over a cart error's sets with ``error``."""
    il, ir = clearance.align(trajectories["left"].t, trajectories["right"].t)
    arms = [_Arm(arm, trajectories[arm], index, np.asarray(bases[arm], dtype=float)[None], np.zeros(1), settings)
            for arm, index in (("left", il), ("right", ir))]
    search = _Search(*arms, settings, {arm: settings.port_region(arm) for arm in ("left", "right")}, error)
    search.use_samples(_search_samples(search.full(bases["left"], bases["right"]).distance.distance))
    return search
