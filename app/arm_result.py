"""What one arm's optimisation gives (:mod:`app.optimize`): the answer, and with the paper's
surrogates Table I, the surrogate optimum and the test-task comparison; with its JSON."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app import robust, scoring
from app import tolerance as tol
from app.base_pose import BasePose, ScoredBase


@dataclass
class ArmResult:
    """One arm's optimisation. From :func:`answer_arm` (``surrogates`` False) it holds the
    exact answer alone: ``optimum`` is None, ``regressors`` empty and the contour has no
    predicted map; :func:`optimize_arm` adds the paper's surrogate pipeline."""

    arm: str
    optimum: ScoredBase | None  # surrogate optimum (with predicted)
    refined: ScoredBase  # the recommended base (with start: where its refinement began)
    grid_exact_best: ScoredBase  # (with checked: the bases the exact grid scored)
    regressors: dict  # name → {rmse, sd}
    best_model: str | None
    reachability: float  # at the refined optimum, training pattern
    contour: dict  # theta_deg, x (R,), y (R,), exact (R, R), predicted (R, R) or None
    random: dict | None = None
    timings_s: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)  # app.checks.result_warnings
    alpha: float = 0.5  # the α of the optimum, Table I and the contour
    # How far off the refined base may be, one per settings.tolerance_levels (app.tolerance).
    tolerance: list[tol.Tolerance] = field(default_factory=list)
    # With settings.cart_error: the robust base against the refined one (app.robust); else None.
    robust: robust.RobustResult | None = None
    # The exactly scored bases (the answer's grid and refinements, the surrogate stage's
    # exact_candidates) with both parts of their score, so the exact optimum at any α is one
    # argmax away (grid_optimum); not in JSON.
    candidates: np.ndarray | None = field(default=None, repr=False)  # (K, 3)
    candidate_parts: np.ndarray | None = field(default=None, repr=False)  # (K, 2)

    @property
    def surrogates(self) -> bool:
        """Whether the paper's surrogates ran (Table I, surrogate optimum), or this is the answer alone."""
        return self.optimum is not None

    def optimum_at(self, alpha: float) -> ScoredBase:
        """The arm's own exact optimum at weight ``alpha``, what every view of the result
        shows: the refined optimum at the result's α (and where no exact grid was kept, as in
        a study's result), else the best exact candidate at ``alpha`` (:meth:`grid_optimum`)."""
        if np.isclose(alpha, self.alpha) or self.candidates is None:
            return self.refined
        return self.grid_optimum(alpha)

    def grid_optimum(self, alpha: float) -> ScoredBase:
        """The best exactly scored candidate at weight ``alpha`` (a grid base, or a refined one
        at one of ANSWER_ALPHAS), scored at ``alpha``."""
        if self.candidates is None:
            raise ValueError(f"{self.arm} arm: the result holds no exact grid")
        total = scoring.combine(self.candidate_parts, alpha)
        i = int(np.argmax(total))
        return ScoredBase(BasePose.from_array(self.candidates[i]), float(total[i]), alpha=float(alpha))

    @classmethod
    def from_dict(cls, arm: str, d: dict, alpha: float) -> ArmResult:
        """An ArmResult from its JSON (``to_dict`` plus ``contour`` and ``timings_s``, as a
        study job stores it). It holds no exact grid: ``grid_optimum`` is not available."""
        c = d.get("contour") or {}
        contour = {k: (np.asarray(v, dtype=float) if isinstance(v, list) else v) for k, v in c.items()}
        optimum = ScoredBase.from_dict(d["optimum"]) if d.get("optimum") else None
        return cls(arm=arm, optimum=optimum, refined=ScoredBase.from_dict(d["refined"]),
                   grid_exact_best=ScoredBase.from_dict(d["grid_exact_best"]),
                   regressors=d.get("regressors", {}), best_model=d.get("best_model"), reachability=d["reachability"],
                   contour=contour, random=d.get("random"), timings_s=d.get("timings_s", {}),
                   warnings=list(d.get("warnings", [])), alpha=float(alpha),
                   tolerance=[tol.Tolerance.from_dict(t, BasePose.from_dict(d["refined"]).to_array())
                              for t in d.get("tolerance", [])],
                   robust=robust.RobustResult.from_dict(d["robust"]) if d.get("robust") else None)

    def to_dict(self) -> dict:
        d = {
            "optimum": None if self.optimum is None else self.optimum.to_dict(),
            "refined": self.refined.to_dict(),
            "grid_exact_best": self.grid_exact_best.to_dict(),
            "regressors": self.regressors,
            "best_model": self.best_model,
            "surrogates": self.surrogates,
            "reachability": self.reachability,
            "warnings": self.warnings,
            "tolerance": [t.to_dict() for t in self.tolerance],
        }
        if self.random is not None:
            d["random"] = self.random
        if self.robust is not None:
            d["robust"] = self.robust.to_dict()
        return d
