"""The compiled scoring kernels (numba), used by :mod:`app.scoring` when numba imports (the
arm-pair clearance kernels are :mod:`app._clearance_kernels`: numba caches per source file, so
a change to one set leaves the other's cache valid).

The per-pose evaluation (closed-form IK, Jacobian columns, joint margin, inverse
condition numbers) is written branch-free on scalars, with its own atan2 and eigenvalue
polynomials instead of libm calls, in four stages over blocks of poses, so LLVM vectorises
each stage's loop (AVX2/AVX-512 lanes process several poses at once) and compiles every
helper once: a cold compile takes seconds (``bench/bench_coldstart.py``). Results agree
with the numpy backend to about 1e-13; ``tests/test_scoring.py`` checks it.
:func:`warm_up_bases` and :func:`warm_up_poses` compile them ahead of use (``scoring.compile_in_background``).
"""

from __future__ import annotations

import os

import numba
import numpy as np
from llvmlite import binding as _llvm
from numba.core import types
from numba.extending import overload

from app import arm_model


def _prefer_512_bit_lanes() -> None:
    """LLVM tunes recent Intel CPUs to prefer 256-bit vectors, for code that mixes vector and
    scalar work; these kernels are all vector arithmetic and run faster with 512-bit lanes.
    Only where AVX-512 is present and the user has not chosen the features (NUMBA_CPU_FEATURES).
    Set before the first kernel is defined: numba fixes its target when it first compiles."""
    if os.environ.get("NUMBA_CPU_FEATURES") or numba.config.CPU_FEATURES is not None:
        return
    _llvm.initialize_native_target()
    features = _llvm.get_host_cpu_features().flatten()
    if "+avx512f" in features.split(","):
        numba.config.CPU_FEATURES = features + ",-prefer-256-bit"


_prefer_512_bit_lanes()

# The arm's model is an argument (K: ArmModel.kernel, [wrist length, shaft offset, q_min (6),
# q_max (6), q_mid (6), half range (6)]), never a global: numba freezes globals into its cache,
# which would then go stale when the model changes, and one compile serves every model.
_FM = {"contract", "arcp", "nsz", "reassoc"}  # no NaN/inf assumptions: masks rely on them
# nogil: a kernel runs without the GIL, so that the other arm's thread (app.side_by_side) and the
# dashboard's UI go on in Python meanwhile.
_OPTS = dict(cache=True, fastmath=_FM, error_model="numpy", nogil=True)
_PI = np.pi
_HALF_PI = np.pi / 2


# One source serves float64 (every score reported) and float32 (the screens, app.scoring's
# ``dtype``): numba specialises each kernel on its arrays' dtype, and a float literal, a
# float64 to numba, would widen float32 arithmetic; literals are written _lit(value, x), value
# in x's type (a constant after inlining). Where the two types need other bounds, _bounds says.
def _lit(value, like):
    return value


@overload(_lit, inline="always")
def _lit_typed(value, like):
    as_like = like

    def impl(value, like):
        return as_like(value)

    return impl


def _bounds(like):
    return 1e-30, 1e30, 1e-150


@overload(_bounds, inline="always")
def _bounds_typed(like):
    """(atan2's smallest unscaled argument, its scale below that, the inverse condition number's
    smallest p): D⁵ ~ |arg|¹⁰ and p³ must stay normal in the type (float32: from 1e-38)."""
    small, scale, p_min = (1e-4, 1e4, 1e-12) if like == types.float32 else (1e-30, 1e30, 1e-150)
    as_like = like

    def impl(like):
        return as_like(small), as_like(scale), as_like(p_min)

    return impl


@numba.njit(inline="always", **_OPTS)
def _atan2(y, x):
    """atan2(y, x) with one division (Cephes' rational atan on [0, 1], |error| < 1e-15).

    The reduced argument t = n/d (n/d = min/max, or (min − max)/(min + max) above tan(33.4°))
    is never formed: with N = n², D = d², atan t = t + t·z·P(z)/Q(z) (z = t²) is
    n·(Q̃ + N·P̃) / (d·Q̃), where P̃ = D⁴P(N/D) and Q̃ = D⁵Q(N/D) are homogeneous in N, D.
    Arguments up to 1e30 in magnitude and down to 1e-60 (scaled up first) keep D⁵ in range
    (float32: down to 1e-8, _bounds); the kernels pass components of unit vectors.
    """
    ax, ay = abs(x), abs(y)
    hi, lo = max(ax, ay), min(ax, ay)
    small, big, _ = _bounds(x)
    scale = big if hi < small else _lit(1.0, x)
    hi, lo = hi * scale, lo * scale
    mid = lo > _lit(0.66, x) * hi
    n = lo - hi if mid else lo
    d = lo + hi if mid else hi
    N, D = n * n, d * d
    D2 = D * D
    D3 = D2 * D
    D4 = D2 * D2
    P = ((((-_lit(8.750608600031904122785e-1, x) * N - _lit(1.615753718733365076637e1, x) * D) * N
            - _lit(7.500855792314704667340e1, x) * D2) * N
          - _lit(1.228866684490136173410e2, x) * D3) * N - _lit(6.485021904942025371773e1, x) * D4)
    Q = (((((N + _lit(2.485846490142306297962e1, x) * D) * N + _lit(1.650270098316988542046e2, x) * D2) * N
           + _lit(4.328810604912902668951e2, x) * D3) * N + _lit(4.853903996359136964868e2, x) * D4) * N
         + _lit(1.945506571482613964425e2, x) * D4 * D)
    den = d * Q
    zero = _lit(0.0, x)
    t = n * (Q + N * P) / den if den > 0.0 else zero
    a = (_lit(0.7853981633974483, x) if mid else zero) + (t + (_lit(3.061616997868383e-17, x) if mid else zero))
    a = _lit(_HALF_PI, x) - a if ay > ax else a
    a = _lit(_PI, x) - a if x < 0.0 else a
    return -a if y < 0.0 else a


# cos(acos(x) / 3) on [0, 1] as a polynomial in u = 2x − 1 (Chebyshev interpolation of
# degree 18, |error| ≤ 1.2e-16): the trigonometric eigenvalue without atan2, cos or sin.
_COS_THIRD = np.array([
    0.9396926207859084, 0.06582180727244992, -0.00643141398766414, 0.0011066549558275303,
    -0.00023364527941077302, 5.4914418801357915e-05, -1.3791278346508278e-05, 3.6232882101634036e-06,
    -9.83537028433641e-07, 2.7368261594825763e-07, -7.764866727359298e-08, 2.236175871754495e-08,
    -6.52777227104142e-09, 1.9510098713100844e-09, -5.812979784190751e-10, 1.519045707836425e-10,
    -4.576602098929384e-11, 2.520259132434053e-11, -7.735658098734745e-12,
])
@numba.njit(inline="always", **_OPTS)
def _inv_cond(a00, a01, a02, a11, a12, a22):
    """sqrt(λmin/λmax) of a symmetric PSD 3×3 matrix A (upper triangle), with two divisions.

    The trigonometric formula gives the one eigenvalue λ that is well separated: with
    B = A − mI, p² = |B|²/6 and r = det(B)/(2p³), λ = m ± 2p cos(acos|r| / 3) (the largest
    when r ≥ 0, else the smallest), accurate even where the other two nearly coincide. Those
    two come from the 2×2 matrix [[e, g], [g, f]] of A on the plane normal to λ's eigenvector
    v, through the sum-of-squares discriminant ((e − f)/2)² + g², which stays accurate when
    they coincide. v and the plane's basis u, t = v × u are left unnormalised: e, f and g² are
    carried multiplied by D = |u|² |v|², which cancels in the ratio.
    """
    one, two = _lit(1.0, a00), _lit(2.0, a00)
    m = (a00 + a11 + a22) * _lit(1.0 / 3.0, a00)
    b00, b11, b22 = a00 - m, a11 - m, a22 - m
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + two * (a01 * a01 + a02 * a02 + a12 * a12)
    q = p2 * _lit(1.0 / 6.0, a00)
    p = np.sqrt(q)
    detb = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
    r = detb / (two * p * q) if p > _bounds(a00)[2] else _lit(0.0, a00)
    u_ = two * min(one, abs(r)) - one
    c = _lit(_COS_THIRD[18], a00)
    for j in range(17, -1, -1):
        c = c * u_ + _lit(_COS_THIRD[j], a00)
    high = r >= 0.0  # the largest eigenvalue is the isolated one
    lam = m + two * p * c if high else m - two * p * c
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
    first = v0 * v0 < _lit(0.81, a00) * nv
    zero = _lit(0.0, a00)
    u0, u1, u2 = (zero, v2, -v1) if first else (-v2, zero, v0)
    t0, t1, t2 = v1 * u2 - v2 * u1, v2 * u0 - v0 * u2, v0 * u1 - v1 * u0
    Au0, Au1, Au2 = a00 * u0 + a01 * u1 + a02 * u2, a01 * u0 + a11 * u1 + a12 * u2, a02 * u0 + a12 * u1 + a22 * u2
    At0, At1, At2 = a00 * t0 + a01 * t1 + a02 * t2, a01 * t0 + a11 * t1 + a12 * t2, a02 * t0 + a12 * t1 + a22 * t2
    e = (u0 * Au0 + u1 * Au1 + u2 * Au2) * nv
    f = t0 * At0 + t1 * At1 + t2 * At2
    g = u0 * At0 + u1 * At1 + u2 * At2
    D = (u0 * u0 + u1 * u1 + u2 * u2) * nv
    mid, rad = _lit(0.5, a00) * (e + f), np.sqrt(_lit(0.25, a00) * (e - f) * (e - f) + g * g * nv)
    num = mid - rad if high else lam * D
    den = lam * D if high else mid + rad
    degenerate = (nv <= 0.0) | (p2 <= _lit(1e-30, a00) * (m * m))  # (nearly) a multiple of I
    ratio = num / den if den > 0.0 else zero
    ratio = one if degenerate else min(one, max(zero, ratio))
    return np.sqrt(ratio)


# Poses are evaluated in blocks, stage by stage: each stage is one short loop over the block
# that LLVM vectorises on its own, and each helper is inlined at a single call site. One fused
# loop (every helper inlined at every use) vectorised as well but took over a minute to compile.
# A block's intermediate values are rows of one flat scratch array, at offsets that are
# compile-time multiples of the block length: LLVM then proves the rows never overlap, where
# separate output arrays (which might alias) kept it from vectorising.
# A short last block is computed on its n lanes only (up to a fifth of the work at 300 poses);
# its loops index k = row · _B + i with i from range(n), since range(row · _B, row · _B + n)
# kept LLVM from vectorising them.
_B = 128  # poses per block: the scratch (38 rows) stays within L1/L2
_OK, _Q3 = 0, 1  # reachability before the joint limits (1.0/0.0), insertion [m]
_Y, _X = 2, 7  # atan2 arguments (5 rows each) of q1, −q2, q4, q5, q6
# 12 rows: entry e (a00, a01, a02, a11, a12, a22) of J_v J_vᵀ in row _G + 2e, of J_ω J_ωᵀ in
# row _G + 2e + 1, so that one loop over 2 · _B lanes handles both matrices
_G = 12
_ANG = 24  # 5 rows: atan2 results
_MAN = 29  # 2 rows: lm, am
_Q = 31  # 6 rows: q1 … q6
_JM = 37  # joint margin
_ROWS = 38
_GROUP = 16  # bases per parallel iteration of score_parts


@numba.njit(inline="always", **_OPTS)
def _base_rotation(theta, T):
    """R_base_world = R_tiltᵀ · Rz(−Θ) as 9 scalars (row-major); T (9,) is R_tilt row-major."""
    c, s = np.cos(theta), np.sin(theta)
    return (T[0] * c - T[3] * s, T[0] * s + T[3] * c, T[6],
            T[1] * c - T[4] * s, T[1] * s + T[4] * c, T[7],
            T[2] * c - T[5] * s, T[2] * s + T[5] * c, T[8])


@numba.njit(**_OPTS)
def _geometry(C, bx, by, bz, P, R, start, n, r_min, K, S):
    """Stage 1 for poses start … start + n − 1 (columns of P, R) seen from one base (C: its
    R_base_world, :func:`_base_rotation`) for the model K: rows _OK, _Q3, _Y, _X and _G of the
    scratch S."""
    B = _B
    L, shaft = K[0], K[1]  # scalars before the loop: loads from K might alias S inside it
    one, zero = _lit(1.0, L), _lit(0.0, L)
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = C
    for k in range(n):
        i = start + k
        dx, dy, dz = P[0, i] - bx, P[1, i] - by, P[2, i] - bz
        px, py, pz = c00 * dx + c01 * dy + c02 * dz, c10 * dx + c11 * dy + c12 * dz, c20 * dx + c21 * dy + c22 * dz
        r00 = c00 * R[0, i] + c01 * R[3, i] + c02 * R[6, i]
        r01 = c00 * R[1, i] + c01 * R[4, i] + c02 * R[7, i]
        r02 = c00 * R[2, i] + c01 * R[5, i] + c02 * R[8, i]
        r10 = c10 * R[0, i] + c11 * R[3, i] + c12 * R[6, i]
        r11 = c10 * R[1, i] + c11 * R[4, i] + c12 * R[7, i]
        r12 = c10 * R[2, i] + c11 * R[5, i] + c12 * R[8, i]
        r20 = c20 * R[0, i] + c21 * R[3, i] + c22 * R[6, i]
        r21 = c20 * R[1, i] + c21 * R[4, i] + c22 * R[7, i]
        r22 = c20 * R[2, i] + c21 * R[5, i] + c22 * R[8, i]
        # The wrist-pitch point: the tool point minus L along the projection of the tool
        # point onto the plane normal to the tool x axis (the wrist-yaw axis).
        dot = px * r00 + py * r10 + pz * r20
        jx, jy, jz = px - dot * r00, py - dot * r10, pz - dot * r20
        nj = np.sqrt(jx * jx + jy * jy + jz * jz)
        good = nj > L
        inv = one / nj if good else zero
        x50, x51, x52 = jx * inv, jy * inv, jz * inv
        wx, wy, wz = px - L * x50, py - L * x51, pz - L * x52
        H = np.sqrt(wx * wx + wz * wz)
        r = np.sqrt(H * H + wy * wy)
        S[_OK * B + k] = 1.0 if good & (r >= r_min) & (H > 0.0) else 0.0
        S[_Q3 * B + k] = r + shaft
        inv = one / (r * H) if H > 0.0 else zero  # one division for 1/r and 1/H
        inv_r, inv_H = H * inv, r * inv
        z30, z31, z32 = wx * inv_r, wy * inv_r, wz * inv_r
        h = H * inv_r
        c1, s1, c2, s2 = -wz * inv_H, wx * inv_H, h, -z31  # z3 = (s1 c2, -s2, -c1 c2)
        a0, a1, a2 = -s1 * s2, -c2, c1 * s2  # first column of R_03; the second is (-c1, 0, -s1)
        b0, b2 = -c1, -s1
        t00 = a0 * r00 + a1 * r10 + a2 * r20
        t10 = b0 * r00 + b2 * r20
        t20 = z30 * r00 + z31 * r10 + z32 * r20
        t21 = z30 * r01 + z31 * r11 + z32 * r21
        t22 = z30 * r02 + z31 * r12 + z32 * r22
        hc5 = np.sqrt(t00 * t00 + t10 * t10)
        S[_Y * B + k], S[_X * B + k] = z30, -z32  # q1
        S[(_Y + 1) * B + k], S[(_X + 1) * B + k] = z31, h  # -q2
        S[(_Y + 2) * B + k], S[(_X + 2) * B + k] = -t10, -t00  # q4
        S[(_Y + 3) * B + k], S[(_X + 3) * B + k] = t20, hc5  # q5
        S[(_Y + 4) * B + k], S[(_X + 4) * B + k] = -t21, t22  # q6
        # Jacobian columns in base coordinates. Axes: z1 = (0, -1, 0), z2 = (b0, 0, b2),
        # z3 = z4 (shaft), z5 = -s4 a + c4 b, z6 = -x_tool; joints 4 and 5 sit at the wrist point.
        inv = one / hc5 if hc5 > 0.0 else zero
        c4, s4 = -t00 * inv, -t10 * inv
        z50, z51, z52 = -s4 * a0 + c4 * b0, -s4 * a1, -s4 * a2 + c4 * b2
        z60, z61, z62 = -r00, -r10, -r20
        e0, e1, e2 = L * x50, L * x51, L * x52  # tool point minus wrist point
        # Linear columns: z1 × p, z2 × p, z3, z3 × e, z5 × e; the wrist-yaw column is 0.
        v10, v12 = -pz, px
        v20, v21, v22 = -b2 * py, b2 * px - b0 * pz, b0 * py
        v40, v41, v42 = z31 * e2 - z32 * e1, z32 * e0 - z30 * e2, z30 * e1 - z31 * e0
        v50, v51, v52 = z51 * e2 - z52 * e1, z52 * e0 - z50 * e2, z50 * e1 - z51 * e0
        S[_G * B + k] = v10 * v10 + v20 * v20 + z30 * z30 + v40 * v40 + v50 * v50
        S[(_G + 2) * B + k] = v20 * v21 + z30 * z31 + v40 * v41 + v50 * v51
        S[(_G + 4) * B + k] = v10 * v12 + v20 * v22 + z30 * z32 + v40 * v42 + v50 * v52
        S[(_G + 6) * B + k] = v21 * v21 + z31 * z31 + v41 * v41 + v51 * v51
        S[(_G + 8) * B + k] = v21 * v22 + z31 * z32 + v41 * v42 + v51 * v52
        S[(_G + 10) * B + k] = v12 * v12 + v22 * v22 + z32 * z32 + v42 * v42 + v52 * v52
        # Angular columns: z1, z2, 0, z3, z5, z6.
        S[(_G + 1) * B + k] = b0 * b0 + z30 * z30 + z50 * z50 + z60 * z60
        S[(_G + 3) * B + k] = z30 * z31 + z50 * z51 + z60 * z61
        S[(_G + 5) * B + k] = b0 * b2 + z30 * z32 + z50 * z52 + z60 * z62
        S[(_G + 7) * B + k] = 1.0 + z31 * z31 + z51 * z51 + z61 * z61
        S[(_G + 9) * B + k] = z31 * z32 + z51 * z52 + z61 * z62
        S[(_G + 11) * B + k] = b2 * b2 + z32 * z32 + z52 * z52 + z62 * z62


@numba.njit(**_OPTS)
def _angles(n, S):
    """Stage 2: rows _ANG = atan2(rows _Y, rows _X), the block's n poses of each of the five."""
    B = _B
    for j in range(5):
        for i in range(n):
            k = j * B + i
            S[_ANG * B + k] = _atan2(S[_Y * B + k], S[_X * B + k])


@numba.njit(**_OPTS)
def _manipulability(n, S):
    """Stage 3: rows _MAN = sqrt(λmin/λmax) of the matrices in rows _G (linear, angular), the
    block's n poses of each."""
    B, B2 = _B, 2 * _B
    g = _G * _B
    for h in range(2):
        for i in range(n):
            k = h * B + i
            S[_MAN * B + k] = _inv_cond(S[g + k], S[g + B2 + k], S[g + 2 * B2 + k], S[g + 3 * B2 + k],
                                        S[g + 4 * B2 + k], S[g + 5 * B2 + k])


@numba.njit(**_OPTS)
def _joints(w, K, n, S):
    """Stage 4: rows _Q (q1 … q6), the model K's joint limits folded into row _OK, row _JM the
    margin."""
    B = _B
    lo = (K[2], K[3], K[4], K[5], K[6], K[7])
    hi = (K[8], K[9], K[10], K[11], K[12], K[13])
    mid = (K[14], K[15], K[16], K[17], K[18], K[19])
    one = _lit(1.0, K[0])
    inv = (one / K[20], one / K[21], one / K[22], one / K[23], one / K[24], one / K[25])  # 1 / half range
    for k in range(n):
        q1, q2, q3 = S[_ANG * B + k], -S[(_ANG + 1) * B + k], S[_Q3 * B + k]
        q4, q5, q6 = S[(_ANG + 2) * B + k], S[(_ANG + 3) * B + k], S[(_ANG + 4) * B + k]
        inside = ((lo[0] <= q1) & (q1 <= hi[0]) & (lo[1] <= q2) & (q2 <= hi[1])
                  & (lo[2] <= q3) & (q3 <= hi[2]) & (lo[3] <= q4) & (q4 <= hi[3])
                  & (lo[4] <= q5) & (q5 <= hi[4]) & (lo[5] <= q6) & (q6 <= hi[5]))
        S[_OK * B + k] = S[_OK * B + k] if inside else 0.0
        S[_JM * B + k] = (
            w[0] * (one - abs(q1 - mid[0]) * inv[0]) + w[1] * (one - abs(q2 - mid[1]) * inv[1])
            + w[2] * (one - abs(q3 - mid[2]) * inv[2]) + w[3] * (one - abs(q4 - mid[3]) * inv[3])
            + w[4] * (one - abs(q5 - mid[4]) * inv[4]) + w[5] * (one - abs(q6 - mid[5]) * inv[5]))
        S[_Q * B + k], S[(_Q + 1) * B + k], S[(_Q + 2) * B + k] = q1, q2, q3
        S[(_Q + 3) * B + k], S[(_Q + 4) * B + k], S[(_Q + 5) * B + k] = q4, q5, q6


@numba.njit(**_OPTS)
def _block(C, bx, by, bz, P, R, start, n, r_min, w, K, S):
    """Every stage for poses start … start + n − 1 (n ≤ _B) into the scratch S (_ROWS · _B,)."""
    _geometry(C, bx, by, bz, P, R, start, n, r_min, K, S)
    _angles(n, S)
    _manipulability(n, S)
    _joints(w, K, n, S)


@numba.njit(parallel=True, **_OPTS)
def score_parts(bases, base_z, tilt, P, R, weights, n_first, r_min, w, K, out):
    """out[m, 0] = Σ weights · score of poses 0 … n_first − 1 from base m, out[m, 1] = that of
    the rest (0 for an unreachable pose). The caller puts the visited poses first, so one pass
    gives both parts of S(α) = S_visited + α · S_unvisited and no α ever needs a rescoring.

    P (3, N) and R (9, N) (row-major rotation entries) hold the poses in the world frame,
    one pose per column so that the vectorised loops read contiguous lanes; tilt (9,) is the
    mount's R_tilt, row-major (the identity for the paper's upright base); K the arm's model
    (ArmModel.kernel).
    """
    N, M = P.shape[1], bases.shape[0]
    B = _B
    # Bases in groups of _GROUP per parallel iteration, with one scratch per group: zeroing
    # 39 kB per base would cost as much as a tenth of its work.
    for g in numba.prange((M + _GROUP - 1) // _GROUP):
        S = np.zeros(_ROWS * B, dtype=P.dtype)  # per group, so per thread; the poses' type
        for m in range(g * _GROUP, min(M, (g + 1) * _GROUP)):
            C = _base_rotation(bases[m, 2], tilt)
            first = 0.0
            rest = 0.0
            for start in range(0, N, B):
                n = min(B, N - start)
                _block(C, bases[m, 0], bases[m, 1], base_z, P, R, start, n, r_min, w, K, S)
                for k in range(n):
                    v = weights[start + k] * (S[_JM * B + k] + S[_MAN * B + k] + S[(_MAN + 1) * B + k]) \
                        if S[_OK * B + k] > 0.0 else 0.0
                    if start + k < n_first:
                        first += v
                    else:
                        rest += v
            out[m, 0] = first
            out[m, 1] = rest


@numba.njit(**_OPTS)
def pose_terms(base, base_z, tilt, P, R, r_min, w, K, q, ok, jm, lm, am):
    """Per-pose parts for one base (tilt, K as score_parts'), written into q (N, 6), ok, jm, lm, am (N,)."""
    B = _B
    S = np.zeros(_ROWS * B)
    C = _base_rotation(base[2], tilt)
    for start in range(0, P.shape[1], B):
        n = min(B, P.shape[1] - start)
        _block(C, base[0], base[1], base_z, P, R, start, n, r_min, w, K, S)
        for k in range(n):
            ok[start + k] = S[_OK * B + k] > 0.0
            jm[start + k], lm[start + k], am[start + k] = S[_JM * B + k], S[_MAN * B + k], S[(_MAN + 1) * B + k]
            for j in range(6):
                q[start + k, j] = S[(_Q + j) * B + k]


# --------------------------------------------------------------------------- compile


def _tiny_inputs(dtype=np.float64):
    """One pose, its tilt, joint weights and model, of the exact types the callers pass."""
    P = np.zeros((3, 1), dtype=dtype)
    P[2, 0] = -0.1
    c = np.dtype(dtype).type
    K = arm_model.default().kernel  # read-only, as callers pass it in float64; a float32 copy is not
    return (P, np.eye(3, dtype=dtype).reshape(9, 1).copy(), np.full(6, c(1.0 / 6.0)), np.eye(3, dtype=dtype).ravel(),
            K if K.dtype == dtype else K.astype(dtype))


def warm_up_bases(launch, dtype=np.float64) -> None:
    """Compile (or load from numba's cache) :func:`score_parts` for poses of ``dtype`` (float64, or
    float32: the screens) on tiny inputs of the exact types the callers pass, so that later calls
    start at once. launch(kernel, *args): how the callers launch it (scoring.launch: one thread, one
    kernel at a time)."""
    P, R, w, tilt, K = _tiny_inputs(dtype)
    c = np.dtype(dtype).type
    launch(score_parts, np.zeros((1, 3), dtype=dtype), c(0.0), tilt, P, R, np.ones(1, dtype=dtype), 1, c(0.0), w, K,
           np.zeros((1, 2)))


def warm_up_poses(launch) -> None:
    """The same for :func:`pose_terms`."""
    P, R, w, tilt, K = _tiny_inputs()
    launch(pose_terms, np.zeros(3), 0.0, tilt, P, R, 0.0, w, K, np.zeros((1, 6)), np.zeros(1, dtype=np.bool_),
           np.zeros(1), np.zeros(1), np.zeros(1))
