"""The dashboard's model: recordings, the live view request and what the workers compute.

Nothing here imports viser, so the logic is testable without a browser. The server
(:mod:`app.dashboard.server`) turns GUI events into a new :class:`View` and submits it;
the live worker runs :meth:`Session.compute_view`, the optimisation worker
:meth:`Session.compute_optimum`.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from app import (
    clearance,
    live,
    logs,
    maps,
    pair,
    pattern,
    pattern_cache,
    pipeline,
    scoring,
)
from app.dashboard.cache import Cache
from app.dashboard.recordings import AS_LOADED, Recordings
from app.dashboard.views import (
    ANSWER_ONLY,
    BUDGETS,
    ArmView,
    Ghost,
    GhostSet,
    OptimisationProgress,
    OptimumResult,
    PairView,
    View,
    ViewResult,
    ghost_placements,
    range_centres,
)
from app.errors import Cancelled
from app.scorer import Scorer
from app.settings import Settings
from app.side_by_side import per_arm

#: What a live view scores with (the per-pose parts, the maps), compiled first; the maps' float32
#: screen once it is compiled too (until then, on a first start, they are float64 throughout).
FIRST_VIEW_KERNELS = ("poses", "bases")
#: Every kernel set the dashboard runs, in the order a first start compiles them (the clearance
#: before the screen: the first view's clearance follows it at once).
DASHBOARD_KERNELS = FIRST_VIEW_KERNELS + ("clearance", "screen")


class Session(Recordings):
    """The recordings (:class:`Recordings`) and what the workers compute of them: the live view, both
    arms' clearance and the optimisation, each piece cached by what it depends on."""

    def __init__(self, *args, **kwargs):
        """As :class:`app.dashboard.recordings.Recordings`; the caches of what the workers compute too."""
        self._patterns = Cache("patterns", 16)
        self._maps = Cache("maps", 64)  # live score maps' parts
        self._poses = Cache("poses", 64)  # per-pose scores at a "what if" base
        self._pairs = Cache("pairs", 16)  # both arms' clearance at the current bases
        self._collision_maps = Cache("collision_maps", 16)
        self._pair_optima = Cache("pair_optima", 8)  # an optimum's pair at another α
        super().__init__(*args, **kwargs)

    def pattern(self, name: str, arm: str, ws: pattern.Workspace, test: bool = False,
                frame: str = AS_LOADED) -> pattern.WorkingPattern:
        p = self.placed(name, frame)
        rec = p.test if test else p.train
        if rec is None:
            raise ValueError(f"{name} has no test recording")
        traj = rec.arm(arm)

        def analyze():  # from the newest box of this voxel size: its voxels' clusters are reused
            reuse = self._newest(self._patterns, lambda k: k[:2] == (p.digest, arm) and k[3] == test
                                 and k[2].voxel == ws.voxel)
            return pattern_cache.analyze(traj, ws, reuse)

        return self._cached(self._patterns, (p.digest, arm, ws, test), analyze)

    def _newest(self, cache: Cache, match):
        with self._lock:
            return cache.newest(match)

    def cache_bytes(self) -> dict[str, int]:
        """Bytes each cache holds now (its arrays), by name."""
        with self._lock:
            return {c.name: c.bytes for c in (self._placed, self._patterns, self._maps, self._poses, self._pairs,
                                              self._collision_maps, self._pair_optima)}

    def ghosts(self, opt, view: View) -> GhostSet | None:
        """The ghosts of ``opt`` while ``view`` is on screen (:func:`ghost_placements`), each
        posed in the view's ranked pose of the optimum's own pattern, scored from its base at
        the optimum's base height; None when there is nothing to draw."""
        placements = ghost_placements(opt, view)
        if not placements:
            return None
        arms = {}
        for arm, (base, _, _) in placements.items():
            s = opt.settings
            q = live.posed(opt.patterns[arm], s, arm, base.to_array(), view.pose_rank)
            arms[arm] = Ghost(base, s.base_z, q, s.tilt(arm), s.arm_model(arm))
        return GhostSet(opt, placements, view.pose_rank, arms)

    def compute_view(self, view: View, cancel, progress, on_patterns=None, optimum=None) -> ViewResult:
        """The live view. Each piece is cached by what it depends on, so a control recomputes
        only its own: the pattern by (content, workspace), a map's two score parts by
        (pattern, Θ, base height, safety distance), the per-pose scores by (pattern, base,
        base height). α only recombines parts: it never rescores.

        The patterns come first and need no scoring kernel: ``on_patterns({arm: pattern})``
        can draw them while the kernels are still compiling (a first run after install).
        optimum: the OptimumResult whose ghosts to pose for this view (:meth:`ghosts`)."""
        t0 = time.perf_counter()
        settings = view.settings()
        ws, z, r_min = settings.workspace, settings.base_z, settings.min_shaft_distance
        placed = self.placed(view.recording, view.frame)

        patterns, analysing, drawn = {}, threading.Lock(), threading.Lock()

        def pattern_of(arm, stop):
            progress(f"{arm}: working pattern", 0.0)
            # One analysis at a time: most of one holds the GIL, so two side by side only take turns
            # (5 mm voxels: 1.4 s each); one after the other, the first arm's map (numba, no GIL) is
            # scored beside the second arm's analysis.
            with analysing:
                wp = self.pattern(view.recording, arm, ws, frame=view.frame)
            with drawn:
                patterns[arm] = wp
                if len(patterns) == len(view.arms) and on_patterns is not None and not stop():
                    on_patterns({a: patterns[a] for a in view.arms})
            if stop():
                raise Cancelled("superseded")
            scoring.wait_for_kernels(lambda note, waited: progress(note, min(0.9, waited / 10.0)), stop,
                                     kernels=FIRST_VIEW_KERNELS)
            return wp

        def arm_view(arm, stop):  # both arms at once (app.side_by_side), each its pattern, then its map
            wp = pattern_of(arm, stop)
            rng_ = settings.ranges[arm]
            theta_deg = float(view.contour_theta_deg[arm])
            progress(f"{arm}: score map", 0.5)
            res = maps.map_resolution(len(wp.rep_positions))
            model = view.model(arm)
            score = Scorer(wp, settings, arm)
            key = (placed.digest, arm, ws, model)
            theta = np.radians(theta_deg)
            map_key = key + (theta_deg, z, r_min, tuple(rng_.x), tuple(rng_.y), view.weighting)

            def score_map():  # updated from this map in the newest other box, where it can be
                previous = self._newest(self._maps, lambda k: k[:2] + k[3:] == map_key[:2] + map_key[3:]
                                        and k[2].voxel == ws.voxel)
                return maps.score_map(score, rng_, theta, res, stop, screen=scoring.ready(("screen",)),
                                      previous=previous)

            score_map = self._cached(self._maps, map_key, score_map)
            xs, ys, map_parts = score_map.xs, score_map.ys, score_map.parts
            bx, by, bt = view.bases[arm]
            base = np.array([bx, by, np.radians(bt)])
            parts = self._cached(self._poses, key + ((bx, by, bt), z, r_min), lambda: score.poses(base))
            return ArmView(wp, xs, ys, scoring.combine(map_parts, view.alpha), map_parts, theta_deg,
                           (bx, by, bt), parts.final(wp.rep_visited, view.alpha, score.weights), parts,
                           *live.shown_pose(wp, parts, view.pose_rank, model))

        out = per_arm(arm_view, view.arms, cancel=cancel)
        ghosts = self.ghosts(optimum, view)
        progress("done", 1.0)
        recorded = {a: p for a, p in placed.train.placements.items() if a in view.arms} if placed.train.rcm else {}
        return ViewResult(view, out, time.perf_counter() - t0, placed.train.transform_note,
                          {a: placed.approach[a] for a in view.arms}, placed.warnings, ghosts, recorded)

    def compute_pair(self, request: tuple, cancel, progress) -> PairView | None:
        """Both arms of a view together (None unless both are shown): their clearance at the
        view's bases over the training recording, and the score maps' collision shading, each
        cached by what it depends on; and with an optimum of both arms (request: (ViewResult,
        OptimumResult or None)) at another α than the view's, its pair placed again at the
        view's α; the ghosts; and the contacts of the robots and of the ghosts as drawn. A
        worker of its own runs it after the view, so that a base or α change is drawn at once
        and the clearance follows."""
        result, opt = request
        view = result.view
        if set(view.arms) != {"left", "right"}:
            return None
        settings = view.settings()
        placed = self.placed(view.recording, view.frame)
        progress("both arms: clearance", 0.0)
        trajs = {arm: placed.train.arm(arm) for arm in ("left", "right")}
        bases = {arm: np.array([view.bases[arm][0], view.bases[arm][1], np.radians(view.bases[arm][2])])
                 for arm in trajs}
        z, inside = settings.base_z, settings.clearance_inside
        models = settings.models()  # the models are chosen on screen: in every key
        key = (placed.digest, view.bases["left"], view.bases["right"], z, settings.min_shaft_distance, inside,
               models["left"], models["right"])
        # the mounts follow the recording (placed.digest)
        rep = self._cached(self._pairs, key + (settings.replay_threshold,),
                           lambda: live.pair_clearance(trajs, bases, settings))
        il, ir = clearance.align(trajs["left"].t, trajs["right"].t)
        # Moments spread over the recording, the same whatever the bases: each map then depends
        # on the other arm's base only, and moving one arm recomputes one map.
        moments = np.linspace(0, len(il) - 1, min(len(il), pair.COLLISION_MOMENTS)).astype(int)
        index = {"left": il, "right": ir}
        shading = {}
        for arm, other in (("left", "right"), ("right", "left")):
            if cancel():
                raise Cancelled("superseded")
            rng_ = settings.ranges[arm]
            mkey = (placed.digest, arm, view.bases[other], z, settings.min_shaft_distance, inside,
                    float(view.contour_theta_deg[arm]), tuple(rng_.x), tuple(rng_.y), models["left"], models["right"])
            shading[arm] = self._cached(self._collision_maps, mkey, lambda arm=arm, other=other: pair.collision_map(
                arm, trajs, index, bases[other], settings, moments, np.radians(float(view.contour_theta_deg[arm]))))
            progress("both arms: clearance", 0.5 if arm == "left" else 1.0)
        again = None
        if (opt is not None and opt.pair is not None and opt.recording == view.recording
                and not np.isclose(view.alpha, opt.settings.alpha)
                and all(r.candidates is not None for r in opt.arms.values())):
            progress("both arms: the pair at this α", 0.0)
            train = self.placed(opt.recording, opt.view.frame).train
            again = self._cached(self._pair_optima, (opt.serial, float(view.alpha)), lambda: live.pair_at(
                opt.arms, opt.patterns, {arm: train.arm(arm) for arm in opt.arms},
                opt.settings.replace(alpha=float(view.alpha)), cancel))
        pv = PairView(view, rep, rep.summary(), settings, shading, len(moments), again,
                      ports=live.port_checks(bases, settings))
        pv.ghosts = self.ghosts(opt, view)
        q, tilts = {arm: result.arms[arm].q for arm in bases}, {arm: settings.tilt(arm) for arm in bases}
        pv.contacts["robots"] = live.arm_contacts(models, q, bases, z, settings, tilts)
        g = pv.ghosts.arms if pv.ghosts is not None else {}
        if set(g) == {"left", "right"}:
            pv.contacts["ghosts"] = live.arm_contacts({arm: g[arm].model for arm in g}, {arm: g[arm].q for arm in g},
                                                      {arm: g[arm].base.to_array() for arm in g}, g["left"].base_z,
                                                      settings, {arm: g[arm].tilt for arm in g})
        return pv

    def compute_optimum(self, request: tuple[View, str], cancel, progress, on_answer=None) -> OptimumResult:
        """``progress(label, overall_fraction)`` with one fraction for the whole run;
        ``on_answer(OptimumResult)`` gets the exact answer (``complete`` False) as soon as it is
        known, before the surrogates."""
        view, budget = request
        settings = view.settings(**BUDGETS[budget], **self.frame_settings(view.recording, view.frame))
        placed = self.placed(view.recording, view.frame)
        both = settings.pair and set(view.arms) == {"left", "right"}
        surrogates = budget != ANSWER_ONLY
        track = OptimisationProgress(view.arms, progress, pair=both, surrogates=surrogates)
        step = lambda p: track(p.task, p.stage, p.fraction)  # noqa: E731
        patterns, trajectories = pipeline.working_patterns(
            [placed.train], [placed.test] if placed.test is not None else [], view.arms, settings, step,
            analyze=lambda traj, ws, arm, test: self.pattern(view.recording, arm, ws, test=test, frame=view.frame))

        def result(placement) -> OptimumResult:
            provenance = dict(placed.provenance(view.recording))
            moves = pipeline.recorded_moves(placement, patterns, placed.train, settings)
            if moves is not None:  # the recording says where its arms were: the move from there
                provenance["move"] = moves
            return OptimumResult(view, settings, placement.arms, {arm: p[0] for arm, p in patterns.items()},
                                 placement.pair, provenance, complete=placement.complete)

        placement = pipeline.optimize(
            patterns, trajectories, settings, cancel=cancel, progress=step, surrogates=surrogates,
            on_answer=None if on_answer is None else (lambda p: on_answer(result(p))))
        return result(placement)


def default_view(session: Session, name: str | None = None) -> View:
    """The first view of a recording: the robots at its recorded set-up where it has one (a ROS
    bag), else each at the middle of its base range."""
    name = name or session.names()[0]
    s = Settings()
    arms = session.available_arms(name)
    bases, base_z = range_centres(), s.base_z
    recorded = session.recorded_setup(name)
    if recorded is not None:
        bases, base_z = {**bases, **recorded[0]}, recorded[1]
    thetas = {arm: bases[arm][2] for arm in logs.ARMS}
    return View(name, arms, s.alpha, s.workspace_center, s.workspace_size, s.voxel, base_z, bases, thetas,
                base_tilt=session.mount(name), arm_models=session.recorded_models(name))
