"""Grids and local search over a base range: what the single-arm, robust, team and pair searches share.

Bases are (X [m], Y [m], Θ [rad]) inside a :class:`app.settings.BaseRange`; a grid of n³
bases is laid out X slowest, Θ fastest, so an (n³,) array of scores reshapes to (n, n, n).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from app.settings import BaseRange

#: The exact coarse grid the answer scores (app.optimize.answer_arm), and the robust, team and pair
#: searches with it: ANSWER_GRID³ bases over the range.
ANSWER_GRID = 32


def normalise(bases: np.ndarray, rng_: BaseRange) -> np.ndarray:
    """(M, 3) bases (X [m], Y [m], Θ [rad]) → [-1, 1]³ over the range."""
    lo, hi = np.array(rng_.lower), np.array(rng_.upper)
    return 2.0 * (bases - lo) / (hi - lo) - 1.0


def denormalise(u: np.ndarray, rng_: BaseRange) -> np.ndarray:
    lo, hi = np.array(rng_.lower), np.array(rng_.upper)
    return lo + (np.asarray(u) + 1.0) * 0.5 * (hi - lo)


def uniform_bases(n: int, rng_: BaseRange, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(rng_.lower, rng_.upper, size=(n, 3))


def grid_axes(rng_: BaseRange, n: int) -> list[np.ndarray]:
    return [np.linspace(lo, hi, n) for lo, hi in zip(rng_.lower, rng_.upper)]


def grid_bases(rng_: BaseRange, n: int) -> np.ndarray:
    """Regular n³ grid of bases, (n³, 3), X slowest and Θ fastest."""
    ax = grid_axes(rng_, n)
    return np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1).reshape(-1, 3)


def refine(score, start: np.ndarray, rng_: BaseRange, grid: int, rounds: int = 4, points: int = 9,
           floor: bool = False):
    """Local exact refinement: a points³ grid around the best pose, shrinking each round.

    Starts at one grid step of the global grid; never leaves the range; never returns a
    pose worse than ``start``. floor: score takes the best value so far, ``score(bases, best)``,
    and may give a base that does not reach it any value below it (app.robust.WorstCase).
    """
    lo, hi = np.array(rng_.lower), np.array(rng_.upper)
    step = (hi - lo) / (grid - 1)
    best = np.asarray(start, float)
    best_score = float(score(best[None])[0])
    for _ in range(rounds):
        axes = [np.clip(np.linspace(b - s, b + s, points), a, z) for b, s, a, z in zip(best, step, lo, hi)]
        cand = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        sc = score(cand, best_score) if floor else score(cand)
        i = int(np.argmax(sc))
        if sc[i] > best_score:
            best, best_score = cand[i], float(sc[i])
        step = step * 2.0 / (points - 1)
    return best, best_score


def local_maxima(values: np.ndarray, shape: tuple, k: int) -> np.ndarray:
    """Flat indices of the k best local maxima (over 3×3×3 neighbourhoods) of values (n,) laid
    out on a grid of that shape, best first."""
    v = values.reshape(shape)
    peaks = np.flatnonzero((v == ndimage.maximum_filter(v, size=3, mode="nearest")).ravel())
    return peaks[np.argsort(-values[peaks], kind="stable")[:k]]
