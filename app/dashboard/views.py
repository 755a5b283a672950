"""The dashboard's values: the view on screen (:class:`View`), what the workers computed of it,
and an optimisation's result; no viser."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from app import (
    arm_model,
    clearance,
    logs,
    optimize,
    pair_result,
    pattern,
    recommendation,
    report,
    scoring,
)
from app.arm_model import ArmModel
from app.base_pose import BasePose
from app.dashboard.recordings import AS_LOADED
from app.ports import CLEARANCE, PORT_SEPARATION
from app.progress import DONE
from app.settings import Settings, Tolerances
from app.workspace import Workspace

#: Optimisation budgets offered in the GUI: "quick" for a live demonstration, "paper" = defaults.
#: Optimise's budgets: the settings each changes. ANSWER_ONLY runs no surrogates at all.
# The times in the names are measured in headless Chromium on the 2-core machine CI runs on
# (docs/screenshots.py, operator_a, both arms, 2026-12-20): until "Optimum found".
ANSWER_ONLY = "answer only (exact, ≈30 s)"
BUDGETS = {
    "quick (≈45 s)": dict(samples=3000, grid=30, mlp_epochs=60, svr_max_train=1500, n_random=300),
    "paper (20,000 samples, 80³ grid)": {},
    ANSWER_ONLY: {},
}


class ArmMap(Mapping):
    """An immutable, hashable arm → value mapping: what a View holds per arm."""

    __slots__ = ("_items",)

    def __init__(self, items):
        self._items = tuple(sorted(dict(items).items()))

    def __getitem__(self, arm):
        for a, v in self._items:
            if a == arm:
                return v
        raise KeyError(arm)

    def __iter__(self):
        return (a for a, _ in self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(self._items)

    def __repr__(self) -> str:
        return f"ArmMap({dict(self._items)!r})"


@dataclass(frozen=True)
class View:
    """Everything the live computation depends on. Angles in degrees, lengths in metres.
    Immutable and hashable: its fields are normalised to tuples and :class:`ArmMap`s."""

    recording: str
    arms: tuple[str, ...]
    alpha: float
    workspace_center: tuple[float, float, float]
    workspace_size: tuple[float, float, float]
    voxel: float
    base_z: float
    bases: ArmMap  # arm → (x, y, theta_deg), the "what if" placement (a dict is converted)
    contour_theta_deg: ArmMap  # arm → Θ of the contour slice
    frame: str = AS_LOADED  # the recording frame: AS_LOADED, world, camera, auto, or "rotate:<spec>"
    # Both arms together (app.pair): clearance [m] (None: not checked), port separation [m],
    # port regions as ((arm, ((x, y), …)), …) (an arm left out: its base range).
    clearance: float | None = CLEARANCE
    port_separation: float = PORT_SEPARATION
    port_regions: tuple = ()
    pose_rank: int = 0  # the representative pose the robots and ghosts are drawn in (0: the most visited)
    # The cart error the recommendation is robust to (radius [m], Θ [°]; (0, 0): none): an
    # optimisation setting only.
    cart_error: tuple = (Tolerances.robust_radius, Tolerances.robust_theta_deg)
    weighting: str = "voxel"  # how a visited representative pose counts (app.pattern.WEIGHTINGS)
    # The arms' tilted mounts, ((arm, R_tilt rows), …): a recorded set-up's (Session.mount); () upright.
    base_tilt: tuple = ()
    # Each arm's arm and instrument, ((arm, app.arm_model.ArmModel), …): the Arm and instrument
    # panel's; an arm left out is the default (Classic + 400006).
    arm_models: tuple = ()

    def __post_init__(self):
        fix = lambda name, value: object.__setattr__(self, name, value)
        fix("arms", tuple(self.arms))
        fix("workspace_center", tuple(float(v) for v in self.workspace_center))
        fix("workspace_size", tuple(float(v) for v in self.workspace_size))
        fix("bases", ArmMap({a: tuple(float(v) for v in b) for a, b in dict(self.bases).items()}))
        fix("contour_theta_deg", ArmMap({a: float(t) for a, t in dict(self.contour_theta_deg).items()}))
        fix("port_regions", tuple((a, tuple(tuple(float(c) for c in v) for v in vs)) for a, vs in self.port_regions))
        fix("pose_rank", int(self.pose_rank))
        fix("cart_error", tuple(float(v) for v in self.cart_error))
        fix("base_tilt", tuple((a, tuple(tuple(float(c) for c in row) for row in R)) for a, R in self.base_tilt))
        fix("arm_models", tuple(sorted(dict(self.arm_models).items())))

    def settings(self, **changes) -> Settings:
        """The optimisation settings of this view, with ``changes`` (e.g. a budget) applied."""
        return Settings().replace(
            alpha=self.alpha, workspace_center=list(self.workspace_center), workspace_size=list(self.workspace_size),
            voxel=self.voxel, base_z=self.base_z, clearance=self.clearance, port_separation=self.port_separation,
            port_regions={arm: [list(v) for v in vs] for arm, vs in self.port_regions},
            robust_radius=self.cart_error[0], robust_theta_deg=self.cart_error[1], weighting=self.weighting,
            base_tilt={arm: [list(row) for row in R] for arm, R in self.base_tilt},
            arm_models=dict(self.arm_models), **changes,
        )

    @property
    def workspace(self) -> Workspace:
        """The view's box (its voxels: Workspace.box_center and box_size are where they lie)."""
        return Workspace(self.workspace_center, self.workspace_size, self.voxel)

    def model(self, arm: str):
        """The arm's app.arm_model.ArmModel on screen."""
        return dict(self.arm_models).get(arm) or arm_model.default()

    def tilt(self, arm: str):
        """The arm's R_tilt (3, 3) on screen, or None (upright)."""
        R = dict(self.base_tilt).get(arm)
        return None if R is None else np.array(R)


@dataclass
class ArmView:
    """Live results for one arm."""

    pattern: pattern.WorkingPattern
    contour_x: np.ndarray
    contour_y: np.ndarray
    contour: np.ndarray  # (R, R) exact scores at the view's α, rows along y
    contour_parts: np.ndarray  # (R, R, 2) both parts: what is cached, and recombined for a new α
    theta_deg: float
    base: tuple[float, float, float]  # x, y, theta_deg
    score: float
    parts: scoring.PoseScores  # per representative pose at the current base
    q: np.ndarray  # (6,) the joint values the robot is drawn with (shown_pose)
    note: str  # why the drawn pose is not the ranked one ("" when it is)


@dataclass(frozen=True)
class Ghost:
    """An optimum drawn as a ghost robot: its base, the optimum's base height [m], and the joint
    values (6,) it is drawn with (the view's ranked pose of the optimum's own pattern, scored
    from this base)."""

    base: BasePose
    base_z: float
    q: np.ndarray
    tilt: np.ndarray | None = None  # the optimum's mount (its settings' R_tilt), None: upright
    model: ArmModel = field(default_factory=arm_model.default)  # the optimum's arm and instrument


@dataclass(frozen=True)
class GhostSet:
    """The ghosts of one optimum for one α, pair and pose rank (see :func:`ghost_placements`),
    computed by a worker so that a redraw only draws them."""

    optimum: object  # the OptimumResult they were placed from (compared by identity)
    placements: dict  # arm → (BasePose, exact score, from_pair)
    pose_rank: int
    arms: dict  # arm → Ghost

    def matches(self, optimum, placements: dict, pose_rank: int) -> bool:
        return self.optimum is optimum and self.placements == placements and self.pose_rank == pose_rank


def pair_at_view_alpha(opt, view: View, pv):
    """The optimum's pair at the α on screen: its own at its α, else the one placed again
    at this α by the clearance worker (None until it is)."""
    if opt is None or opt.pair is None:
        return None
    if np.isclose(view.alpha, opt.settings.alpha):
        return opt.pair
    return pv.optimum_pair if pv is not None else None


def ghost_placements(opt, view: View) -> dict:
    """Where the ghosts of ``opt`` stand while ``view`` is on screen: arm → (BasePose, exact
    score, from_pair) of its recommendation (app.recommendation) for the view's arms, whatever
    the controls say since (the panels say when they differ: OptimumResult.stale). Empty when
    opt is None or of another recording. Pure: no scoring."""
    if opt is None or opt.recording != view.recording:
        return {}
    rec = opt.recommendation
    from_pair = rec.kind != recommendation.EACH_ARM
    return {arm: (rec.bases[arm], float(rec.scores[arm]), from_pair) for arm in view.arms if arm in rec.bases}


def ghost_tolerance(opt, placements: dict) -> dict:
    """arm → the tolerances (app.tolerance.Tolerance, one per level) of the ghosts at
    ``placements`` (:func:`ghost_placements`): the recommendation's, where it has them."""
    if not placements:
        return {}
    rec = opt.recommendation
    return {arm: list(rec.tolerance[arm]) for arm in placements if rec.tolerance.get(arm)}


@dataclass
class PairView:
    """Both arms at the current bases: the clearance over the training recording, and for each
    arm's score map the clearance of its bases against the other arm at its current base.
    Computed by its own worker after the view (:meth:`Session.compute_pair`), for ``view``."""

    view: View
    replay: clearance.PairReplay
    summary: dict  # replay.summary()
    settings: Settings  # the constraints checked
    maps: dict  # arm → (xs (r,), ys (r,), clearance (r, r) [m], rows along y), at the map's Θ
    moments: int  # recording samples the maps were checked at
    # The optimum's pair placed again at the view's α when it differs from the optimisation's
    # (app.pair_result.PairResult), else None.
    optimum_pair: object = None
    ghosts: GhostSet | None = None  # the recommendation's ghosts, posed for this view
    # group ("robots", "ghosts") → app.clearance.Contacts of the arms as drawn (one moment), or None
    contacts: dict = field(default_factory=dict)
    ports: dict = field(default_factory=dict)  # app.live.port_checks at the view's bases


@dataclass
class ViewResult:
    view: View
    arms: dict[str, ArmView]
    seconds: float = 0.0
    frame_note: str = ""  # how the recording was put into the world frame
    approach: dict = field(default_factory=dict)  # arm → (mean tip (3,), mean approach axis (3,)) [m], world
    warnings: tuple[str, ...] = ()  # the placed recordings' plausibility warnings
    ghosts: GhostSet | None = None  # the optimum's ghosts for this view, without the pair's clearance
    recorded: dict = field(default_factory=dict)  # the recording's own set-up (logs.Recording.placements)


@dataclass
class OptimumResult:
    """An optimisation and what it was computed from, so it is never shown as another's."""

    view: View  # the view the optimisation started from (recording, α, workspace, base height)
    settings: Settings
    arms: dict[str, optimize.ArmResult] = field(default_factory=dict)
    patterns: dict[str, pattern.WorkingPattern] = field(default_factory=dict)  # training patterns used
    pair: pair_result.PairResult | None = None  # both arms placed together (settings.pair and both arms)
    provenance: dict = field(default_factory=dict)  # sources, frames, recording warnings (report.result_dict)
    complete: bool = True  # False: the exact answer alone, before (or without) the surrogates
    # Names this result in caches for its lifetime and after: an id() is reused once it is freed.
    serial: int = field(default_factory=itertools.count().__next__, compare=False)

    @property
    def recording(self) -> str:
        return self.view.recording

    @cached_property
    def recommendation(self):
        """The one placement to set up (app.recommendation.Recommendation), with its move from
        the recorded set-up (provenance's ``move``)."""
        return report.recommendation(self.settings, self.arms, self.provenance, self.pair)

    def stale(self, view: View) -> list[str]:
        """How the controls on screen differ from what the recommendation was computed for, α
        included (empty: it is current)."""
        out = self.differences(view)
        if view.recording == self.recording and not np.isclose(view.alpha, self.settings.alpha):
            out.insert(0, f"α {self.settings.alpha:.2f} (on screen: {view.alpha:.2f})")
        cart = (self.settings.robust_radius, self.settings.robust_theta_deg)
        if not np.allclose(view.cart_error, cart):
            out.append(f"cart error {cart[0] * 100:g} cm, ±{cart[1]:g}° (on screen: {view.cart_error[0] * 100:g} cm, "
                       f"±{view.cart_error[1]:g}°)")
        return out

    def differences(self, view: View) -> list[str]:
        """How ``view`` differs from the settings this optimum was computed with (empty: it does
        not). α is not among them: the exact grid's two parts give the optimum at any α."""
        mine, out = self.view, []
        if view.recording != mine.recording:
            out.append(f"recording {mine.recording} (on screen: {view.recording})")
        if view.frame != mine.frame:
            out.append(f"recording frame {mine.frame} (on screen: {view.frame})")
        if not np.isclose(view.base_z, mine.base_z):
            out.append(f"base height {mine.base_z:.3f} m (on screen: {view.base_z:.3f} m)")
        if not np.isclose(view.voxel, mine.voxel):
            out.append(f"voxel {mine.voxel * 100:.1f} cm (on screen: {view.voxel * 100:.1f} cm)")
        if not np.allclose(view.workspace_size, mine.workspace_size):
            out.append("workspace size {} m (on screen: {} m)".format(
                " × ".join(f"{v:g}" for v in mine.workspace_size), " × ".join(f"{v:g}" for v in view.workspace_size)))
        if view.clearance != mine.clearance:
            cm = lambda v: "off" if v is None else f"{v * 100:.1f} cm"
            out.append(f"minimum clearance {cm(mine.clearance)} (on screen: {cm(view.clearance)})")
        if not np.isclose(view.port_separation, mine.port_separation):
            out.append(f"port separation {mine.port_separation * 100:.1f} cm (on screen: "
                       f"{view.port_separation * 100:.1f} cm)")
        if view.port_regions != mine.port_regions:
            out.append("other port regions")
        if view.weighting != mine.weighting:
            out.append(f"weighting {mine.weighting} (on screen: {view.weighting})")
        if not np.allclose(view.workspace_center, mine.workspace_center):
            out.append("workspace centre ({}) m (on screen: ({}) m)".format(
                ", ".join(f"{v:g}" for v in mine.workspace_center), ", ".join(f"{v:g}" for v in view.workspace_center)))
        for arm in mine.arms:
            if view.model(arm) != mine.model(arm):
                out.append(f"the {arm} arm as {mine.model(arm).label} (on screen: {view.model(arm).label})")
        return out


class OptimisationProgress:
    """One overall fraction for a whole optimisation of several arms.

    ``optimize_arm`` reports each stage's own fraction; the dashboard shows one bar and one
    percentage, so each arm's stages are mapped onto its progress (weights:
    :data:`app.optimize.STAGE_WEIGHTS`, plus the working pattern) and the overall fraction
    is the mean over the arms, which run at the same time; with ``pair`` the two-arm search
    after them takes the last PAIR_SHARE. It never goes backwards. Thread-safe:
    ``report(label, overall)`` receives e.g. ``("left arm: exact grid", 0.63)``.
    """

    PATTERN_WEIGHT = 3.0
    PAIR_SHARE = 0.08  # the pair search: ~4 s after ~40 s of arms (bench/bench_pair.py)
    PAIR_SHARE_ANSWER = 0.5  # … and after the answer alone, ~4 s of ~8

    def __init__(self, arms, report, pair: bool = False, surrogates: bool = True):
        self.report = report
        self._pair_share = (self.PAIR_SHARE if surrogates else self.PAIR_SHARE_ANSWER) if pair else 0.0
        self._pair = 0.0
        weights = {"working pattern": self.PATTERN_WEIGHT, **optimize.STAGE_WEIGHTS}
        if not surrogates:  # the answer's stages are the whole run
            weights = {k: w for k, w in weights.items() if k in ("working pattern", *optimize.ANSWER_STAGES, DONE)}
        total = sum(weights.values())
        offsets = np.cumsum([0.0, *weights.values()])[:-1]
        self._span = {k: (o / total, w / total) for (k, w), o in zip(weights.items(), offsets)}
        self._done = {arm: 0.0 for arm in arms}
        self._lock = threading.Lock()
        self.overall = 0.0

    def __call__(self, arm: str, stage: str, fraction: float) -> None:
        fraction = min(max(float(fraction), 0.0), 1.0)
        with self._lock:
            if arm == "pair":
                self._pair = max(self._pair, fraction if stage != DONE else 1.0)
                label = f"both arms: {stage}"
            else:
                start, width = self._span.get(stage, (None, 0.0))
                if start is not None:
                    self._done[arm] = max(self._done[arm], start + width * fraction)
                label = f"{arm} arm: {stage}"
            arms = sum(self._done.values()) / len(self._done)
            self.overall = max(self.overall, (1 - self._pair_share) * arms + self._pair_share * self._pair)
            self.report(label, self.overall)


def range_centres() -> dict:
    """arm → (X [m], Y [m], Θ [°]) of the middle of its base range."""
    s = Settings()
    return {arm: (s.ranges[arm].center[0], s.ranges[arm].center[1], float(np.degrees(s.ranges[arm].center[2])))
            for arm in logs.ARMS}
