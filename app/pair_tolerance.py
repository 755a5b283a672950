"""How far off the pair's bases may be: each arm's region within the level, then the joint
constraints with both arms off their marks at once (:func:`pair_tolerance`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from app import ports
from app import tolerance as tol
from app.pair_checks import TOLERANCE_DIRECTIONS, Search, clear_under

# Both arms off their marks at TOLERANCE_DIRECTIONS points (app.pair_checks) are checked on the
# samples where the pair comes closest (up to this many) and an even spread of as many again; the
# worst combination is then checked on every sample. Where the clearance fails, both disks and Θ
# intervals shrink by bisection on a common factor (to 1/2⁴).
TOLERANCE_SAMPLES = 300
TOLERANCE_BISECTIONS = 4


def pair_tolerance(search: Search, bases: dict, scores: dict, scorers: dict, levels, error=None) -> dict:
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
    samples = tolerance_samples(search, bases) if s.clearance is not None else None
    for level in levels:
        t = {}
        for arm in out:
            region = search.regions[arm]
            v = tol.tolerance(scorers[arm], bases[arm], level, allowed=lambda b, r=region: r.contains(b[:, :2]),
                              reference=scores[arm])
            edge = disk_edge(v, 1.05)[:, :2]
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


def disk_edge(t: tol.Tolerance, scale: float = 1.0) -> np.ndarray:
    """(TOLERANCE_DIRECTIONS, 3) bases on the edge of t's disk (times ``scale``), at t's Θ."""
    a = np.linspace(0.0, 2 * np.pi, TOLERANCE_DIRECTIONS, endpoint=False)
    r = t.radius_m * scale
    return np.column_stack([t.base[0] + r * np.cos(a), t.base[1] + r * np.sin(a), np.full(len(a), t.base[2])])


def _off_mark(t: tol.Tolerance) -> np.ndarray:
    """The bases an arm is checked at off its mark: its disk's edge and its Θ interval's ends."""
    x, y, _ = t.base
    return np.vstack([disk_edge(t), [[x, y, t.theta_rad[0]], [x, y, t.theta_rad[1]]]])


def tolerance_samples(search: Search, bases: dict) -> np.ndarray:
    """The aligned samples of the joint checks: where the pair at its marks comes closest, and a spread."""
    d = search.full(bases["left"], bases["right"]).distance.distance
    n = len(d)
    closest = np.argsort(d, kind="stable")[:TOLERANCE_SAMPLES]
    return np.unique(np.concatenate([closest, np.linspace(0, n - 1, min(n, TOLERANCE_SAMPLES)).astype(int)]))


def _clear_off_mark(search: Search, t: dict, samples: np.ndarray) -> bool:
    """Whether every combination of both arms' off-mark bases keeps the clearance on ``samples``,
    and the worst one on every sample of the recording."""
    return clear_under(search, _off_mark(t["left"]), _off_mark(t["right"]), samples)
