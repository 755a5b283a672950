"""All settings of an optimisation, shared by the CLI and the dashboard, as JSON.

Default base ranges, in our world frame (z up, workspace box centred at the origin, x
along the table, the left arm on the +y side). The base pose (X, Y) is the RCM, i.e. the
port, at base_z = 0.13 m above the workspace centre. Each range is 16 cm × 16 cm × 60° (the
paper's Θ span) and was placed, by a coarse exact scan of the sample operators, so that
their optima fall inside it: the left arm works best with the port a few cm left of the
midline and the arm body turned 20–40° towards the table end, Θ ∈ [-60°, 0°]. At the centre
of the range 98–100 % of the representative poses are reachable; towards the corners the
shaft no longer reaches the far voxels with the wrist inside ±80° and the reachable fraction
falls to 50–85 % (measured on the sample operators), while joint margins and manipulability
vary throughout, so the landscape is neither flat nor mostly zero. At Θ = 0 the left arm's body
points along +y. The right range mirrors the left about y = 0 (Θ → 180° − Θ).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from app import arm_model, frames, logs
from app.arm_model import ArmModel
from app.cart_error import CartError
from app.dvrk_catalogue import ModelError
from app.files import read_json
from app.ports import CLEARANCE, PORT_SEPARATION, PortRegion
from app.tolerance import LEVELS as TOLERANCE_LEVELS
from app.tolerance import check_level
from app.workspace import WEIGHTINGS, Workspace


def _pair(name: str, v) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two numbers [low, high], got {v!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise ValueError(f"{name} must be finite with low < high, got [{lo}, {hi}]")
    return lo, hi


def _per_arm(name: str, value, shape: str, check) -> dict:
    """{arm: check(arm, v)} of a settings field given per arm, refusing what is not an object
    of arms "left" / "right"."""
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be an object {{arm: {shape}}}")
    for arm in value:
        if arm not in ("left", "right"):
            raise ValueError(f"{name}: unknown arm {arm!r} (expected left, right)")
    return {arm: check(arm, v) for arm, v in value.items()}

@dataclass(frozen=True)
class BaseRange:
    """Box of base poses: x, y [m], theta_deg [deg]."""

    x: tuple[float, float]
    y: tuple[float, float]
    theta_deg: tuple[float, float]

    def __post_init__(self):
        object.__setattr__(self, "x", _pair("base range x", self.x))
        object.__setattr__(self, "y", _pair("base range y", self.y))
        object.__setattr__(self, "theta_deg", _pair("base range theta_deg", self.theta_deg))

    @property
    def lower(self):
        return (self.x[0], self.y[0], math.radians(self.theta_deg[0]))

    @property
    def upper(self):
        return (self.x[1], self.y[1], math.radians(self.theta_deg[1]))

    @property
    def center(self):
        return tuple(0.5 * (a + b) for a, b in zip(self.lower, self.upper))

    def turned_in(self, theta_deg: float) -> float:
        """A heading [°] turned by whole turns into [low, low + 360): inside the Θ range where
        it can be (a recorded heading of −150° is 210° for a range of 180° … 240°)."""
        lo = self.theta_deg[0]
        return (float(theta_deg) - lo) % 360.0 + lo


DEFAULT_RANGES = {
    "left": BaseRange(x=(-0.10, 0.06), y=(-0.05, 0.11), theta_deg=(-60.0, 0.0)),
    "right": BaseRange(x=(-0.10, 0.06), y=(-0.11, 0.05), theta_deg=(180.0, 240.0)),
}


def _number(name: str, v) -> float:
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def _integer(name: str, v, lo: int) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or v < lo:
        raise ValueError(f"{name} must be an integer ≥ {lo}, got {v!r}")
    return v


@dataclass(frozen=True)
class Problem:
    """What is placed and how it is scored: each arm's base range, the base height, α, the
    workspace and its voxels, the safety distance, the weighting of visited poses, the arms'
    tilted mounts and their arm models."""

    ranges: dict = field(default_factory=lambda: dict(DEFAULT_RANGES))
    base_z: float = 0.13  # RCM height above the world origin [m]
    alpha: float = 0.5
    workspace_center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    workspace_size: tuple[float, float, float] = (0.2, 0.1, 0.1)
    voxel: float = 0.02
    min_shaft_distance: float = 0.045
    # How a visited representative pose counts (app.pattern.WorkingPattern.weights): "voxel"
    # (the paper: 1 each) or "time" (by its share of the recording's time).
    weighting: str = "voxel"
    # A fixed rotation per arm after Θ (arm → 3 × 3 rows; an arm without one is upright, the
    # paper's model): T_world_base = Trans(X, Y, base_z) · Rz(Θ) · R_tilt. Its x axis has no y
    # component, so Θ stays the heading of the base's x axis. Set from a recording whose remote
    # centres are tilted (app.move.recorded_tilts).
    base_tilt: dict = field(default_factory=dict)
    # Each arm's arm and instrument (app.arm_model.ArmModel; arm → model, or its dict, or the short
    # form {"arm": "si", "instrument": "420006"}); an arm without one is the Classic PSM with the
    # Classic large needle driver 400006, the paper's robot.
    arm_models: dict = field(default_factory=dict)

    def __post_init__(self):
        ranges = {}
        for arm, r in dict(self.ranges).items():
            if arm not in ("left", "right"):
                raise ValueError(f"ranges: unknown arm {arm!r} (expected left, right)")
            ranges[arm] = r if isinstance(r, BaseRange) else BaseRange(**r)
        object.__setattr__(self, "ranges", ranges)
        for name in ("base_z", "alpha", "voxel", "min_shaft_distance"):
            object.__setattr__(self, name, _number(name, getattr(self, name)))
        if self.weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {', '.join(map(repr, WEIGHTINGS))}, got {self.weighting!r}")
        self._check_base_tilt()
        self._check_arm_models()
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha}")
        if self.min_shaft_distance < 0:
            raise ValueError("lasso_alpha, svr_epsilon, min_shaft_distance must be ≥ 0; svr_c, mlp_lr > 0")
        object.__setattr__(self, "workspace_center", tuple(float(v) for v in self.workspace_center))
        object.__setattr__(self, "workspace_size", tuple(float(v) for v in self.workspace_size))
        Workspace(self.workspace_center, self.workspace_size, self.voxel)  # raises on an impossible box

    def _check_base_tilt(self) -> None:
        def tilt(arm, R):
            R = frames.check_rotation(R, f"base_tilt.{arm}")
            if abs(R[1, 0]) > 1e-6:
                raise ValueError(f"base_tilt.{arm} turns the heading (its x axis has a y component {R[1, 0]:+.2e}): "
                                 "Θ turns the base, the tilt only tilts it")
            return tuple(tuple(float(v) for v in row) for row in R)

        object.__setattr__(self, "base_tilt", _per_arm("base_tilt", self.base_tilt, "3 × 3 rotation rows", tilt))

    def _check_arm_models(self) -> None:
        def model(arm, m):
            try:
                return ArmModel.from_dict(m)
            except ModelError as exc:
                raise ValueError(f"arm_models.{arm}: {exc}") from None

        object.__setattr__(self, "arm_models", _per_arm("arm_models", self.arm_models, "arm model", model))


@dataclass(frozen=True)
class Surrogates:
    """The paper's pipeline: the sampled dataset, the three surrogates' hyper-parameters, the grid
    the best one is searched on, the random placements of the test tasks, the contour and the seed."""

    samples: int = 20_000
    holdout_fraction: float = 0.2
    grid: int = 80  # grid points per axis: grid³ candidate bases
    lasso_alpha: float = 0.5
    svr_c: float = 100.0
    svr_epsilon: float = 0.01  # on standardised scores
    svr_max_train: int = 1_800  # SVR training cost is quadratic; it sees a random subset (two models: both parts)
    mlp_hidden: tuple[int, ...] = (48, 96, 192)
    mlp_lr: float = 1e-2
    mlp_epochs: int = 250
    mlp_batch: int = 256
    n_random: int = 1_000
    contour_resolution: int = 100
    seed: int = 0

    def __post_init__(self):
        for name in ("holdout_fraction", "lasso_alpha", "svr_c", "svr_epsilon", "mlp_lr"):
            object.__setattr__(self, name, _number(name, getattr(self, name)))
        if not 0.05 <= self.holdout_fraction <= 0.5:
            raise ValueError(f"holdout_fraction must be in [0.05, 0.5], got {self.holdout_fraction}")
        for name, lo in (("samples", 50), ("grid", 2), ("svr_max_train", 10), ("mlp_epochs", 1),
                         ("mlp_batch", 1), ("n_random", 1), ("contour_resolution", 10)):
            _integer(name, getattr(self, name), lo)
        if self.grid > 200:
            raise ValueError(f"grid must be at most 200 points per axis (8,000,000 bases), got {self.grid}")
        if self.lasso_alpha < 0 or self.svr_c <= 0 or self.svr_epsilon < 0 or self.mlp_lr <= 0:
            raise ValueError("lasso_alpha, svr_epsilon, min_shaft_distance must be ≥ 0; svr_c, mlp_lr > 0")
        hidden = tuple(self.mlp_hidden)
        if not hidden or any(not isinstance(h, int) or h < 1 for h in hidden):
            raise ValueError(f"mlp_hidden must be positive integers, got {self.mlp_hidden!r}")
        object.__setattr__(self, "mlp_hidden", hidden)


@dataclass(frozen=True)
class Frames:
    """How the recordings are put into the world frame (app.frames, logs.load): at most one of
    frame, rotate, transform; frame None: "world" for files marked '# frame: world', else "auto"."""

    frame: str | None = None
    rotate: str | None = None  # rotations about world axes, e.g. "x=-90,z=90"
    transform: tuple | None = None  # a 4 × 4 log → world matrix (rows)
    tool_point: str | float = "dvrk"  # the logged point: "dvrk" (measured_cp), "jaw-tip", or an offset [m]

    def __post_init__(self):
        given = [k for k in ("frame", "rotate", "transform") if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"settings: give one of frame, rotate, transform, not {' and '.join(given)}")
        if self.frame is not None and self.frame not in frames.FRAMES:
            raise ValueError(f"frame must be one of {', '.join(frames.FRAMES)} (or null), got {self.frame!r}")
        if self.rotate is not None:
            frames.parse_rotations(self.rotate)
        if self.transform is not None:
            T = frames.check_rigid(self.transform, "settings transform")
            object.__setattr__(self, "transform", tuple(tuple(float(v) for v in row) for row in T))
        logs.tool_point_offset(self.tool_point)


@dataclass(frozen=True)
class TwoArms:
    """Both arms together (app.pair, README "Two arms"): optimise the pair when both arms are
    present, with at least ``clearance`` [m] between the arms outside the patient over the
    recording (None: not checked), ports at least ``port_separation`` [m] apart (0: not checked)
    and each port inside its polygon of ``port_regions`` (arm → [[x, y], …] [m]; an arm without
    one: its base range). clearance_inside: measure the arms below the port plane too."""

    pair: bool = True
    clearance: float | None = CLEARANCE
    clearance_inside: bool = False
    port_separation: float = PORT_SEPARATION
    port_regions: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.clearance is not None:
            if isinstance(self.clearance, bool) or not isinstance(self.clearance, (int, float)) \
                    or not math.isfinite(self.clearance) or not -0.5 <= self.clearance <= 0.5:
                raise ValueError(f"clearance must be a number of metres in [-0.5, 0.5] or null, got {self.clearance!r}")
            object.__setattr__(self, "clearance", float(self.clearance))
        for name in ("pair", "clearance_inside"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if isinstance(self.port_separation, bool) or not isinstance(self.port_separation, (int, float)) \
                or not 0.0 <= self.port_separation <= 1.0:
            raise ValueError(f"port_separation must be a number of metres in [0, 1], got {self.port_separation!r}")
        object.__setattr__(self, "port_separation", float(self.port_separation))

        def region(arm, vertices):
            try:
                return tuple(tuple(v) for v in PortRegion(vertices).to_list())
            except (TypeError, ValueError) as exc:
                raise ValueError(f"port_regions.{arm}: {exc}") from None

        object.__setattr__(self, "port_regions", _per_arm("port_regions", self.port_regions, "[[x, y], …]", region))


@dataclass(frozen=True)
class Tolerances:
    """How far off a placement may be (app.tolerance): the region where the exact score stays
    within each of ``tolerance_levels`` of the optimum; and the cart error (app.robust):
    robust_radius [m] and ±robust_theta_deg [°] (both 0: none). With one, the recommendation is
    the placement whose every constraint holds over it, its worst exact score highest (issue 34:
    nobody places a cart exactly, so the default has room)."""

    tolerance_levels: tuple[float, ...] = TOLERANCE_LEVELS
    robust_radius: float = 0.01
    robust_theta_deg: float = 5.0

    def __post_init__(self):
        levels = self.tolerance_levels
        if isinstance(levels, (int, float)):
            levels = (levels,)
        if not isinstance(levels, (list, tuple)) or not 1 <= len(levels) <= 4:
            raise ValueError(f"tolerance_levels must be 1 to 4 fractions, e.g. [0.01, 0.02], got {levels!r}")
        try:
            levels = tuple(sorted({check_level(v) for v in levels}))
        except ValueError as exc:
            raise ValueError(f"tolerance_levels: {exc}") from None
        object.__setattr__(self, "tolerance_levels", levels)
        for name in ("robust_radius", "robust_theta_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a number ≥ 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        self.cart_error  # noqa: B018 - raises on an error beyond what robust placement handles

    @property
    def cart_error(self):
        """The robust optimum's app.cart_error.CartError, or None (robust_radius and robust_theta_deg 0)."""
        if self.robust_radius == 0 and self.robust_theta_deg == 0:
            return None
        return CartError(self.robust_radius, self.robust_theta_deg)


#: Settings' parts, by the attribute that holds each; every field belongs to one.
PARTS = {"problem": Problem, "surrogates": Surrogates, "frames": Frames, "two_arms": TwoArms, "tolerance": Tolerances}
#: field → the part that holds it, in the order today's JSON writes them.
FIELDS = {f.name: part for part, cls in PARTS.items() for f in fields(cls)}
_JSON_ORDER = ("ranges", "base_z", "alpha", "workspace_center", "workspace_size", "voxel", "min_shaft_distance",
               "samples", "holdout_fraction", "grid", "lasso_alpha", "svr_c", "svr_epsilon", "svr_max_train",
               "mlp_hidden", "mlp_lr", "mlp_epochs", "mlp_batch", "n_random", "contour_resolution", "seed", "frame",
               "rotate", "transform", "tool_point", "pair", "clearance", "clearance_inside", "port_separation",
               "port_regions", "tolerance_levels", "robust_radius", "robust_theta_deg", "weighting", "base_tilt",
               "arm_models")


@dataclass(frozen=True, init=False)
class Settings:
    """All settings of an optimisation, in five frozen parts (``problem``, ``surrogates``,
    ``frames``, ``two_arms``, ``tolerance``), each validated on its own. Built from the flat
    fields (``Settings(alpha=0.3, samples=3000)``) or from parts, and read flat too
    (``settings.alpha`` is ``settings.problem.alpha``); the JSON is flat, as every earlier
    version wrote it, and a grouped object ({"problem": {...}, ...}) loads as well."""

    problem: Problem
    surrogates: Surrogates
    frames: Frames
    two_arms: TwoArms
    tolerance: Tolerances

    def __init__(self, **values):
        unknown = sorted(set(values) - set(FIELDS) - set(PARTS))
        if unknown:
            raise TypeError(f"Settings got unexpected keyword argument(s) {', '.join(unknown)}")
        for part, cls in PARTS.items():
            given = values.get(part)
            if given is not None and not isinstance(given, cls):
                raise TypeError(f"Settings: {part} must be a {cls.__name__}")
            own = {k: v for k, v in values.items() if FIELDS.get(k) == part}
            base = given if given is not None else cls()
            object.__setattr__(self, part, dataclasses.replace(base, **own) if own else base)

    def __getattr__(self, name: str):
        part = FIELDS.get(name)
        if part is None:
            raise AttributeError(f"Settings has no {name!r}")
        return getattr(object.__getattribute__(self, part), name)

    def arm_model(self, arm: str | None):
        """The arm's app.arm_model.ArmModel (default: Classic + 400006; arm None: the default)."""
        return self.arm_models.get(arm) or arm_model.default()

    def models(self) -> dict:
        """arm → ArmModel of both arms."""
        return {arm: self.arm_model(arm) for arm in ("left", "right")}

    def tilt(self, arm: str):
        """The arm's R_tilt (3, 3), or None where it is upright (T_world_base = Trans · Rz(Θ))."""
        R = self.base_tilt.get(arm)
        return None if R is None else np.array(R)

    def port_region(self, arm: str):
        """The arm's allowed port region (app.ports.PortRegion): as set, else its base range."""
        v = self.port_regions.get(arm)
        return PortRegion(v) if v is not None else PortRegion.from_range(self.ranges[arm])

    def frame_options(self) -> dict:
        """The keyword arguments of :func:`app.logs.load` that put recordings into the world frame."""
        return {"frame": self.frame, "rotate": self.rotate, "transform": self.transform, "tool_point": self.tool_point}

    @property
    def cart_error(self):
        """The robust optimum's app.cart_error.CartError, or None (robust_radius and robust_theta_deg 0)."""
        return self.tolerance.cart_error

    @property
    def replay_threshold(self) -> float:
        """The clearance [m] a pair replay reports the time below: the minimum clearance, or where
        it is not checked (None) the default one."""
        return self.clearance if self.clearance is not None else CLEARANCE

    @property
    def workspace(self) -> Workspace:
        return Workspace(self.workspace_center, self.workspace_size, self.voxel)

    def replace(self, **changes) -> Settings:
        d = self.to_dict()
        d.update(changes)
        return Settings.from_dict(d)

    def digest(self) -> str:
        """12 hex digits that name these settings (SHA-256 of their JSON): what a printed set-up
        sheet carries so that it can be matched to its result.json."""

        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:12]

    def to_dict(self) -> dict:
        flat = {}
        for part in PARTS:
            flat.update(asdict(getattr(self, part)))
        d = {k: flat[k] for k in _JSON_ORDER}
        d["ranges"] = {arm: asdict(r) for arm, r in self.ranges.items()}
        d["arm_models"] = {arm: m.to_dict() for arm, m in self.arm_models.items()}
        return json.loads(json.dumps(d))  # tuples → lists, plain JSON types

    @classmethod
    def from_dict(cls, d) -> Settings:
        if not isinstance(d, dict):
            raise ValueError(f"settings must be a JSON object, got {type(d).__name__}")
        d = dict(d)
        for part in PARTS:  # the grouped form: its parts' fields, flat
            if isinstance(d.get(part), dict):
                d.update(d.pop(part))
        unknown = sorted(set(d) - set(FIELDS))
        if unknown:
            raise ValueError(f"settings: unknown key(s) {', '.join(unknown)}")
        if "ranges" in d:
            if not isinstance(d["ranges"], dict):
                raise ValueError("settings: ranges must be an object {arm: {x, y, theta_deg}}")
            try:
                d["ranges"] = {arm: BaseRange(**r) for arm, r in d["ranges"].items()}
            except TypeError as exc:
                raise ValueError(f"settings: bad base range ({exc})") from None
        try:
            return cls(**d)
        except TypeError as exc:
            raise ValueError(f"settings: {exc}") from None

    @classmethod
    def load(cls, path) -> Settings:
        """Settings from a JSON file: a settings object or a result.json holding one."""
        path = Path(path)
        data = read_json(path, "settings")
        if isinstance(data, dict) and "settings" in data and "arms" in data:
            data = data["settings"]
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
