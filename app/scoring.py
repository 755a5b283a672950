"""Exact base-pose scores (paper §III-B, DESIGN.md §4).

For a base pose (X, Y, Θ) the PSM base frame is ``T_world_base = Trans(X, Y, base_z) · Rz(Θ)``.
Every representative tool pose (given in the world frame) is solved with the closed-form
IK; a reachable pose scores ``joint_margin + lm + am`` (0 … 3), an unreachable one 0.
The final score sums pose scores with weight 1 for visited voxels and α for unvisited ones.

Two backends compute the same numbers: a fused numba kernel (default when numba imports)
and a pure-numpy path built on :mod:`app.kinematics` (``backend="numpy"``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app import kinematics as kin

try:  # numba is optional: the numpy path is always available and tested
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None

HAVE_NUMBA = numba is not None
ROTATION_TOLERANCE = 1e-6
# Evaluations per numpy chunk: about 3 kB of temporaries each, so ~150 MB per chunk.
_NUMPY_CHUNK_EVALS = 50_000
# Bases per numba chunk: only the (M,) output is allocated, chunks exist for progress/cancel.
_NUMBA_CHUNK_BASES = 16_384
# Module constants are frozen into the numba kernels at compile time.
_WRIST_LENGTH = kin.WRIST_LENGTH
_SHAFT_OFFSET = kin.SHAFT_OFFSET
# Contraction and reciprocal tricks only: no reassociation, no NaN/inf assumptions.
_FASTMATH = {"contract", "arcp", "nsz", "afn"}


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


class Cancelled(Exception):
    """Raised by a scoring or optimisation loop when its cancel callback returned True."""


# --------------------------------------------------------------------------- validation


def validate_poses(positions, rotations, name: str = "poses") -> tuple[np.ndarray, np.ndarray]:
    """Check representative poses; returns float64 arrays (N, 3), (N, 3, 3)."""
    positions = np.asarray(positions, dtype=np.float64)
    rotations = np.asarray(rotations, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"{name}: positions must have shape (N, 3), got {positions.shape}")
    n = positions.shape[0]
    if rotations.shape != (n, 3, 3):
        raise ValueError(f"{name}: rotations must have shape ({n}, 3, 3), got {rotations.shape}")
    bad = ~np.all(np.isfinite(positions), axis=1)
    if bad.any():
        raise ValueError(f"{name}: position {int(np.argmax(bad))} is not finite")
    bad = ~np.all(np.isfinite(rotations), axis=(1, 2))
    if bad.any():
        raise ValueError(f"{name}: rotation {int(np.argmax(bad))} is not finite")
    err = np.abs(rotations.transpose(0, 2, 1) @ rotations - np.eye(3)).max(axis=(1, 2), initial=0.0)
    if n and err.max() > ROTATION_TOLERANCE:
        i = int(np.argmax(err))
        raise ValueError(f"{name}: rotation {i} is not orthonormal (|RᵀR - I| = {err[i]:.2e})")
    if n:
        det = np.linalg.det(rotations)
        if det.min() < 0:
            raise ValueError(f"{name}: rotation {int(np.argmin(det))} is a reflection (det = -1)")
    return positions, rotations


def validate_bases(bases) -> np.ndarray:
    bases = np.asarray(bases, dtype=np.float64)
    if bases.ndim == 1 and bases.shape == (3,):
        bases = bases[None]
    if bases.ndim != 2 or bases.shape[1] != 3:
        raise ValueError(f"bases must have shape (M, 3) = (X [m], Y [m], Θ [rad]), got {bases.shape}")
    bad = ~np.all(np.isfinite(bases), axis=1)
    if bad.any():
        raise ValueError(f"bases: row {int(np.argmax(bad))} is not finite")
    return bases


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


# --------------------------------------------------------------------------- numpy backend


def _world_to_base(bases: np.ndarray, positions, rotations, base_z):
    """Tool poses in each base frame: (M*N, 4, 4), bases-major."""
    c, s = np.cos(bases[:, 2]), np.sin(bases[:, 2])
    R_base_world = np.zeros((len(bases), 3, 3))
    R_base_world[:, 0, 0], R_base_world[:, 0, 1] = c, s
    R_base_world[:, 1, 0], R_base_world[:, 1, 1] = -s, c
    R_base_world[:, 2, 2] = 1.0
    origin = np.column_stack([bases[:, :2], np.full(len(bases), base_z)])
    T = np.zeros((len(bases), len(positions), 4, 4))
    T[..., :3, 3] = np.einsum("mij,mnj->mni", R_base_world, positions[None] - origin[:, None])
    T[..., :3, :3] = np.einsum("mij,njk->mnik", R_base_world, rotations)
    T[..., 3, 3] = 1.0
    return T.reshape(-1, 4, 4)


def _inverse_condition(JJt: np.ndarray) -> np.ndarray:
    lam = np.linalg.eigvalsh(JJt)
    return np.sqrt(np.clip(lam[..., 0], 0.0, None) / lam[..., -1])


def _pose_terms_numpy(T_base_tool, min_shaft_distance, w):
    q, ok = kin.ik(T_base_tool, min_shaft_distance)
    J = kin.jacobian(q)
    jm = (1.0 - np.abs(q - kin.Q_MID) / kin.Q_HALF_RANGE) @ w
    Jv, Jw = J[:, :3], J[:, 3:]
    lm = _inverse_condition(Jv @ Jv.transpose(0, 2, 1))
    am = _inverse_condition(Jw @ Jw.transpose(0, 2, 1))
    return q, ok, jm, lm, am


# --------------------------------------------------------------------------- numba backend

if HAVE_NUMBA:

    @numba.njit(cache=True, inline="always", fastmath=_FASTMATH, error_model="numpy")
    def _complement_eigs(a00, a01, a02, a11, a12, a22, lam):
        """The two eigenvalues other than the isolated eigenvalue lam, (small, large).

        Deflates along lam's eigenvector and solves the 2×2 remainder with the
        sum-of-squares discriminant, which stays accurate when the two are close.
        """
        c00, c11, c22 = a00 - lam, a11 - lam, a22 - lam
        # Eigenvector of lam: the longest cross product of two rows of A - lam I.
        x0, x1, x2 = a01 * a12 - a02 * c11, a02 * a01 - c00 * a12, c00 * c11 - a01 * a01
        y0, y1, y2 = a01 * c22 - a02 * a12, a02 * a02 - c00 * c22, c00 * a12 - a01 * a02
        w0, w1, w2 = c11 * c22 - a12 * a12, a12 * a02 - a01 * c22, a01 * a12 - c11 * a02
        nx, ny, nw = x0 * x0 + x1 * x1 + x2 * x2, y0 * y0 + y1 * y1 + y2 * y2, w0 * w0 + w1 * w1 + w2 * w2
        if nx >= ny and nx >= nw:
            v0, v1, v2, nv = x0, x1, x2, nx
        elif ny >= nw:
            v0, v1, v2, nv = y0, y1, y2, ny
        else:
            v0, v1, v2, nv = w0, w1, w2, nw
        nv = np.sqrt(nv)
        v0, v1, v2 = v0 / nv, v1 / nv, v2 / nv
        # An orthonormal pair (u, t) spanning the complement of v.
        if abs(v0) < 0.9:
            u0, u1, u2 = 0.0, v2, -v1
        else:
            u0, u1, u2 = -v2, 0.0, v0
        nu = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        u0, u1, u2 = u0 / nu, u1 / nu, u2 / nu
        t0, t1, t2 = v1 * u2 - v2 * u1, v2 * u0 - v0 * u2, v0 * u1 - v1 * u0
        Au0, Au1, Au2 = a00 * u0 + a01 * u1 + a02 * u2, a01 * u0 + a11 * u1 + a12 * u2, a02 * u0 + a12 * u1 + a22 * u2
        At0, At1, At2 = a00 * t0 + a01 * t1 + a02 * t2, a01 * t0 + a11 * t1 + a12 * t2, a02 * t0 + a12 * t1 + a22 * t2
        e = u0 * Au0 + u1 * Au1 + u2 * Au2
        f = t0 * At0 + t1 * At1 + t2 * At2
        g = u0 * At0 + u1 * At1 + u2 * At2
        mid, rad = 0.5 * (e + f), np.sqrt(0.25 * (e - f) * (e - f) + g * g)
        return mid - rad, mid + rad

    @numba.njit(cache=True, inline="always", fastmath=_FASTMATH, error_model="numpy")
    def _inv_cond_sym3(a00, a01, a02, a11, a12, a22):
        """sqrt(λmin/λmax) of a symmetric PSD 3×3 matrix.

        Trigonometric eigenvalues; where two eigenvalues nearly coincide the
        trigonometric form loses digits for them, so those two come from a deflation.
        """
        m = (a00 + a11 + a22) / 3.0
        p1 = a01 * a01 + a02 * a02 + a12 * a12
        b00, b11, b22 = a00 - m, a11 - m, a22 - m
        p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
        if p2 <= 1e-300 * (m * m + 1e-300):
            return 1.0
        p = np.sqrt(p2 / 6.0)
        detb = (
            b00 * (b11 * b22 - a12 * a12)
            - a01 * (a01 * b22 - a12 * a02)
            + a02 * (a01 * a12 - b11 * a02)
        )
        rr = min(1.0, max(-1.0, detb / (2.0 * p * p * p)))
        phi = np.arccos(rr) / 3.0
        if rr > 0.9999:  # λmin ≈ λmid: λmax is isolated and exact
            lmax = m + 2.0 * p * np.cos(phi)
            lmin, _ = _complement_eigs(a00, a01, a02, a11, a12, a22, lmax)
        elif rr < -0.9999:  # λmax ≈ λmid: λmin is isolated and exact
            lmin = m + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
            _, lmax = _complement_eigs(a00, a01, a02, a11, a12, a22, lmin)
        else:
            lmax = m + 2.0 * p * np.cos(phi)
            lmin = m + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
        if lmin <= 0.0:
            return 0.0
        return np.sqrt(lmin / lmax)

    @numba.njit(cache=True, inline="always", fastmath=_FASTMATH, error_model="numpy")
    def _pose_terms_one(c, s, bx, by, bz, P, R, i, r_min, qmin, qmax, qmid, qhalf, w, q_out):
        """Score parts of pose i seen from one base; writes q_out (6,). Returns ok, jm, lm, am."""
        L = _WRIST_LENGTH
        dx, dy, dz = P[i, 0] - bx, P[i, 1] - by, P[i, 2] - bz
        px, py, pz = c * dx + s * dy, -s * dx + c * dy, dz
        # Rotation in the base frame: rows (c R0 + s R1, -s R0 + c R1, R2).
        r00, r01, r02 = c * R[i, 0, 0] + s * R[i, 1, 0], c * R[i, 0, 1] + s * R[i, 1, 1], c * R[i, 0, 2] + s * R[i, 1, 2]
        r10, r11, r12 = -s * R[i, 0, 0] + c * R[i, 1, 0], -s * R[i, 0, 1] + c * R[i, 1, 1], -s * R[i, 0, 2] + c * R[i, 1, 2]
        r20, r21, r22 = R[i, 2, 0], R[i, 2, 1], R[i, 2, 2]
        # Tool x axis = minus the wrist-yaw axis.
        xt0, xt1, xt2 = r00, r10, r20
        dot = px * xt0 + py * xt1 + pz * xt2
        jx, jy, jz = px - dot * xt0, py - dot * xt1, pz - dot * xt2
        nj = np.sqrt(jx * jx + jy * jy + jz * jz)
        if nj <= L:
            return False, 0.0, 0.0, 0.0
        x50, x51, x52 = jx / nj, jy / nj, jz / nj
        wx, wy, wz = px - L * x50, py - L * x51, pz - L * x52
        r = np.sqrt(wx * wx + wy * wy + wz * wz)
        if r < r_min or r <= 0.0:
            return False, 0.0, 0.0, 0.0
        z30, z31, z32 = wx / r, wy / r, wz / r
        h = np.sqrt(z30 * z30 + z32 * z32)
        if h <= 0.0:
            return False, 0.0, 0.0, 0.0
        q1 = np.arctan2(z30, -z32)
        q2 = -np.arctan2(z31, h)
        q3 = r + _SHAFT_OFFSET
        if q1 < qmin[0] or q1 > qmax[0] or q2 < qmin[1] or q2 > qmax[1] or q3 < qmin[2] or q3 > qmax[2]:
            return False, 0.0, 0.0, 0.0
        # z3 = (s1 c2, -s2, -c1 c2) gives the sines and cosines without trigonometry.
        c1, s1 = -z32 / h, z30 / h
        c2, s2 = h, -z31
        # Columns of R_03: a = (-s1 s2, -c2, c1 s2), b = (-c1, 0, -s1), z3.
        a0, a1, a2 = -s1 * s2, -c2, c1 * s2
        b0, b2 = -c1, -s1
        t00 = a0 * r00 + a1 * r10 + a2 * r20
        t10 = b0 * r00 + b2 * r20
        t20 = z30 * r00 + z31 * r10 + z32 * r20
        t21 = z30 * r01 + z31 * r11 + z32 * r21
        t22 = z30 * r02 + z31 * r12 + z32 * r22
        q4 = np.arctan2(-t10, -t00)
        hc5 = np.sqrt(t00 * t00 + t10 * t10)
        q5 = np.arctan2(t20, hc5)
        q6 = np.arctan2(-t21, t22)
        q_out[0], q_out[1], q_out[2], q_out[3], q_out[4], q_out[5] = q1, q2, q3, q4, q5, q6
        jm = 0.0
        for j in range(6):
            if q_out[j] < qmin[j] or q_out[j] > qmax[j]:
                return False, 0.0, 0.0, 0.0
            jm += w[j] * (1.0 - abs(q_out[j] - qmid[j]) / qhalf[j])
        # Jacobian columns in base coordinates. Axes: z1 = (0,-1,0), z2 = b, z3 (shaft),
        # z4 = z3, z5 = -s4 a + c4 b, z6 = -x_tool; joints 4, 5 sit at the wrist point.
        c4, s4 = -t00 / hc5, -t10 / hc5
        z50, z51, z52 = -s4 * a0 + c4 * b0, -s4 * a1, -s4 * a2 + c4 * b2
        z60, z61, z62 = -xt0, -xt1, -xt2
        e0, e1, e2 = L * x50, L * x51, L * x52  # tool point minus wrist point
        # Linear columns: z1 × p, z2 × p, z3, z3 × e, z5 × e (the wrist-yaw column is 0).
        v10, v11, v12 = -pz, 0.0, px
        v20, v21, v22 = -b2 * py, b2 * px - b0 * pz, b0 * py
        v40, v41, v42 = z31 * e2 - z32 * e1, z32 * e0 - z30 * e2, z30 * e1 - z31 * e0
        v50, v51, v52 = z51 * e2 - z52 * e1, z52 * e0 - z50 * e2, z50 * e1 - z51 * e0
        g00 = v10 * v10 + v20 * v20 + z30 * z30 + v40 * v40 + v50 * v50
        g01 = v10 * v11 + v20 * v21 + z30 * z31 + v40 * v41 + v50 * v51
        g02 = v10 * v12 + v20 * v22 + z30 * z32 + v40 * v42 + v50 * v52
        g11 = v11 * v11 + v21 * v21 + z31 * z31 + v41 * v41 + v51 * v51
        g12 = v11 * v12 + v21 * v22 + z31 * z32 + v41 * v42 + v51 * v52
        g22 = v12 * v12 + v22 * v22 + z32 * z32 + v42 * v42 + v52 * v52
        lm = _inv_cond_sym3(g00, g01, g02, g11, g12, g22)
        # Angular columns: z1, z2, 0, z3, z5, z6.
        h00 = b0 * b0 + z30 * z30 + z50 * z50 + z60 * z60
        h01 = z30 * z31 + z50 * z51 + z60 * z61
        h02 = b0 * b2 + z30 * z32 + z50 * z52 + z60 * z62
        h11 = 1.0 + z31 * z31 + z51 * z51 + z61 * z61
        h12 = z31 * z32 + z51 * z52 + z61 * z62
        h22 = b2 * b2 + z32 * z32 + z52 * z52 + z62 * z62
        am = _inv_cond_sym3(h00, h01, h02, h11, h12, h22)
        return True, jm, lm, am

    @numba.njit(cache=True, parallel=True, fastmath=_FASTMATH, error_model="numpy")
    def _score_many_numba(bases, base_z, P, R, weight, r_min, qmin, qmax, qmid, qhalf, w, out):
        for m in numba.prange(bases.shape[0]):
            c, s = np.cos(bases[m, 2]), np.sin(bases[m, 2])
            q = np.empty(6)
            total = 0.0
            for i in range(P.shape[0]):
                if weight[i] == 0.0:
                    continue
                ok, jm, lm, am = _pose_terms_one(
                    c, s, bases[m, 0], bases[m, 1], base_z, P, R, i, r_min, qmin, qmax, qmid, qhalf, w, q
                )
                if ok:
                    total += weight[i] * (jm + lm + am)
            out[m] = total

    @numba.njit(cache=True)
    def _pose_terms_numba(base, base_z, P, R, r_min, qmin, qmax, qmid, qhalf, w, q, ok, jm, lm, am):
        c, s = np.cos(base[2]), np.sin(base[2])
        for i in range(P.shape[0]):
            ok[i], jm[i], lm[i], am[i] = _pose_terms_one(
                c, s, base[0], base[1], base_z, P, R, i, r_min, qmin, qmax, qmid, qhalf, w, q[i]
            )


def _pick_backend(backend: str) -> str:
    if backend not in ("auto", "numba", "numpy"):
        raise ValueError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    if backend == "numba" and not HAVE_NUMBA:
        raise ValueError("backend='numba' requested but numba is not installed")
    if backend == "auto":
        return "numba" if HAVE_NUMBA else "numpy"
    return backend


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
    progress=None,
    cancel=None,
) -> np.ndarray:
    """Final score of each base pose.

    bases: (M, 3) rows (X [m], Y [m], Θ [rad]); positions (N, 3) [m] and rotations
    (N, 3, 3) of the representative tool poses in the world frame; visited (N,) bool;
    alpha in [0, 1], the weight of poses in unvisited voxels; base_z [m], height of
    the base frame (RCM) in the world. progress(fraction) is called between chunks;
    cancel() returning True raises :class:`Cancelled`. Returns (M,) float64.
    """
    bases = validate_bases(bases)
    positions, rotations = validate_poses(positions, rotations)
    visited = np.asarray(visited)
    if visited.shape != (len(positions),) or visited.dtype != bool:
        raise ValueError(f"visited must be a bool array of shape ({len(positions)},), got {visited.dtype} {visited.shape}")
    w = _validate_scalars(alpha, base_z, min_shaft_distance, joint_weights)
    weight = np.where(visited, 1.0, float(alpha))
    backend = _pick_backend(backend)
    M, N = len(bases), len(positions)
    out = np.zeros(M)
    if N == 0 or M == 0:
        return out
    if backend == "numba":
        step = _NUMBA_CHUNK_BASES
    else:
        step = max(1, _NUMPY_CHUNK_EVALS // N)
    for start in range(0, M, step):
        if cancel is not None and cancel():
            raise Cancelled("scoring cancelled")
        chunk = bases[start : start + step]
        if backend == "numba":
            _score_many_numba(
                chunk, float(base_z), positions, rotations, weight, float(min_shaft_distance),
                kin.Q_MIN, kin.Q_MAX, kin.Q_MID, kin.Q_HALF_RANGE, w, out[start : start + step],
            )
        else:
            T = _world_to_base(chunk, positions, rotations, base_z)
            _, ok, jm, lm, am = _pose_terms_numpy(T, min_shaft_distance, w)
            per_pose = np.where(ok, jm + lm + am, 0.0).reshape(len(chunk), N)
            out[start : start + step] = per_pose @ weight
        if progress is not None:
            progress(min(1.0, (start + len(chunk)) / M))
    return out


def score_poses(
    base,
    positions,
    rotations,
    base_z: float,
    *,
    min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE,
    joint_weights=None,
    backend: str = "auto",
) -> PoseScores:
    """Per-pose score parts for a single base (X [m], Y [m], Θ [rad])."""
    base = validate_bases(base)
    if len(base) != 1:
        raise ValueError(f"score_poses takes one base, got {len(base)}")
    positions, rotations = validate_poses(positions, rotations)
    w = _validate_scalars(0.0, base_z, min_shaft_distance, joint_weights)
    N = len(positions)
    if _pick_backend(backend) == "numba":
        q = np.zeros((N, 6))
        ok = np.zeros(N, dtype=bool)
        jm, lm, am = np.zeros(N), np.zeros(N), np.zeros(N)
        _pose_terms_numba(
            base[0], float(base_z), positions, rotations, float(min_shaft_distance),
            kin.Q_MIN, kin.Q_MAX, kin.Q_MID, kin.Q_HALF_RANGE, w, q, ok, jm, lm, am,
        )
    else:
        T = _world_to_base(base, positions, rotations, base_z)
        q, ok, jm, lm, am = _pose_terms_numpy(T, min_shaft_distance, w)
    zero = ~ok
    return PoseScores(
        joint_margin=np.where(zero, 0.0, jm),
        lm=np.where(zero, 0.0, lm),
        am=np.where(zero, 0.0, am),
        reachable=ok,
        q=q,
    )


def reachability(base, positions, rotations, base_z: float, **kwargs) -> float:
    """Fraction of the poses reachable from one base."""
    parts = score_poses(base, positions, rotations, base_z, **kwargs)
    return float(parts.reachable.mean()) if len(parts.reachable) else 0.0
