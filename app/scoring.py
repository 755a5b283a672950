"""Exact base-pose scores (paper §III-B; docs/api.md: "app.scoring").

For a base pose (X, Y, Θ) the PSM base frame is ``T_world_base = Trans(X, Y, base_z) · Rz(Θ)``,
or ``Trans(X, Y, base_z) · Rz(Θ) · R_tilt`` on a tilted mount (``tilt=``: a recorded set-up's).
Every representative tool pose (given in the world frame) is solved with the closed-form
IK; a reachable pose scores ``joint_margin + lm + am`` (0 … 3), an unreachable one 0.
The final score sums pose scores with weight 1 for visited voxels and α for unvisited ones.

Two backends compute the same numbers: a vectorised numba kernel (:mod:`app._score_kernels`, the
default when numba imports; it compiles in the background from :func:`compile_in_background`,
only the kernel sets a caller asks for, and runs on a thread of its own, :func:`launch`) and a
pure-numpy path built on :mod:`app.kinematics` (``backend="numpy"``).
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from app import arm_model
from app import kinematics as kin
from app.arm_model import ArmModel
from app.errors import Cancelled
from app.validation import validate_bases, validate_poses, validate_tilt

try:  # numba is optional: the numpy path is always available and tested
    import numba

    from app import _clearance_kernels
    from app import _score_kernels as _kernels
except ImportError:  # pragma: no cover - exercised only where numba is missing
    _kernels = None

HAVE_NUMBA = _kernels is not None
# Evaluations per numpy chunk: about 3 kB of temporaries each, so ~150 MB per chunk.
_NUMPY_CHUNK_EVALS = 50_000
# Numba chunks: only the (M,) output is allocated; chunks exist for progress and cancel, so
# they are capped by evaluations too (about 0.5 s of work), whatever the pose count.
_NUMBA_CHUNK_BASES = 16_384
_NUMBA_CHUNK_EVALS = 15_000_000
# Every parallel kernel is launched from one thread of its own (launch), one at a time:
# - where neither OpenMP nor TBB is present numba falls back to its workqueue layer, which
#   aborts the process when two threads (the dashboard's live and optimisation workers)
#   launch parallel kernels at once; each launch already uses every core, so serialising
#   chunks (≤ ~0.5 s each) costs no throughput;
# - launched from the main thread, the same kernel ran at half the speed in some processes
#   and not in others (the main thread's share took twice the time; never in a thread).
_LAUNCHER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="baseplace-kernels")


def launch(kernel, *args):
    """kernel(*args) on the kernel thread, with the caller's numba thread count (a thread-local
    setting: a study's worker process sets 1); returns its result (raises its error) here."""
    return _LAUNCHER.submit(_with_threads, numba.get_num_threads(), kernel, args).result()


def _with_threads(n_threads: int, kernel, args):
    numba.set_num_threads(n_threads)
    return kernel(*args)


@dataclass(frozen=True)
class PoseScores:
    """Per-pose parts of the score for one base. All arrays have shape (N,)."""

    joint_margin: np.ndarray
    lm: np.ndarray  # linear manipulability, sqrt(λmin/λmax) of J_v J_vᵀ
    am: np.ndarray  # angular manipulability, the same for J_ω J_ωᵀ
    reachable: np.ndarray  # bool
    q: np.ndarray  # (N, 6) joint values (meaningful where reachable)

    @property
    def total(self) -> np.ndarray:
        """score_JM + score_M per pose, 0 where unreachable."""
        return np.where(self.reachable, self.joint_margin + self.lm + self.am, 0.0)

    def final(self, visited: np.ndarray, alpha: float, weights=None) -> float:
        """The final score of this base: weight 1 for visited poses, α for the others, each
        times the pose's weight (N,) where given (WorkingPattern.weights)."""
        w = np.where(visited, 1.0, alpha)
        return float((w if weights is None else w * weights) @ self.total)


# --------------------------------------------------------------------------- validation


def _validate_scalars(alpha, base_z, min_shaft_distance, joint_weights):
    if not np.isfinite(alpha) or not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    if not np.isfinite(base_z):
        raise ValueError(f"base_z must be finite, got {base_z}")
    if not np.isfinite(min_shaft_distance) or min_shaft_distance < 0:
        raise ValueError(f"min_shaft_distance must be ≥ 0 m, got {min_shaft_distance}")
    if joint_weights is None:
        return np.full(6, 1.0 / 6.0)
    w = np.asarray(joint_weights, dtype=np.float64)
    if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"joint_weights must be 6 finite non-negative numbers with a positive sum, got {w}")
    return w / w.sum()


def _validate_visited(visited, weights, n: int):
    visited = np.asarray(visited)
    if visited.shape != (n,) or visited.dtype != bool:
        raise ValueError(f"visited must be a bool array of shape ({n},), got {visited.dtype} {visited.shape}")
    weights = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    if weights.shape != (n,) or not np.all(np.isfinite(weights)) or np.any(weights < 0):
        raise ValueError(f"weights must be {n} finite numbers ≥ 0, one per pose")
    return visited, weights


# --------------------------------------------------------------------------- numpy backend


def _world_to_base(bases: np.ndarray, positions, rotations, base_z, tilt):
    """Tool poses in each base frame: (M*N, 4, 4), bases-major; tilt (9,) as validate_tilt's."""
    c, s = np.cos(bases[:, 2]), np.sin(bases[:, 2])
    R_base_world = np.zeros((len(bases), 3, 3))
    R_base_world[:, 0, 0], R_base_world[:, 0, 1] = c, s
    R_base_world[:, 1, 0], R_base_world[:, 1, 1] = -s, c
    R_base_world[:, 2, 2] = 1.0
    R_base_world = tilt.reshape(3, 3).T @ R_base_world  # R_tiltᵀ · Rz(−Θ)
    origin = np.column_stack([bases[:, :2], np.full(len(bases), base_z)])
    T = np.zeros((len(bases), len(positions), 4, 4))
    T[..., :3, 3] = np.einsum("mij,mnj->mni", R_base_world, positions[None] - origin[:, None])
    T[..., :3, :3] = np.einsum("mij,njk->mnik", R_base_world, rotations)
    T[..., 3, 3] = 1.0
    return T.reshape(-1, 4, 4)


def _inverse_condition(JJt: np.ndarray) -> np.ndarray:
    lam = np.linalg.eigvalsh(JJt)
    return np.sqrt(np.clip(lam[..., 0], 0.0, None) / lam[..., -1])


def _pose_terms_numpy(T_base_tool, min_shaft_distance, w, model: ArmModel):
    q, ok = kin.ik(T_base_tool, min_shaft_distance, model)
    J = kin.jacobian(q, model)
    jm = kin.joint_margin(q, w, model)
    Jv, Jw = J[:, :3], J[:, 3:]
    lm = _inverse_condition(Jv @ Jv.transpose(0, 2, 1))
    am = _inverse_condition(Jw @ Jw.transpose(0, 2, 1))
    return q, ok, jm, lm, am


# --------------------------------------------------------------------------- numba backend


def _columns(positions, rotations):
    """Poses as columns for the kernel: (3, N) positions, (9, N) row-major rotations."""
    return np.ascontiguousarray(positions.T), np.ascontiguousarray(rotations.reshape(-1, 9).T)


def validate_model(model) -> ArmModel:
    """The arm's model (app.arm_model.ArmModel); None: the Classic PSM with 400006."""
    if model is None:
        return arm_model.default()
    if not isinstance(model, ArmModel):
        raise ValueError(f"model must be an app.arm_model.ArmModel, got {type(model).__name__}")
    return model


def _pick_backend(backend: str) -> str:
    if backend not in ("auto", "numba", "numpy"):
        raise ValueError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    if backend == "numba" and not HAVE_NUMBA:
        raise ValueError("backend='numba' requested but numba is not installed")
    if backend == "auto":
        return "numba" if HAVE_NUMBA else "numpy"
    return backend


# --------------------------------------------------------------------------- compiling

# What a wait for the compile says (dashboard status, CLI stderr). Measured here: 3.5 s for
# the scoring kernels and 6.5 s for all of them (bench/bench_coldstart.py); a slower CPU takes
# up to about twice that.
COMPILE_NOTE = "Compiling the scoring kernels (first run after install, about 10 s)"
#: The kernel sets a caller can have compiled (or loaded from numba's cache) ahead of use:
#: the scores of many bases (score_bases), the parts at one base (score_poses), the arm-pair
#: clearances (app.clearance, app.pair), the float32 scores of many bases (score_bases'
#: ``dtype=np.float32``: the dashboard's maps, app.maps.score_map). A command asks for the ones
#: it runs and waits for them, so that each one it compiles is also cached before it exits.
KERNEL_SETS = ("bases", "poses", "clearance", "screen")
SCORING_KERNELS = ("bases", "poses")


class _Compiler:
    """Compiles the kernel sets asked for, in the order asked, on one daemon thread."""

    def __init__(self):
        self.lock = threading.Lock()
        self.ready = {name: threading.Event() for name in KERNEL_SETS}
        self.errors: dict[str, BaseException] = {}
        self.asked: list[str] = []
        self.thread: threading.Thread | None = None

    def ask(self, names) -> None:
        unknown = set(names) - set(KERNEL_SETS)
        if unknown:
            raise ValueError(f"unknown kernel sets {sorted(unknown)}; the sets are {', '.join(KERNEL_SETS)}")
        with self.lock:
            if _kernels is None:  # nothing to compile: the numpy backend
                for name in names:
                    self.ready[name].set()
                return
            self.asked += [n for n in names if n not in self.asked]
            if self.thread is None and not all(self.ready[n].is_set() for n in names):
                self.thread = threading.Thread(target=self._run, name="baseplace-compile", daemon=True)
                self.thread.start()

    def _run(self) -> None:
        while True:
            with self.lock:
                todo = [n for n in self.asked if not self.ready[n].is_set()]
                if not todo:
                    self.thread = None
                    return
            try:
                _WARM_UPS[todo[0]](launch)
            except BaseException as exc:  # re-raised in the waiting thread
                self.errors[todo[0]] = exc
            finally:
                self.ready[todo[0]].set()


_compiler = _Compiler()
_WARM_UPS = {} if _kernels is None else {
    "bases": _kernels.warm_up_bases, "poses": _kernels.warm_up_poses, "clearance": _clearance_kernels.warm_up,
    "screen": lambda launch: _kernels.warm_up_bases(launch, np.float32)}


def compile_in_background(kernels=KERNEL_SETS) -> None:
    """Start compiling (or loading from numba's cache) the kernel sets named (KERNEL_SETS) in a
    daemon thread, each once per process, so that the first score does not wait for it.
    Without numba: nothing to do."""
    _compiler.ask(kernels)


def ready(kernels) -> bool:
    """Whether the kernel sets named are compiled (or loaded) and usable now, without waiting."""
    return all(_compiler.ready[name].is_set() and name not in _compiler.errors for name in kernels)


def wait_for_kernels(note=None, cancel=None, poll_s: float = 0.25, kernels=SCORING_KERNELS) -> None:
    """Block until the kernel sets named (default: the scoring ones) are compiled, starting
    their compile if it has not started.

    While it waits, ``note(COMPILE_NOTE, seconds waited)`` is called every poll_s (a warm
    numba cache loads within the first poll: then never); cancel() returning True raises
    :class:`Cancelled`. A failed compile raises its error here.
    """
    _compiler.ask(kernels)
    t0 = time.perf_counter()
    for name in kernels:
        while not _compiler.ready[name].wait(poll_s):
            if cancel is not None and cancel():
                raise Cancelled("cancelled while compiling")
            if note is not None:
                note(COMPILE_NOTE, time.perf_counter() - t0)
        if name in _compiler.errors:
            raise RuntimeError(f"compiling the scoring kernels failed: {_compiler.errors[name]}") \
                from _compiler.errors[name]


# --------------------------------------------------------------------------- public API


def score_bases(
    bases,
    positions,
    rotations,
    visited,
    alpha: float,
    base_z: float,
    *,
    min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE,
    joint_weights=None,
    backend: str = "auto",
    parts: bool = False,
    weights=None,
    progress=None,
    cancel=None,
    tilt=None,
    model: ArmModel | None = None,
    dtype=np.float64,
) -> np.ndarray:
    """Final score of each base pose, or both of its parts.

    bases: (M, 3) rows (X [m], Y [m], Θ [rad]); positions (N, 3) [m] and rotations
    (N, 3, 3) of the representative tool poses in the world frame; visited (N,) bool;
    alpha in [0, 1], the weight of poses in unvisited voxels; base_z [m], height of
    the base frame (RCM) in the world. Returns (M,) float64 S = S_visited + α · S_unvisited,
    or with ``parts=True`` (M, 2): [S_visited, S_unvisited], one pass for every α (the
    score is linear in α; see :func:`combine`). weights (N,) ≥ 0: each pose's weight in
    its part (default 1; WorkingPattern.weights). progress(fraction) is called between
    chunks; cancel() returning True raises :class:`Cancelled`. tilt (3, 3): the mount's R_tilt
    (None: upright). model: the arm and instrument (app.arm_model.ArmModel; None: Classic + 400006).
    dtype: np.float32 evaluates each pose in float32 (the numba kernel only; the numpy path is
    always float64), about twice as fast and within ~3e-5 of float64 on a score of hundreds (each
    base's sum is float64): for screens that re-score in float64 whatever they report
    (app.maps.score_map); everything reported is float64.
    """
    if np.dtype(dtype) not in (np.float64, np.float32):
        raise ValueError(f"dtype must be float64 or float32, got {np.dtype(dtype)}")
    bases = validate_bases(bases)
    positions, rotations = validate_poses(positions, rotations)
    visited, weights = _validate_visited(visited, weights, len(positions))
    w = _validate_scalars(alpha, base_z, min_shaft_distance, joint_weights)
    tilt = validate_tilt(tilt)
    model = validate_model(model)
    backend = _pick_backend(backend)
    M, N = len(bases), len(positions)
    out = np.zeros((M, 2))
    if N and M:
        # Visited poses first: the kernel sums them and the rest separately.
        order = np.argsort(~visited, kind="stable")
        positions, rotations, n_visited = positions[order], rotations[order], int(visited.sum())
        weights = np.ascontiguousarray(weights[order])
        if backend == "numba":
            step = max(1, min(_NUMBA_CHUNK_BASES, _NUMBA_CHUNK_EVALS // N))
            dt = np.dtype(dtype).type
            P_cols, R_cols = (a.astype(dt, copy=False) for a in _columns(positions, rotations))
            typed = tuple(np.ascontiguousarray(a, dtype=dt) for a in (tilt, weights, w, model.kernel))
        else:
            step = max(1, _NUMPY_CHUNK_EVALS // N)
            split = np.zeros((N, 2))
            split[:n_visited, 0], split[n_visited:, 1] = weights[:n_visited], weights[n_visited:]
        for start in range(0, M, step):
            if cancel is not None and cancel():
                raise Cancelled("scoring cancelled")
            chunk = bases[start : start + step]
            if backend == "numba":
                tilt_, weights_, w_, K = typed
                launch(_kernels.score_parts, np.ascontiguousarray(chunk, dtype=dt), dt(base_z), tilt_, P_cols, R_cols,
                       weights_, n_visited, dt(min_shaft_distance), w_, K, out[start : start + step])
            else:
                T = _world_to_base(chunk, positions, rotations, base_z, tilt)
                _, ok, jm, lm, am = _pose_terms_numpy(T, min_shaft_distance, w, model)
                out[start : start + step] = np.where(ok, jm + lm + am, 0.0).reshape(len(chunk), N) @ split
            if progress is not None:
                progress(min(1.0, (start + len(chunk)) / M))
    return out if parts else combine(out, alpha)


def combine(parts: np.ndarray, alpha: float) -> np.ndarray:
    """S = S_visited + α · S_unvisited from (…, 2) parts (score_bases(..., parts=True))."""
    parts = np.asarray(parts)
    return parts[..., 0] + float(alpha) * parts[..., 1]


def score_poses(
    base,
    positions,
    rotations,
    base_z: float,
    *,
    min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE,
    joint_weights=None,
    backend: str = "auto",
    tilt=None,
    model: ArmModel | None = None,
) -> PoseScores:
    """Per-pose score parts for a single base (X [m], Y [m], Θ [rad]) on a mount tilted by ``tilt``
    (3, 3) where given, for the arm's model (None: Classic + 400006)."""
    base = validate_bases(base)
    if len(base) != 1:
        raise ValueError(f"score_poses takes one base, got {len(base)}")
    return score_poses_each(base, positions, rotations, base_z, min_shaft_distance=min_shaft_distance,
                            joint_weights=joint_weights, backend=backend, tilt=tilt, model=model)[0]


def score_poses_each(bases, positions, rotations, base_z: float, *,
                     min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE, joint_weights=None,
                     backend: str = "auto", tilt=None, model: ArmModel | None = None) -> list[PoseScores]:
    """:func:`score_poses` from each of ``bases`` (k, 3), the poses checked once: the pair search
    replays a recording from thousands of candidate bases, where checking its poses at each cost
    three times the kinematics."""
    bases = validate_bases(bases)
    positions, rotations = validate_poses(positions, rotations)
    w = _validate_scalars(0.0, base_z, min_shaft_distance, joint_weights)
    tilt = validate_tilt(tilt)
    model = validate_model(model)
    N = len(positions)
    numba_ = _pick_backend(backend) == "numba"
    cols = _columns(positions, rotations) if numba_ else None
    out = []
    for base in bases:
        if numba_:
            q = np.zeros((N, 6))
            ok = np.zeros(N, dtype=bool)
            jm, lm, am = np.zeros(N), np.zeros(N), np.zeros(N)
            _kernels.pose_terms(base, float(base_z), tilt, *cols, float(min_shaft_distance), w, model.kernel,
                                q, ok, jm, lm, am)
        else:
            T = _world_to_base(base[None], positions, rotations, base_z, tilt)
            q, ok, jm, lm, am = _pose_terms_numpy(T, min_shaft_distance, w, model)
        zero = ~ok
        out.append(PoseScores(joint_margin=np.where(zero, 0.0, jm), lm=np.where(zero, 0.0, lm),
                              am=np.where(zero, 0.0, am), reachable=ok, q=q))
    return out


def reachability(base, positions, rotations, base_z: float, **kwargs) -> float:
    """Fraction of the poses reachable from one base."""
    parts = score_poses(base, positions, rotations, base_z, **kwargs)
    return float(parts.reachable.mean()) if len(parts.reachable) else 0.0
