"""The dashboard's model: recordings, the live view request and what the workers compute.

Nothing here imports viser, so the logic is testable without a browser. The server
(:mod:`app.dashboard.server`) turns GUI events into a new :class:`View` and submits it;
the live worker runs :meth:`Session.compute_view`, the optimisation worker
:meth:`Session.compute_optimum`.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import os
import re
import tempfile
import threading
import time
import zipfile
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path, PureWindowsPath

import numpy as np

from app import (
    arm_model,
    clearance,
    frames,
    logs,
    move,
    optimize,
    pair,
    pattern,
    pipeline,
    recommendation,
    report,
    scoring,
)
from app.arm_model import ArmModel
from app.base_pose import BasePose
from app.errors import Cancelled
from app.ports import CLEARANCE, PORT_SEPARATION
from app.progress import DONE
from app.resources import SAMPLE_LOGS
from app.settings import Settings

AS_LOADED = "as loaded"  # the frame the recording was opened with (file mark, or the CLI's options)
MAX_UPLOAD_BYTES = 20 * 2**20
MAX_UPLOADS = 8  # uploads kept in memory; the oldest is dropped (with a notification)
#: What the session's caches may hold together [bytes] (README "Memory"): patterns, placed
#: recordings, maps, per-pose scores, clearances and pairs, each cache a share of it, oldest
#: entries dropped first. BASEPLACE_CACHE_MB sets it; the server's whole footprint is about
#: 0.65 GB at start (Python, torch, numba) plus this plus one optimisation's working memory.
CACHE_BYTES = int(float(os.environ.get("BASEPLACE_CACHE_MB", "400")) * 2**20)
CACHE_SHARES = {"placed": 0.25, "patterns": 0.35, "maps": 0.05, "poses": 0.05, "pairs": 0.15,
                "collision_maps": 0.05, "pair_optima": 0.10}
CONTOUR_RESOLUTION = 100  # live score maps: 100 × 100 bases …
MAP_MAX_EVALUATIONS = 30_000_000  # … fewer where the pattern is huge (5 mm voxels): ~1 s a map


def map_resolution(n_poses: int) -> int:
    """Live map resolution for a pattern of n_poses: 100, or less (not under 20) so that
    a map stays within MAP_MAX_EVALUATIONS and the view within a second or so."""
    return int(np.clip(np.sqrt(MAP_MAX_EVALUATIONS / max(n_poses, 1)), 20, CONTOUR_RESOLUTION))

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
    cart_error: tuple = (Settings.robust_radius, Settings.robust_theta_deg)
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


def ranked_pose(wp: pattern.WorkingPattern, rank: int) -> int:
    """Index of the representative pose of a rank by visits (0: the largest cluster)."""
    vis = np.flatnonzero(wp.rep_visited)
    if len(vis) == 0:
        return 0
    order = vis[np.argsort(-wp.rep_count[vis], kind="stable")]
    return int(order[min(int(rank), len(order) - 1)])


def shown_pose(wp: pattern.WorkingPattern, parts: scoring.PoseScores, rank: int,
               model: ArmModel | None = None) -> tuple[np.ndarray, str]:
    """The joint values (6,) an arm (of ``model``; None: the default) is drawn with: the ranked
    pose's, or the middle of its joint ranges (parked) where that pose is unreachable from the
    base; and a note saying so."""
    i = ranked_pose(wp, rank)
    if len(parts.reachable) and parts.reachable[i]:
        return parts.q[i], ""
    m = model or arm_model.default()
    return m.q_mid.copy(), " — the shown pose is unreachable from here (arm parked at mid-range)"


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


#: The score maps' collision shading: this many bases per axis, checked at this many moments
#: spread evenly over the recording.
COLLISION_MAP_RESOLUTION = 25
COLLISION_MOMENTS = 100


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
    # (app.pair.PairResult), else None.
    optimum_pair: object = None
    ghosts: GhostSet | None = None  # the recommendation's ghosts, posed for this view
    # group ("robots", "ghosts") → app.clearance.Contacts of the arms as drawn (one moment), or None
    contacts: dict = field(default_factory=dict)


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
    pair: pair.PairResult | None = None  # both arms placed together (settings.pair and both arms)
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


@dataclass(frozen=True)
class _Entry:
    train: logs.Recording  # in the log's own frame (logs.read)
    test: logs.Recording | None
    place: dict  # how AS_LOADED places it: logs.place keyword arguments


@dataclass(frozen=True)
class Placed:
    """A recording in the world frame for one frame choice."""

    train: logs.Recording
    test: logs.Recording | None
    digest: str  # of the placed poses themselves: caches are keyed by content, never by name
    approach: dict  # arm → (mean tip (3,), mean approach axis (3,))

    @property
    def warnings(self) -> tuple[str, ...]:
        return tuple(self.train.warnings) + (tuple(self.test.warnings) if self.test is not None else ())

    def provenance(self, name: str) -> dict:
        """What report.result_dict records of where the data came from."""
        recs = {"train": [self.train], "test": [self.test] if self.test is not None else []}
        return {"sources": {"recording": name, **{k: [r.source for r in v] for k, v in recs.items()}},
                "frames": {k: [r.frame_info() for r in v] for k, v in recs.items()},
                "warnings": list(self.warnings)}


def frame_options(frame: str, as_loaded: dict) -> dict:
    """logs.place keyword arguments for a frame choice of the dashboard."""
    if frame == AS_LOADED:
        return dict(as_loaded)
    if frame.startswith("rotate:"):
        return {"rotate": frame[len("rotate:"):]}
    if frame not in frames.FRAMES:
        raise ValueError(f"unknown recording frame {frame!r}")
    return {"frame": frame}


class UploadTooLarge(logs.LogFormatError):
    """An upload over MAX_UPLOAD_BYTES: nothing of it is read."""


def _setups(rec: logs.Recording, place: dict) -> list[tuple[logs.Recording, dict]]:
    """(segment, its AS_LOADED place options) per set-up of a recording in its log frame: each
    placed with the whole recording's transform, so their set-ups are in one world frame."""
    whole = logs.place(rec, **place)
    parts = logs.split(rec)
    if len(parts) == 1:
        return [(rec, place)]
    return [(part, {"transform": whole.transform}) for part in parts]


def _place(entry: _Entry, frame: str) -> Placed:
    train = logs.place(entry.train, **frame_options(frame, entry.place))
    test = logs.place(entry.test, frame_of=train) if entry.test is not None else None
    approach = {arm: (t.positions.mean(axis=0), a.mean)
                for (arm, t), a in zip(train.arms.items(), frames.approach(train.arms).values())}
    return Placed(train, test, _digest(train, test), approach)


def _digest(*recordings) -> str:
    h = hashlib.sha256()
    for rec in recordings:
        if rec is None:
            h.update(b"-")
            continue
        for arm in sorted(rec.arms):
            traj = rec.arms[arm]
            h.update(arm.encode())
            h.update(np.ascontiguousarray(traj.positions).tobytes())
            h.update(np.ascontiguousarray(traj.rotations).tobytes())
    return h.hexdigest()


def display_name(filename: str) -> str:
    """The file's base name only, printable, at most 80 characters: never a path from the browser."""
    base = PureWindowsPath(str(filename)).name  # splits on both / and \\
    base = "".join(ch for ch in base if ch.isprintable()).strip()
    return base[:80] if base not in ("", ".", "..") else "upload"


def nbytes(value, _seen=None) -> int:
    """The bytes of the numpy arrays ``value`` holds (in dataclasses, objects, dicts and
    sequences, each array once): what a cache entry costs, to within its Python objects."""
    seen = set() if _seen is None else _seen
    if id(value) in seen:
        return 0
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        if value.base is None or not isinstance(value.base, np.ndarray):
            return value.nbytes
        return nbytes(value.base, seen)  # a view costs its base, once
    if isinstance(value, dict):
        return sum(nbytes(v, seen) for v in value.values())
    if isinstance(value, (list, tuple, set, frozenset)):
        return sum(nbytes(v, seen) for v in value)
    if isinstance(value, (str, bytes, int, float, bool, type(None))):
        return len(value) if isinstance(value, (str, bytes)) else 0
    fields_ = getattr(value, "__dict__", None)
    if fields_ is None and hasattr(value, "__slots__"):
        fields_ = {k: getattr(value, k) for k in value.__slots__ if hasattr(value, k)}
    return nbytes(fields_, seen) if isinstance(fields_, dict) else 0


class _Cache:
    """Least recently used entries under an entry limit and a byte budget (its CACHE_SHARES of
    CACHE_BYTES). The newest entry always stays, even over the budget: it is on screen."""

    def __init__(self, name: str, limit: int):
        self.name, self.limit = name, limit
        self.budget = int(CACHE_SHARES[name] * CACHE_BYTES)
        self.entries: OrderedDict = OrderedDict()  # key → (value, bytes)
        self.bytes = 0

    def put(self, key, value) -> None:
        if key in self.entries:
            self.bytes -= self.entries.pop(key)[1]
        size = nbytes(value)
        self.entries[key] = (value, size)
        self.bytes += size
        while len(self.entries) > 1 and (len(self.entries) > self.limit or self.bytes > self.budget):
            self.bytes -= self.entries.popitem(last=False)[1][1]


class Session:
    """Recordings available to the dashboard and cached working patterns."""

    def __init__(self, train_paths=(), test_paths=(), sample_dir: Path = SAMPLE_LOGS, read_options=None,
                 frame_options=None, names=None, split: bool = False):
        """read_options: logs.read keyword arguments; frame_options: logs.place keyword
        arguments for the given recordings' AS_LOADED frame (default: each file's own), one
        dict for all or a list with one per recording; names: the recordings' names (default:
        their file or folder names); split: each set-up of a recording (app.logs.split) becomes
        a recording of its own, ``<name> [set-up k]``, all in the whole recording's frame."""
        self._lock = threading.Lock()
        self._entries: OrderedDict[str, _Entry] = OrderedDict()
        self._uploads: list[str] = []  # upload names, oldest first
        self._used_names: set[str] = set()
        self._placed = _Cache("placed", 32)
        self._patterns = _Cache("patterns", 16)
        self._maps = _Cache("maps", 64)  # live score maps' parts
        self._poses = _Cache("poses", 64)  # per-pose scores at a "what if" base
        self._pairs = _Cache("pairs", 16)  # both arms' clearance at the current bases
        self._collision_maps = _Cache("collision_maps", 16)
        self._pair_optima = _Cache("pair_optima", 8)  # an optimum's pair at another α
        read = self._read = dict(read_options or {})
        places = frame_options if isinstance(frame_options, list) else [frame_options] * len(train_paths)
        if train_paths:
            for i, path in enumerate(train_paths):
                rec = logs.read(path, **read)
                # Each test recording goes into its own training recording's frame (see _place).
                test = logs.read(test_paths[i], **read) if i < len(test_paths) and test_paths[i] else None
                place = {k: v for k, v in (places[i] or {}).items() if v is not None}
                name = names[i] if names else Path(rec.source).name or f"recording {i + 1}"
                parts = _setups(rec, place) if split else [(rec, place)]
                for k, (part, where) in enumerate(parts):
                    self._add(self._unique(name if len(parts) == 1 else f"{name} [set-up {k + 1}]"), part,
                              test, where)
        else:
            for d in sorted(p for p in Path(sample_dir).iterdir() if (p / "train").is_dir()):
                test = logs.read(d / "test") if (d / "test").is_dir() else None
                self._add(d.name, logs.read(d / "train"), test, {})
        if not self._entries:
            raise ValueError("no recordings to show")
        for name in self._entries:  # bad frame options fail at start, not in the first view
            self.placed(name)

    def _add(self, name: str, train, test, place: dict) -> None:
        self._entries[name] = _Entry(train, test, place)
        self._used_names.add(name)

    def _unique(self, name: str) -> str:
        """``name``, or ``name (k)``: never a name used before, even by a dropped upload."""
        if name not in self._used_names:
            return name
        k = 2
        while f"{name} ({k})" in self._used_names:
            k += 1
        return f"{name} ({k})"

    def add_upload(self, filename: str, content: bytes) -> tuple[str, list[str]]:
        """Read an uploaded recording. Returns (its display name, names of recordings dropped to
        stay within MAX_UPLOADS). Raises LogFormatError on bad or oversized files.

        Every upload gets a name of its own (``upload: probe.csv (2)`` for a second
        ``probe.csv``), so a new file is never mistaken for an older one.
        """
        safe = display_name(filename)
        if len(content) > MAX_UPLOAD_BYTES:
            raise UploadTooLarge(f"{safe}: {len(content) / 2**20:.1f} MB is over the {MAX_UPLOAD_BYTES // 2**20} MB "
                                 "upload limit")
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / safe
            path.write_bytes(content)
            try:
                rec = self._checked_read(path)
            except logs.LogFormatError as exc:  # name the file as the user knows it
                raise logs.LogFormatError(str(exc).replace(str(path), safe)) from None
        rec.source = safe
        return self._add_new(f"upload: {safe}", rec)

    def add_from_disk(self, path: Path, name: str, progress=None) -> tuple[str, list[str]]:
        """Read a recording from the server's disk (``serve --data``: the path already checked to
        lie in the data folder). progress: a callable given the fraction read (a ROS bag).
        Returns (its display name, names of recordings dropped), as add_upload."""
        return self._add_new(f"disk: {name}", self._checked_read(path, progress))

    def _checked_read(self, path: Path, progress=None) -> logs.Recording:
        """logs.read with the session's options, and placed once: a frame problem shows now, not
        in the first view."""
        # The lab's options (arm map, tool point, …) apply; a format or units given for the
        # files named at start describe those files only.
        options = {k: v for k, v in self._read.items() if k not in ("format", "units")}
        rec = logs.read(path, **options, **({"progress": progress} if progress is not None else {}))
        _place(_Entry(rec, None, {}), AS_LOADED)
        return rec

    def _add_new(self, name: str, rec: logs.Recording) -> tuple[str, list[str]]:
        """Add a recording the user brought (an upload, a file opened from disk) under a name of
        its own; beyond MAX_UPLOADS of them, the oldest is dropped."""
        with self._lock:
            name = self._unique(name)
            self._add(name, rec, None, {})
            self._uploads.append(name)
            dropped = self._uploads[:-MAX_UPLOADS] if len(self._uploads) > MAX_UPLOADS else []
            for old in dropped:
                self._uploads.remove(old)
                del self._entries[old]
        return name, dropped

    def names(self) -> list[str]:
        with self._lock:
            return list(self._entries)

    def _entry(self, name: str) -> _Entry:
        with self._lock:
            if name not in self._entries:
                raise ValueError(f"unknown recording {name!r} (uploads beyond the last {MAX_UPLOADS} are dropped)")
            return self._entries[name]

    def placed(self, name: str, frame: str = AS_LOADED) -> Placed:
        """The recording in the world frame for a frame choice (cached)."""
        e = self._entry(name)
        return self._cached(self._placed, (name, frame), lambda: _place(e, frame))

    def recording(self, name: str, frame: str = AS_LOADED) -> tuple[logs.Recording, logs.Recording | None]:
        p = self.placed(name, frame)
        return p.train, p.test

    def frame_settings(self, name: str, frame: str) -> dict:
        """Settings fields (frame, rotate, transform) that reproduce a frame choice with the CLI."""
        opts = frame_options(frame, self._entry(name).place)
        T = opts.get("transform")
        return {"frame": opts.get("frame"), "rotate": opts.get("rotate"),
                "transform": None if T is None else np.asarray(T).tolist()}

    def mount(self, name: str, frame: str = AS_LOADED) -> tuple:
        """The arms' tilted mounts of a recording, as View.base_tilt holds them: its recorded
        set-up's tilts above app.move.TILT_WARNING_DEG; () for an upright or unrecorded set-up."""
        train = self.placed(name, frame).train
        tilts = move.recorded_tilts(train.placements) if train.rcm else {}
        return tuple(sorted((arm, tuple(tuple(row) for row in R)) for arm, R in tilts.items()))

    def recorded_models(self, name: str) -> tuple:
        """The arms and instruments of a recording, as View.arm_models holds them: what it says it
        had (a ROS bag: app.logs.instruments.choose), else what the command line gave (``serve
        --arm-type``, ``--instrument``, ``--dvrk-config``); () where that is the default."""
        models = {**self._read.get("arm_models", {}), **self._entry(name).train.models}
        return tuple(sorted((arm, m) for arm, m in models.items() if not m.is_default))

    def recorded_setup(self, name: str, frame: str = AS_LOADED) -> tuple[dict, float] | None:
        """The recording's own set-up as the base controls hold it: (arm → (X [m], Y [m], Θ [°],
        turned into the arm's range), the mean recorded height [m]); None when it has none."""
        train = self.placed(name, frame).train
        if not train.rcm:
            return None
        ranges = Settings().ranges
        p = train.placements
        bases = {arm: (r["x"], r["y"], ranges[arm].turned_in(r["theta_deg"])) for arm, r in p.items()}
        return bases, float(np.mean([r["height_m"] for r in p.values()]))

    def available_arms(self, name: str) -> tuple[str, ...]:
        return tuple(a for a in logs.ARMS if a in self._entry(name).train.arms)

    def pattern(self, name: str, arm: str, ws: pattern.Workspace, test: bool = False,
                frame: str = AS_LOADED) -> pattern.WorkingPattern:
        p = self.placed(name, frame)
        rec = p.test if test else p.train
        if rec is None:
            raise ValueError(f"{name} has no test recording")
        traj = rec.arm(arm)
        return self._cached(self._patterns, (p.digest, arm, ws, test),
                            lambda: pattern.analyze(traj.positions, traj.rotations, ws, durations=traj.durations()))

    # -------------------------------------------------------------- worker entry points

    def _cached(self, cache: _Cache, key, compute):
        """cache[key], computed once (outside the lock: other views go on meanwhile)."""
        with self._lock:
            if key in cache.entries:
                cache.entries.move_to_end(key)
                return cache.entries[key][0]
        value = compute()
        with self._lock:
            cache.put(key, value)
        return value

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
            wp, z, tilt = opt.patterns[arm], opt.settings.base_z, opt.settings.tilt(arm)
            model = opt.settings.arm_model(arm)
            parts = scoring.score_poses(base.to_array(), wp.rep_positions, wp.rep_rotations, z, tilt=tilt, model=model)
            arms[arm] = Ghost(base, z, shown_pose(wp, parts, view.pose_rank, model)[0], tilt, model)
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
        out = {}
        placed = self.placed(view.recording, view.frame)
        patterns = {}
        for k, arm in enumerate(view.arms):
            progress(f"{arm}: working pattern", 0.5 * k / len(view.arms))
            patterns[arm] = self.pattern(view.recording, arm, ws, frame=view.frame)
            if cancel():
                raise Cancelled("superseded")
        if on_patterns is not None:
            on_patterns(patterns)
        scoring.wait_for_kernels(lambda note, waited: progress(note, min(0.9, waited / 10.0)), cancel)
        for k, arm in enumerate(view.arms):
            wp = patterns[arm]
            rng_ = settings.ranges[arm]
            theta_deg = float(view.contour_theta_deg[arm])
            progress(f"{arm}: score map", 0.5 + 0.5 * k / len(view.arms))
            res = map_resolution(len(wp.rep_positions))
            xs = np.linspace(*rng_.x, res)
            ys = np.linspace(*rng_.y, res)

            theta = np.radians(theta_deg)

            weights = wp.weights(view.weighting)
            model = view.model(arm)

            def score_map(wp=wp, xs=xs, ys=ys, theta=theta, weights=weights, arm=arm, model=model):
                XX, YY = np.meshgrid(xs, ys, indexing="xy")
                bases = np.column_stack([XX.ravel(), YY.ravel(), np.full(XX.size, theta)])
                return scoring.score_bases(bases, wp.rep_positions, wp.rep_rotations, wp.rep_visited, 0.0, z,
                                           min_shaft_distance=r_min, parts=True, weights=weights, cancel=cancel,
                                           tilt=settings.tilt(arm), model=model).reshape(len(ys), len(xs), 2)

            key = (placed.digest, arm, ws, model)
            map_parts = self._cached(self._maps, key + (theta_deg, z, r_min, tuple(rng_.x), tuple(rng_.y),
                                                        view.weighting), score_map)
            bx, by, bt = view.bases[arm]
            parts = self._cached(self._poses, key + ((bx, by, bt), z, r_min),
                                 lambda wp=wp, b=(bx, by, bt), arm=arm, model=model: scoring.score_poses(
                                     np.array([b[0], b[1], np.radians(b[2])]), wp.rep_positions, wp.rep_rotations, z,
                                     min_shaft_distance=r_min, tilt=settings.tilt(arm), model=model))
            out[arm] = ArmView(wp, xs, ys, scoring.combine(map_parts, view.alpha), map_parts, theta_deg,
                               (bx, by, bt), parts.final(wp.rep_visited, view.alpha, weights), parts,
                               *shown_pose(wp, parts, view.pose_rank, model))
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
        threshold = settings.clearance if settings.clearance is not None else CLEARANCE
        models = settings.models()  # the models are chosen on screen: in every key
        key = (placed.digest, view.bases["left"], view.bases["right"], z, settings.min_shaft_distance, inside,
               models["left"], models["right"])
        tilts = {arm: settings.tilt(arm) for arm in trajs}  # the mounts follow the recording (placed.digest)
        rep = self._cached(self._pairs, key + (threshold,), lambda: clearance.pair_replay(
            trajs["left"], trajs["right"], bases["left"], bases["right"], z, threshold, inside=inside,
            min_shaft_distance=settings.min_shaft_distance, tilts=tilts, models=models))
        il, ir = clearance.align(trajs["left"].t, trajs["right"].t)
        # Moments spread over the recording, the same whatever the bases: each map then depends
        # on the other arm's base only, and moving one arm recomputes one map.
        moments = np.linspace(0, len(il) - 1, min(len(il), COLLISION_MOMENTS)).astype(int)
        index = {"left": il, "right": ir}
        maps = {}
        for arm, other in (("left", "right"), ("right", "left")):
            if cancel():
                raise Cancelled("superseded")
            rng_ = settings.ranges[arm]
            xs = np.linspace(*rng_.x, COLLISION_MAP_RESOLUTION)
            ys = np.linspace(*rng_.y, COLLISION_MAP_RESOLUTION)
            theta = np.radians(float(view.contour_theta_deg[arm]))

            def compute(arm=arm, other=other, xs=xs, ys=ys, theta=theta):
                XX, YY = np.meshgrid(xs, ys, indexing="xy")
                grid = np.column_stack([XX.ravel(), YY.ravel(), np.full(XX.size, theta)])
                return pair.clearance_map(arm, trajs[arm], index[arm], grid, trajs[other], index[other], bases[other],
                                          settings, moments).reshape(len(ys), len(xs))

            mkey = (placed.digest, arm, view.bases[other], z, settings.min_shaft_distance, inside,
                    float(view.contour_theta_deg[arm]), tuple(rng_.x), tuple(rng_.y), models["left"], models["right"])
            maps[arm] = (xs, ys, self._cached(self._collision_maps, mkey, compute))
            progress("both arms: clearance", 0.5 if arm == "left" else 1.0)
        again = None
        if (opt is not None and opt.pair is not None and opt.recording == view.recording
                and not np.isclose(view.alpha, opt.settings.alpha)
                and all(r.candidates is not None for r in opt.arms.values())):
            progress("both arms: the pair at this α", 0.0)
            train = self.placed(opt.recording, opt.view.frame).train
            again = self._cached(self._pair_optima, (opt.serial, float(view.alpha)), lambda: pair.optimize_pair(
                opt.arms, opt.patterns, {arm: train.arm(arm) for arm in opt.arms},
                opt.settings.replace(alpha=float(view.alpha)), cancel=cancel))
        pv = PairView(view, rep, rep.summary(), settings, maps, len(moments), again)
        pv.ghosts = self.ghosts(opt, view)
        threshold = settings.clearance
        pv.contacts["robots"] = clearance.contacts(
            clearance.per_arm(models=models), result.arms["left"].q, bases["left"], result.arms["right"].q,
            bases["right"], z, threshold, inside, tilts=tilts)
        g = pv.ghosts.arms if pv.ghosts is not None else {}
        if set(g) == {"left", "right"}:
            pv.contacts["ghosts"] = clearance.contacts(
                clearance.per_arm(models={arm: g[arm].model for arm in g}), g["left"].q, g["left"].base.to_array(),
                g["right"].q, g["right"].base.to_array(), g["left"].base_z, threshold, inside,
                tilts={arm: g[arm].tilt for arm in g})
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
        patterns = {}
        for arm in view.arms:
            track(arm, "working pattern", 0.0)
            wp = self.pattern(view.recording, arm, settings.workspace, frame=view.frame)
            wpt = None
            if placed.test is not None and arm in placed.test.arms:
                wpt = self.pattern(view.recording, arm, settings.workspace, test=True, frame=view.frame)
            track(arm, "working pattern", 1.0)
            patterns[arm] = (wp, wpt)

        def result(placement) -> OptimumResult:
            provenance = dict(placed.provenance(view.recording))
            if placed.train.rcm:  # the recording says where its arms were: the move from there
                rec = recommendation.recommend(placement.arms, placement.pair, settings)
                recorded = placed.train.placements
                provenance["move"] = move.recommended_moves(
                    recorded, rec.bases, rec.scores, {arm: p[0] for arm, p in patterns.items()},
                    {arm: placed.train.arm(arm) for arm in rec.bases if arm in recorded}, settings)
            return OptimumResult(view, settings, placement.arms, {arm: p[0] for arm, p in patterns.items()},
                                 placement.pair, provenance, complete=placement.complete)

        placement = pipeline.optimize(
            patterns, {arm: placed.train.arm(arm) for arm in patterns}, settings, cancel=cancel,
            progress=lambda p: track(p.task, p.stage, p.fraction), surrogates=surrogates,
            on_answer=None if on_answer is None else (lambda p: on_answer(result(p))))
        return result(placement)


def export_notice(opt: OptimumResult, view: View | None) -> str:
    """What an export of ``opt`` is for, where the controls on screen (``view``) differ from
    what it was computed for; "" where they do not."""
    diff = opt.stale(view) if view is not None else []
    if not diff:
        return ""
    return ("This is the recommendation computed for " + "; ".join(diff)
            + ". It is not one for the settings on screen when it was exported: optimise again for those.")


def export_zip(opt: OptimumResult, view: View | None = None) -> bytes:
    """result.json, contour PNGs and report.html of an optimisation, zipped for download; with the
    move from the recorded set-up where there is one, and (view: the controls on screen) a
    notice on the sheet and in result.json where they differ from the optimisation's."""
    buf = io.BytesIO()
    provenance = dict(opt.provenance)
    notice = export_notice(opt, view)
    if notice:
        provenance["notice"] = notice
    with tempfile.TemporaryDirectory() as tmp:
        paths = report.write_outputs(tmp, opt.settings, opt.arms, title=opt.recording, provenance=provenance,
                                     pair=opt.pair)
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for p in paths.values():
                z.write(p, arcname=Path(p).name)
    return buf.getvalue()


def export_filename(opt: OptimumResult) -> str:
    """The download's name says whose result it is: ``baseplace_operator_a.zip``."""
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", opt.recording).strip("._") or "recording"
    return f"baseplace_{slug}.zip"


def range_centres() -> dict:
    """arm → (X [m], Y [m], Θ [°]) of the middle of its base range."""
    s = Settings()
    return {arm: (s.ranges[arm].center[0], s.ranges[arm].center[1], float(np.degrees(s.ranges[arm].center[2])))
            for arm in logs.ARMS}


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
