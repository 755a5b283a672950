"""The dashboard's model: recordings, the live view request and what the workers compute.

Nothing here imports viser, so the logic is testable without a browser. The server
(:mod:`app.dashboard.server`) turns GUI events into a new :class:`View` and submits it;
the live worker runs :meth:`Session.compute_view`, the optimisation worker
:meth:`Session.compute_optimum`.
"""

from __future__ import annotations

import io
import tempfile
import threading
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app import logs, optimize, pattern, report, scoring
from app.resources import SAMPLE_LOGS
from app.settings import Settings

MAX_UPLOAD_BYTES = 20 * 2**20
CONTOUR_RESOLUTION = 100

#: Optimisation budgets offered in the GUI: "quick" for a live demonstration, "paper" = defaults.
BUDGETS = {
    "quick (≈10 s per arm)": dict(samples=3000, grid=30, mlp_epochs=60, svr_max_train=1500, n_random=300),
    "paper (20,000 samples, 80³ grid)": {},
}


@dataclass(frozen=True)
class View:
    """Everything the live computation depends on. Angles in degrees, lengths in metres."""

    recording: str
    arms: tuple[str, ...]
    alpha: float
    workspace_center: tuple[float, float, float]
    workspace_size: tuple[float, float, float]
    voxel: float
    base_z: float
    bases: dict  # arm → (x, y, theta_deg), the "what if" placement
    contour_theta_deg: dict  # arm → Θ of the contour slice

    def settings(self, **changes) -> Settings:
        """The optimisation settings of this view, with ``changes`` (e.g. a budget) applied."""
        return Settings().replace(
            alpha=self.alpha, workspace_center=list(self.workspace_center), workspace_size=list(self.workspace_size),
            voxel=self.voxel, base_z=self.base_z, **changes,
        )


@dataclass
class ArmView:
    """Live results for one arm."""

    pattern: pattern.WorkingPattern
    contour_x: np.ndarray
    contour_y: np.ndarray
    contour: np.ndarray  # (R, R) exact scores, rows along y
    theta_deg: float
    base: tuple[float, float, float]  # x, y, theta_deg
    score: float
    parts: scoring.PoseScores  # per representative pose at the current base


@dataclass
class ViewResult:
    view: View
    arms: dict[str, ArmView]
    seconds: float = 0.0


@dataclass
class OptimumResult:
    recording: str
    settings: Settings
    arms: dict[str, optimize.ArmResult] = field(default_factory=dict)


class Session:
    """Recordings available to the dashboard and cached working patterns."""

    def __init__(self, train_paths=(), test_paths=(), sample_dir: Path = SAMPLE_LOGS):
        self._lock = threading.Lock()
        self.recordings: dict[str, tuple[logs.Recording, logs.Recording | None]] = {}
        self._patterns: OrderedDict = OrderedDict()
        if train_paths:
            train = [logs.load(p) for p in train_paths]
            test = [logs.load(p, transform=train[0].transform) for p in test_paths]
            for i, rec in enumerate(train):
                self.recordings[Path(rec.source).name or f"recording {i + 1}"] = (rec, test[i] if i < len(test) else None)
        else:
            for d in sorted(p for p in Path(sample_dir).iterdir() if (p / "train").is_dir()):
                rec = logs.load(d / "train")
                test = logs.load(d / "test", transform=rec.transform) if (d / "test").is_dir() else None
                self.recordings[d.name] = (rec, test)
        if not self.recordings:
            raise ValueError("no recordings to show")

    def add_upload(self, filename: str, content: bytes) -> str:
        """Read an uploaded recording; returns its name. Raises LogFormatError on bad files."""
        if len(content) > MAX_UPLOAD_BYTES:
            raise logs.LogFormatError(f"{filename}: {len(content) / 2**20:.1f} MB is over the {MAX_UPLOAD_BYTES // 2**20} MB upload limit")
        safe = Path(filename).name or "upload.csv"  # never a path from the browser
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / safe
            path.write_bytes(content)
            try:
                rec = logs.load(path)
            except logs.LogFormatError as exc:  # name the file as the user knows it
                raise logs.LogFormatError(str(exc).replace(str(path), safe)) from None
        rec.source = safe
        name = f"upload: {filename}"
        with self._lock:
            self.recordings[name] = (rec, None)
        return name

    def names(self) -> list[str]:
        with self._lock:
            return list(self.recordings)

    def recording(self, name: str) -> tuple[logs.Recording, logs.Recording | None]:
        with self._lock:
            if name not in self.recordings:
                raise ValueError(f"unknown recording {name!r}")
            return self.recordings[name]

    def available_arms(self, name: str) -> tuple[str, ...]:
        return tuple(a for a in logs.ARMS if a in self.recording(name)[0].arms)

    def pattern(self, name: str, arm: str, ws: pattern.Workspace, test: bool = False) -> pattern.WorkingPattern:
        key = (name, arm, ws, test)
        with self._lock:
            if key in self._patterns:
                self._patterns.move_to_end(key)
                return self._patterns[key]
        train_rec, test_rec = self.recording(name)
        rec = test_rec if test else train_rec
        traj = rec.arm(arm)
        wp = pattern.analyze(traj.positions, traj.rotations, ws)
        with self._lock:
            self._patterns[key] = wp
            while len(self._patterns) > 16:
                self._patterns.popitem(last=False)
        return wp

    # -------------------------------------------------------------- worker entry points

    def compute_view(self, view: View, cancel, progress) -> ViewResult:
        import time

        t0 = time.perf_counter()
        settings = view.settings()
        ws = settings.workspace
        out = {}
        for k, arm in enumerate(view.arms):
            progress(f"{arm}: working pattern", k / len(view.arms))
            wp = self.pattern(view.recording, arm, ws)
            if cancel():
                raise scoring.Cancelled("superseded")
            rng_ = settings.ranges[arm]
            theta = np.radians(view.contour_theta_deg[arm])
            progress(f"{arm}: score map", (k + 0.5) / len(view.arms))
            xs = np.linspace(*rng_.x, CONTOUR_RESOLUTION)
            ys = np.linspace(*rng_.y, CONTOUR_RESOLUTION)
            XX, YY = np.meshgrid(xs, ys, indexing="xy")
            bases = np.column_stack([XX.ravel(), YY.ravel(), np.full(XX.size, theta)])
            grid = scoring.score_bases(bases, wp.rep_positions, wp.rep_rotations, wp.rep_visited, settings.alpha,
                                       settings.base_z, min_shaft_distance=settings.min_shaft_distance, cancel=cancel)
            bx, by, bt = view.bases[arm]
            base = np.array([bx, by, np.radians(bt)])
            parts = scoring.score_poses(base, wp.rep_positions, wp.rep_rotations, settings.base_z,
                                        min_shaft_distance=settings.min_shaft_distance)
            score = parts.final(wp.rep_visited, settings.alpha)
            out[arm] = ArmView(wp, xs, ys, grid.reshape(XX.shape), float(view.contour_theta_deg[arm]),
                               (bx, by, bt), score, parts)
        progress("done", 1.0)
        return ViewResult(view, out, time.perf_counter() - t0)

    def compute_optimum(self, request: tuple[View, str], cancel, progress) -> OptimumResult:
        view, budget = request
        settings = view.settings(**BUDGETS[budget])
        result = OptimumResult(view.recording, settings)
        _, test_rec = self.recording(view.recording)
        for arm in view.arms:
            progress(f"{arm}: working pattern", 0.0)
            wp = self.pattern(view.recording, arm, settings.workspace)
            wpt = None
            if test_rec is not None and arm in test_rec.arms:
                wpt = self.pattern(view.recording, arm, settings.workspace, test=True)
            result.arms[arm] = optimize.optimize_arm(arm, wp, settings, wpt, progress=progress, cancel=cancel)
        return result


def export_zip(opt: OptimumResult) -> bytes:
    """result.json, contour PNGs and report.html of an optimisation, zipped for download."""
    buf = io.BytesIO()
    with tempfile.TemporaryDirectory() as tmp:
        paths = report.write_outputs(tmp, opt.settings, opt.arms, title=opt.recording,
                                     sources={"recording": opt.recording})
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for p in paths.values():
                z.write(p, arcname=Path(p).name)
    return buf.getvalue()


def default_view(session: Session, name: str | None = None) -> View:
    name = name or session.names()[0]
    s = Settings()
    arms = session.available_arms(name)
    bases = {arm: (s.ranges[arm].center[0], s.ranges[arm].center[1], float(np.degrees(s.ranges[arm].center[2])))
             for arm in logs.ARMS}
    thetas = {arm: bases[arm][2] for arm in logs.ARMS}
    return View(name, arms, s.alpha, s.workspace_center, s.workspace_size, s.voxel, s.base_z, bases, thetas)
