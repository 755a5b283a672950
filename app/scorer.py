"""The exact score of one arm's working pattern under the settings: what every search, map and
ghost scores with (its pattern, α, base height, safety distance, weighting, mount and model)."""

from __future__ import annotations

import copy

import numpy as np

from app import scoring
from app.pattern import WorkingPattern
from app.settings import Settings


class Scorer:
    """The exact score for one arm's pattern under the settings: at their α (call), or both
    parts (``parts``); on the arm's mount (settings.tilt(arm)), for the arm's model
    (settings.arm_model(arm)). arm may be left out only where the settings tilt no arm and set no
    arm's model."""

    def __init__(self, pattern: WorkingPattern, settings: Settings, arm: str | None = None):
        if arm is None and (settings.base_tilt or settings.arm_models):
            raise ValueError("Scorer: the settings tilt an arm's mount or set an arm's model: say which arm this is")
        self.pattern = pattern
        self.p, self.R, self.vis = pattern.rep_positions, pattern.rep_rotations, pattern.rep_visited
        self.weights = pattern.weights(settings.weighting)
        self.settings = settings
        self.tilt = None if arm is None else settings.tilt(arm)
        self.model = settings.arm_model(arm)

    def parts(self, bases, progress=None, cancel=None, dtype=np.float64):
        """(M, 2) both parts of the score of each base; dtype np.float32: a screen's
        (app.scoring.score_bases)."""
        s = self.settings
        return scoring.score_bases(bases, self.p, self.R, self.vis, s.alpha, s.base_z, parts=True,
                                   min_shaft_distance=s.min_shaft_distance, weights=self.weights,
                                   progress=progress, cancel=cancel, tilt=self.tilt, model=self.model, dtype=dtype)

    def only(self, poses: np.ndarray) -> Scorer:
        """This scorer over the representative poses ``poses`` (K,) (indices) alone, with their
        weights as they are here: a score is a sum over poses, so a part of one."""
        part = copy.copy(self)
        part.pattern = None  # not a pattern's poses any more
        part.p, part.R, part.vis, part.weights = self.p[poses], self.R[poses], self.vis[poses], self.weights[poses]
        return part

    def __call__(self, bases, progress=None, cancel=None):
        return scoring.combine(self.parts(bases, progress, cancel), self.settings.alpha)

    def reachability(self, base) -> float:
        s = self.settings
        return scoring.reachability(base, self.p, self.R, s.base_z, min_shaft_distance=s.min_shaft_distance,
                                    tilt=self.tilt, model=self.model)

    def poses(self, base):
        """Each representative pose's scores from one base (3,): app.scoring.PoseScores (joints,
        reachability, both parts), on the arm's mount, for its model."""
        s = self.settings
        return scoring.score_poses(base, self.p, self.R, s.base_z, min_shaft_distance=s.min_shaft_distance,
                                   tilt=self.tilt, model=self.model)
