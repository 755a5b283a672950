"""The pair's constraint checks: each arm's capsules along its recording at candidate bases, and
the clearance, separation and regions of a pair of them, with the compiled clearance kernel."""

from __future__ import annotations

import numpy as np

from app import _clearance_kernels, capsules, clearance, ports, scoring
from app.errors import Cancelled
from app.settings import Settings

SEARCH_SAMPLES = 400  # recording samples in the search set (half closest, half spread)
BATCH = 256  # pairs per kernel call
REFINE_ROUNDS = 3  # the pair search's refinement (app.pair), whose candidates the arms make room for …
REFINE_POINTS = 5  # … per axis and round, around the current base
# The pair's tolerance (pair_tolerance): both arms off their marks at once, each at this many
# points of its disk's edge and at its Θ interval's ends, every combination …
TOLERANCE_DIRECTIONS = 8


class Arm:
    """One arm's side of the search: its candidate bases, their scores, and their capsule
    segments on the search samples (computed when first needed)."""

    def __init__(self, arm, trajectory, index, bases, scores, settings: Settings):
        self.arm, self.traj, self.index = arm, trajectory, index  # index: aligned samples of the recording
        self.bases, self.scores = np.asarray(bases, dtype=float), np.asarray(scores, dtype=float)
        self.settings = settings
        self.tilt = settings.tilt(arm)  # the arm's mount
        self.model = settings.arm_model(arm)  # its arm and instrument
        self.capsules = capsules.model(self.model)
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
        q = clearance.arm_qs(self.traj, bases, s.base_z, at, s.min_shaft_distance, self.tilt, self.model).reshape(-1, 6)
        rows = clearance.flagged_rows(self.capsules, q, np.repeat(bases, len(at), axis=0), s.base_z,
                                      s.clearance_inside, self.tilt)
        return rows.reshape(len(bases), len(at), -1, 7)

    def q(self, base, samples) -> np.ndarray:
        s = self.settings
        return clearance.arm_q(self.traj, base, s.base_z, samples, s.min_shaft_distance, self.tilt, self.model)


def pair_clearance(L: np.ndarray, R: np.ndarray, radius: tuple, pairs: np.ndarray, stop_below: float):
    """The kernel, or its numpy equivalent (one pair at a time) where numba is missing; radius:
    the left and the right arm's capsule radii."""
    out = np.empty(len(pairs))
    if scoring.HAVE_NUMBA:
        scoring.launch(_clearance_kernels.pair_clearance, L, R, *radius, np.ascontiguousarray(pairs, dtype=np.int64),
                       float(stop_below), out)
        return out
    for k, (i, j) in enumerate(pairs):
        a, b = L[i], R[j]  # (T, C, 7): ends and keep flag
        out[k] = clearance.capsule_distances(a[..., :6].reshape(a.shape[:2] + (2, 3)), a[..., 6] > 0,
                                             b[..., :6].reshape(b.shape[:2] + (2, 3)), b[..., 6] > 0, *radius).min()
    return out


class Search:
    """The constraint checks for the pair search and its refinement."""

    def __init__(self, left: Arm, right: Arm, settings: Settings, regions, error=None):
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
        return self.in_region("left", bl) & self.in_region("right", br) & self.separated(bl, br)

    def in_region(self, arm: str, bases: np.ndarray) -> np.ndarray:
        """(k,) bool: the arm's port region holds each of ``bases`` (k, 3), over the cart error's
        points where there is one."""
        if self.error is None:
            return self.regions[arm].contains(bases[:, :2])
        xy = self.error.offsets(TOLERANCE_DIRECTIONS, thetas=1)[:, :2]
        inside = self.regions[arm].contains((bases[:, None, :2] + xy[None]).reshape(-1, 2))
        return inside.reshape(len(bases), len(xy)).all(axis=1)

    def separated(self, bl: np.ndarray, br: np.ndarray) -> np.ndarray:
        """(k,) bool: the ports of each pair of bases (k, 3) keep the separation, 2R more with a cart error."""
        if self.s.port_separation <= 0:
            return np.ones(len(bl), dtype=bool)
        spare = 0.0 if self.error is None else 2.0 * self.error.radius_m
        return np.hypot(bl[:, 0] - br[:, 0], bl[:, 1] - br[:, 1]) >= self.s.port_separation + spare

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
        return (clear_under(self, *facing, self.left.samples, verify=False)
                and clear_under(self, error_points(bl, self.error), error_points(br, self.error), self.left.samples,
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
            values = pair_clearance(L, R, self.radius, batch, self.s.clearance)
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
                                     s.replay_threshold,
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


def error_points(base, error) -> np.ndarray:
    """(27, 3) the points of a cart error (app.cart_error.CartError) around ``base`` (3,) at which
    the pair's constraints are checked: the centre and TOLERANCE_DIRECTIONS points of the disk's
    edge, each at −Θ_err, 0 and +Θ_err."""
    return np.asarray(base, dtype=float)[None] + error.offsets(TOLERANCE_DIRECTIONS, thetas=3)


def clear_under(search: Search, off_left: np.ndarray, off_right: np.ndarray, samples: np.ndarray,
                 verify: bool = True) -> bool:
    """Whether every combination of the left arm at ``off_left`` (k, 3) and the right at
    ``off_right`` (l, 3) keeps the clearance on ``samples``, and (with ``verify``) the worst one
    on every sample."""
    return worst_clearance(search, off_left, off_right, samples, verify, search.s.clearance) >= search.s.clearance


def worst_clearance(search: Search, off_left: np.ndarray, off_right: np.ndarray, samples: np.ndarray,
                     verify: bool = True, stop_below: float = -np.inf) -> float:
    """The smallest clearance [m] over every combination of the left arm at ``off_left`` (k, 3)
    and the right at ``off_right`` (l, 3) on ``samples``, and (with ``verify``) of the worst
    combination on every sample; a combination stops at its first sample below ``stop_below``
    (its value is then below it, not its minimum)."""
    rows = {arm.arm: arm.packed(off, samples).astype(np.float32)
            for arm, off in ((search.left, off_left), (search.right, off_right))}
    pairs = np.stack(np.meshgrid(np.arange(len(off_left)), np.arange(len(off_right)), indexing="ij"),
                     axis=-1).reshape(-1, 2)
    values = pair_clearance(rows["left"], rows["right"], search.radius, pairs, stop_below)
    worst = float(values.min())
    if worst < stop_below or not verify:
        return worst
    i, j = pairs[int(np.argmin(values))]
    return min(worst, float(search.full(off_left[i], off_right[j]).distance.distance.min()))


def search_samples(d: np.ndarray) -> np.ndarray:
    """The search set for a pair whose clearance over the aligned samples is ``d``: the
    SEARCH_SAMPLES // 2 closest and an even spread, closest first (the kernel stops a pair at its
    first failing sample)."""
    n = len(d)
    closest = np.argsort(d, kind="stable")[: SEARCH_SAMPLES // 2]
    initial = np.unique(np.concatenate([closest, np.linspace(0, n - 1, min(n, SEARCH_SAMPLES - len(closest)))
                                        .astype(int)]))
    return initial[np.argsort(d[initial], kind="stable")]


def constraint_violations(search: Search, free: clearance.PairReplay, bl, br) -> list[str]:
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
