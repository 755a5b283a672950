"""Compiled kernels (numba): the scoring kernel, used by :mod:`app.scoring` when numba
imports, and the arm-pair clearance kernel of :mod:`app.clearance`.

The per-pose evaluation (closed-form IK, Jacobian columns, joint margin, inverse
condition numbers) is written branch-free on scalars, with its own atan2 and cosine
polynomials instead of libm calls, so LLVM vectorises the loop over poses (AVX2/AVX-512
lanes process several poses at once). Results agree with the numpy backend to about
1e-13; ``tests/test_scoring.py`` checks it.
"""

from __future__ import annotations

import numba
import numpy as np

from app import kinematics as kin

# Frozen into the kernels at compile time.
_L = float(kin.WRIST_LENGTH)
_SHAFT = float(kin.SHAFT_OFFSET)
_QMIN = tuple(float(v) for v in kin.Q_MIN)
_QMAX = tuple(float(v) for v in kin.Q_MAX)
_QMID = tuple(float(v) for v in kin.Q_MID)
_QHALF = tuple(float(v) for v in kin.Q_HALF_RANGE)
_FM = {"contract", "arcp", "nsz", "reassoc"}  # no NaN/inf assumptions: masks rely on them
_OPTS = dict(cache=True, fastmath=_FM, error_model="numpy")
_PI = np.pi
_HALF_PI = np.pi / 2
_SQRT3_2 = np.sqrt(3.0) / 2


@numba.njit(inline="always", **_OPTS)
def _atan01(t):
    """atan(t) for t in [0, 1] (Cephes rational form, |error| < 5e-16)."""
    mid = t > 0.66
    x = (t - 1.0) / (t + 1.0) if mid else t
    y0 = 0.7853981633974483 if mid else 0.0
    more = 3.061616997868383e-17 if mid else 0.0
    z = x * x
    p = (((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z - 7.500855792314704667340e1) * z
         - 1.228866684490136173410e2) * z - 6.485021904942025371773e1
    q = ((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z + 4.328810604912902668951e2) * z
         + 4.853903996359136964868e2) * z + 1.945506571482613964425e2
    return y0 + (x * z * p / q + more) + x


@numba.njit(inline="always", **_OPTS)
def _atan2(y, x):
    ax, ay = abs(x), abs(y)
    hi = max(ax, ay)
    a = _atan01(min(ax, ay) / hi if hi > 0.0 else 0.0)
    a = _HALF_PI - a if ay > ax else a
    a = _PI - a if x < 0.0 else a
    return -a if y < 0.0 else a


@numba.njit(inline="always", **_OPTS)
def _cos_sin(phi):
    """cos and sin of phi in [0, π/3] by Taylor series (error < 1e-19)."""
    z = phi * phi
    c = 1.0 + z * (-1 / 2 + z * (1 / 24 + z * (-1 / 720 + z * (1 / 40320 + z * (-1 / 3628800 + z * (
        1 / 479001600 + z * (-1 / 87178291200 + z * (1 / 20922789888000 + z * (-1 / 6402373705728000)))))))))
    s = phi * (1.0 + z * (-1 / 6 + z * (1 / 120 + z * (-1 / 5040 + z * (1 / 362880 + z * (-1 / 39916800 + z * (
        1 / 6227020800 + z * (-1 / 1307674368000 + z * (1 / 355687428096000 + z * (-1 / 121645100408832000))))))))))
    return c, s


@numba.njit(inline="always", **_OPTS)
def _inv_cond(a00, a01, a02, a11, a12, a22):
    """sqrt(λmin/λmax) of a symmetric PSD 3×3 matrix.

    The trigonometric formula gives the one eigenvalue that is well separated (the
    largest when the spectrum leans low, else the smallest); the other two come from the
    2×2 matrix on the complement of its eigenvector, whose sum-of-squares discriminant
    stays accurate when they nearly coincide.
    """
    m = (a00 + a11 + a22) * (1.0 / 3.0)
    b00, b11, b22 = a00 - m, a11 - m, a22 - m
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)
    p = np.sqrt(p2 * (1.0 / 6.0))
    p = p if p > 1e-300 else 1e-300
    detb = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
    rr = detb / (2.0 * p * p * p)
    rr = min(1.0, max(-1.0, rr))
    phi = _atan2(np.sqrt(max(0.0, (1.0 - rr) * (1.0 + rr))), rr) * (1.0 / 3.0)
    c, s = _cos_sin(phi)
    high = rr >= 0.0  # the largest eigenvalue is the isolated one
    lam = m + 2.0 * p * c if high else m - p * (c + 2.0 * _SQRT3_2 * s)
    # Eigenvector of lam: the longest cross product of two rows of A - lam I.
    c00, c11, c22 = a00 - lam, a11 - lam, a22 - lam
    x0, x1, x2 = a01 * a12 - a02 * c11, a02 * a01 - c00 * a12, c00 * c11 - a01 * a01
    y0, y1, y2 = a01 * c22 - a02 * a12, a02 * a02 - c00 * c22, c00 * a12 - a01 * a02
    w0, w1, w2 = c11 * c22 - a12 * a12, a12 * a02 - a01 * c22, a01 * a12 - c11 * a02
    nx, ny, nw = x0 * x0 + x1 * x1 + x2 * x2, y0 * y0 + y1 * y1 + y2 * y2, w0 * w0 + w1 * w1 + w2 * w2
    use_x = (nx >= ny) & (nx >= nw)
    use_y = (not use_x) & (ny >= nw)
    v0 = x0 if use_x else (y0 if use_y else w0)
    v1 = x1 if use_x else (y1 if use_y else w1)
    v2 = x2 if use_x else (y2 if use_y else w2)
    nv = nx if use_x else (ny if use_y else nw)
    inv = 1.0 / np.sqrt(nv) if nv > 0.0 else 0.0
    v0, v1, v2 = v0 * inv, v1 * inv, v2 * inv
    first = abs(v0) < 0.9
    u0, u1, u2 = (0.0, v2, -v1) if first else (-v2, 0.0, v0)
    inv = 1.0 / np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 * inv, u1 * inv, u2 * inv
    t0, t1, t2 = v1 * u2 - v2 * u1, v2 * u0 - v0 * u2, v0 * u1 - v1 * u0
    Au0, Au1, Au2 = a00 * u0 + a01 * u1 + a02 * u2, a01 * u0 + a11 * u1 + a12 * u2, a02 * u0 + a12 * u1 + a22 * u2
    At0, At1, At2 = a00 * t0 + a01 * t1 + a02 * t2, a01 * t0 + a11 * t1 + a12 * t2, a02 * t0 + a12 * t1 + a22 * t2
    e = u0 * Au0 + u1 * Au1 + u2 * Au2
    f = t0 * At0 + t1 * At1 + t2 * At2
    g = u0 * At0 + u1 * At1 + u2 * At2
    mid, rad = 0.5 * (e + f), np.sqrt(0.25 * (e - f) * (e - f) + g * g)
    lmin = mid - rad if high else lam
    lmax = lam if high else mid + rad
    degenerate = (nv <= 0.0) | (p2 <= 1e-30 * (m * m))  # (nearly) a multiple of I
    ratio = lmin / lmax if lmax > 0.0 else 0.0
    ratio = 1.0 if degenerate else min(1.0, max(0.0, ratio))
    return np.sqrt(ratio)


@numba.njit(inline="always", **_OPTS)
def _evaluate(c, s, bx, by, bz, P, R, i, r_min, w):
    """Pose i (column i of P, R) seen from one base. Returns ok, jm, lm, am, q1…q6."""
    dx, dy, dz = P[0, i] - bx, P[1, i] - by, P[2, i] - bz
    px, py, pz = c * dx + s * dy, -s * dx + c * dy, dz
    r00, r01, r02 = c * R[0, i] + s * R[3, i], c * R[1, i] + s * R[4, i], c * R[2, i] + s * R[5, i]
    r10, r11, r12 = -s * R[0, i] + c * R[3, i], -s * R[1, i] + c * R[4, i], -s * R[2, i] + c * R[5, i]
    r20, r21, r22 = R[6, i], R[7, i], R[8, i]
    # The wrist-pitch point: the tool point minus L along the projection of the tool
    # point onto the plane normal to the tool x axis (the wrist-yaw axis).
    dot = px * r00 + py * r10 + pz * r20
    jx, jy, jz = px - dot * r00, py - dot * r10, pz - dot * r20
    nj = np.sqrt(jx * jx + jy * jy + jz * jz)
    ok = nj > _L
    inv = 1.0 / nj if ok else 0.0
    x50, x51, x52 = jx * inv, jy * inv, jz * inv
    wx, wy, wz = px - _L * x50, py - _L * x51, pz - _L * x52
    r = np.sqrt(wx * wx + wy * wy + wz * wz)
    ok = ok & (r >= r_min) & (r > 0.0)
    inv = 1.0 / r if r > 0.0 else 0.0
    z30, z31, z32 = wx * inv, wy * inv, wz * inv
    h = np.sqrt(z30 * z30 + z32 * z32)
    ok = ok & (h > 0.0)
    q1 = _atan2(z30, -z32)
    q2 = -_atan2(z31, h)
    q3 = r + _SHAFT
    inv = 1.0 / h if h > 0.0 else 0.0
    c1, s1, c2, s2 = -z32 * inv, z30 * inv, h, -z31  # z3 = (s1 c2, -s2, -c1 c2)
    a0, a1, a2 = -s1 * s2, -c2, c1 * s2  # first column of R_03; the second is (-c1, 0, -s1)
    b0, b2 = -c1, -s1
    t00 = a0 * r00 + a1 * r10 + a2 * r20
    t10 = b0 * r00 + b2 * r20
    t20 = z30 * r00 + z31 * r10 + z32 * r20
    t21 = z30 * r01 + z31 * r11 + z32 * r21
    t22 = z30 * r02 + z31 * r12 + z32 * r22
    q4 = _atan2(-t10, -t00)
    hc5 = np.sqrt(t00 * t00 + t10 * t10)
    q5 = _atan2(t20, hc5)
    q6 = _atan2(-t21, t22)
    ok = (ok & (_QMIN[0] <= q1) & (q1 <= _QMAX[0]) & (_QMIN[1] <= q2) & (q2 <= _QMAX[1])
          & (_QMIN[2] <= q3) & (q3 <= _QMAX[2]) & (_QMIN[3] <= q4) & (q4 <= _QMAX[3])
          & (_QMIN[4] <= q5) & (q5 <= _QMAX[4]) & (_QMIN[5] <= q6) & (q6 <= _QMAX[5]))
    jm = (w[0] * (1.0 - abs(q1 - _QMID[0]) / _QHALF[0]) + w[1] * (1.0 - abs(q2 - _QMID[1]) / _QHALF[1])
          + w[2] * (1.0 - abs(q3 - _QMID[2]) / _QHALF[2]) + w[3] * (1.0 - abs(q4 - _QMID[3]) / _QHALF[3])
          + w[4] * (1.0 - abs(q5 - _QMID[4]) / _QHALF[4]) + w[5] * (1.0 - abs(q6 - _QMID[5]) / _QHALF[5]))
    # Jacobian columns in base coordinates. Axes: z1 = (0, -1, 0), z2 = (b0, 0, b2),
    # z3 = z4 (shaft), z5 = -s4 a + c4 b, z6 = -x_tool; joints 4 and 5 sit at the wrist point.
    inv = 1.0 / hc5 if hc5 > 0.0 else 0.0
    c4, s4 = -t00 * inv, -t10 * inv
    z50, z51, z52 = -s4 * a0 + c4 * b0, -s4 * a1, -s4 * a2 + c4 * b2
    z60, z61, z62 = -r00, -r10, -r20
    e0, e1, e2 = _L * x50, _L * x51, _L * x52  # tool point minus wrist point
    # Linear columns: z1 × p, z2 × p, z3, z3 × e, z5 × e; the wrist-yaw column is 0.
    v10, v12 = -pz, px
    v20, v21, v22 = -b2 * py, b2 * px - b0 * pz, b0 * py
    v40, v41, v42 = z31 * e2 - z32 * e1, z32 * e0 - z30 * e2, z30 * e1 - z31 * e0
    v50, v51, v52 = z51 * e2 - z52 * e1, z52 * e0 - z50 * e2, z50 * e1 - z51 * e0
    lm = _inv_cond(
        v10 * v10 + v20 * v20 + z30 * z30 + v40 * v40 + v50 * v50,
        v20 * v21 + z30 * z31 + v40 * v41 + v50 * v51,
        v10 * v12 + v20 * v22 + z30 * z32 + v40 * v42 + v50 * v52,
        v21 * v21 + z31 * z31 + v41 * v41 + v51 * v51,
        v21 * v22 + z31 * z32 + v41 * v42 + v51 * v52,
        v12 * v12 + v22 * v22 + z32 * z32 + v42 * v42 + v52 * v52,
    )
    # Angular columns: z1, z2, 0, z3, z5, z6.
    am = _inv_cond(
        b0 * b0 + z30 * z30 + z50 * z50 + z60 * z60,
        z30 * z31 + z50 * z51 + z60 * z61,
        b0 * b2 + z30 * z32 + z50 * z52 + z60 * z62,
        1.0 + z31 * z31 + z51 * z51 + z61 * z61,
        z31 * z32 + z51 * z52 + z61 * z62,
        b2 * b2 + z32 * z32 + z52 * z52 + z62 * z62,
    )
    return ok, jm, lm, am, q1, q2, q3, q4, q5, q6


@numba.njit(parallel=True, **_OPTS)
def score_parts(bases, base_z, P, R, n_first, r_min, w, out):
    """out[m, 0] = Σ score of poses 0 … n_first − 1 from base m, out[m, 1] = that of the rest
    (0 for an unreachable pose). The caller puts the visited poses first, so one pass gives
    both parts of S(α) = S_visited + α · S_unvisited and no α ever needs a rescoring.

    P (3, N) and R (9, N) (row-major rotation entries) hold the poses in the world frame,
    one pose per column so that the vectorised loops read contiguous lanes.
    """
    for m in numba.prange(bases.shape[0]):
        c, s = np.cos(bases[m, 2]), np.sin(bases[m, 2])
        bx, by = bases[m, 0], bases[m, 1]
        first = 0.0
        for i in range(n_first):
            ok, jm, lm, am, _, _, _, _, _, _ = _evaluate(c, s, bx, by, base_z, P, R, i, r_min, w)
            first += (jm + lm + am) if ok else 0.0
        rest = 0.0
        for i in range(n_first, P.shape[1]):
            ok, jm, lm, am, _, _, _, _, _, _ = _evaluate(c, s, bx, by, base_z, P, R, i, r_min, w)
            rest += (jm + lm + am) if ok else 0.0
        out[m, 0] = first
        out[m, 1] = rest


@numba.njit(**_OPTS)
def pose_terms(base, base_z, P, R, r_min, w, q, ok, jm, lm, am):
    """Per-pose parts for one base, written into q (N, 6), ok, jm, lm, am (N,)."""
    c, s = np.cos(base[2]), np.sin(base[2])
    for i in range(P.shape[1]):
        res = _evaluate(c, s, base[0], base[1], base_z, P, R, i, r_min, w)
        ok[i], jm[i], lm[i], am[i] = res[0], res[1], res[2], res[3]
        q[i, 0], q[i, 1], q[i, 2], q[i, 3], q[i, 4], q[i, 5] = res[4], res[5], res[6], res[7], res[8], res[9]


# --------------------------------------------------------------------------- clearance


@numba.njit(inline="always", **_OPTS)
def _segment_distance(p, q, u, v):
    """Distance between segments p–q and u–v (3-vectors), as clearance.segment_distance."""
    d1x, d1y, d1z = q[0] - p[0], q[1] - p[1], q[2] - p[2]
    d2x, d2y, d2z = v[0] - u[0], v[1] - u[1], v[2] - u[2]
    rx, ry, rz = p[0] - u[0], p[1] - u[1], p[2] - u[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    eps = 1e-18
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps * max(a * e, eps) else 0.0
    t = (b * s + f) / e if e > eps else 0.0
    if t < 0.0:
        t = 0.0
        s = min(max(-c / a, 0.0), 1.0) if a > eps else 0.0
    elif t > 1.0:
        t = 1.0
        s = min(max((b - c) / a, 0.0), 1.0) if a > eps else 0.0
    if a <= eps:
        s = 0.0
    elif e <= eps:
        s = min(max(-c / a, 0.0), 1.0)
    dx = rx + s * d1x - t * d2x
    dy = ry + s * d1y - t * d2y
    dz = rz + s * d1z - t * d2z
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(parallel=True, **_OPTS)
def pair_clearance(L, R, r_left, r_right, pairs, stop_below, out):
    """out[p] = min over samples and capsule pairs of (segment distance − radii) between
    left candidate pairs[p, 0] and right candidate pairs[p, 1].

    L (K1, T, C, 7) and R (K2, T, D, 7): per candidate, sample and capsule the segment ends
    (a, b) and a keep flag (0: nothing of the capsule is measured at that sample). A pair
    stops at the first value below ``stop_below`` (it is infeasible; out is then some value
    below it). Capsule pairs whose bounding spheres cannot beat the pair's minimum so far
    are skipped.
    """
    T, C, D = L.shape[1], L.shape[2], R.shape[2]
    for k in numba.prange(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        best = np.inf
        for t in range(T):
            for c in range(C):
                sl = L[i, t, c]
                if sl[6] == 0.0:
                    continue
                cx, cy, cz = 0.5 * (sl[0] + sl[3]), 0.5 * (sl[1] + sl[4]), 0.5 * (sl[2] + sl[5])
                hl = 0.5 * np.sqrt((sl[3] - sl[0]) ** 2 + (sl[4] - sl[1]) ** 2 + (sl[5] - sl[2]) ** 2) + r_left[c]
                for d in range(D):
                    sr = R[j, t, d]
                    if sr[6] == 0.0:
                        continue
                    ex, ey, ez = 0.5 * (sr[0] + sr[3]) - cx, 0.5 * (sr[1] + sr[4]) - cy, 0.5 * (sr[2] + sr[5]) - cz
                    hr = 0.5 * np.sqrt((sr[3] - sr[0]) ** 2 + (sr[4] - sr[1]) ** 2 + (sr[5] - sr[2]) ** 2) + r_right[d]
                    if np.sqrt(ex * ex + ey * ey + ez * ez) - hl - hr >= best:
                        continue
                    dist = _segment_distance(sl[0:3], sl[3:6], sr[0:3], sr[3:6]) - r_left[c] - r_right[d]
                    if dist < best:
                        best = dist
            if best < stop_below:
                break
        out[k] = best


@numba.njit(parallel=True, **_OPTS)
def sample_clearance(L, R, r_left, r_right, out, arg):
    """Per sample t: out[t] = min over capsule pairs of (segment distance − radii) between
    L[t] (C, 7) and R[t] (D, 7) (layout as pair_clearance), arg[t] = c · D + d of that pair
    (−1, out = inf, where nothing is measured)."""
    T, C, D = L.shape[0], L.shape[1], R.shape[1]
    for t in numba.prange(T):
        best = np.inf
        where = -1
        for c in range(C):
            sl = L[t, c]
            if sl[6] == 0.0:
                continue
            for d in range(D):
                sr = R[t, d]
                if sr[6] == 0.0:
                    continue
                dist = _segment_distance(sl[0:3], sl[3:6], sr[0:3], sr[3:6]) - r_left[c] - r_right[d]
                if dist < best:
                    best = dist
                    where = c * D + d
        out[t] = best
        arg[t] = where
