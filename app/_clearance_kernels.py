"""The compiled arm-pair clearance kernels (numba) of :mod:`app.clearance` and :mod:`app.pair`:
capsule segments from the URDF's joint tree, and segment distances."""

from __future__ import annotations

import numba
import numpy as np

from app._score_kernels import _OPTS  # also tunes the CPU target before any kernel is defined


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


@numba.njit(**_OPTS)
def capsule_segments(values, bases, base_z, tilt, parent, kind, T_pj, axis, link_of, a, b, out):
    """World ends of every capsule of the arm, per configuration: out[i, c, 0] and out[i, c, 1]
    (n, C, 2, 3) are a[c] and b[c] (C, 3) carried from their link's frame to the world.
    Serial: about a microsecond per configuration, and a parallel loop would add two seconds
    to the cold compile.

    values (n, J): each joint's value [rad or m] (mimic joints already resolved; fixed: any);
    bases (n, 3): X [m], Y [m], Θ [rad] per configuration, T_world_base = Trans(X, Y, base_z) ·
    Rz(Θ) · R_tilt (tilt (9,): R_tilt row-major); the joint tree as arrays, parents first:
    parent (J,) link index of joint j's parent (link 0 is the root, link j + 1 joint j's child),
    kind (J,) 0 fixed, 1 revolute, 2 prismatic, T_pj (J, 4, 4) T_parent_joint, axis (J, 3) unit;
    link_of (C,) each capsule's link.
    """
    n, J, C = values.shape[0], kind.shape[0], link_of.shape[0]
    P = np.empty((J + 1, 3, 4))  # T_world_link, affine rows
    for i in range(n):
        c, s = np.cos(bases[i, 2]), np.sin(bases[i, 2])
        for k in range(3):  # Rz(Θ) · R_tilt
            P[0, 0, k] = c * tilt[k] - s * tilt[3 + k]
            P[0, 1, k] = s * tilt[k] + c * tilt[3 + k]
            P[0, 2, k] = tilt[6 + k]
        P[0, 0, 3], P[0, 1, 3], P[0, 2, 3] = bases[i, 0], bases[i, 1], base_z
        for j in range(J):
            A = P[parent[j]]
            Q = P[j + 1]
            for r in range(3):  # Q = A · T_parent_joint
                for k in range(4):
                    Q[r, k] = A[r, 0] * T_pj[j, 0, k] + A[r, 1] * T_pj[j, 1, k] + A[r, 2] * T_pj[j, 2, k]
                Q[r, 3] += A[r, 3]
            v = values[i, j]
            if kind[j] == 2:  # prismatic: Q · Trans(v · axis)
                ux, uy, uz = v * axis[j, 0], v * axis[j, 1], v * axis[j, 2]
                for r in range(3):
                    Q[r, 3] += Q[r, 0] * ux + Q[r, 1] * uy + Q[r, 2] * uz
            elif kind[j] == 1:  # revolute: Q · Rot(axis, v), Rodrigues
                x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
                cv, sv = np.cos(v), np.sin(v)
                t = 1.0 - cv
                m00, m01, m02 = cv + t * x * x, t * x * y - sv * z, t * x * z + sv * y
                m10, m11, m12 = t * x * y + sv * z, cv + t * y * y, t * y * z - sv * x
                m20, m21, m22 = t * x * z - sv * y, t * y * z + sv * x, cv + t * z * z
                for r in range(3):
                    q0, q1, q2 = Q[r, 0], Q[r, 1], Q[r, 2]
                    Q[r, 0] = q0 * m00 + q1 * m10 + q2 * m20
                    Q[r, 1] = q0 * m01 + q1 * m11 + q2 * m21
                    Q[r, 2] = q0 * m02 + q1 * m12 + q2 * m22
        for k in range(C):
            T = P[link_of[k]]
            for r in range(3):
                out[i, k, 0, r] = T[r, 0] * a[k, 0] + T[r, 1] * a[k, 1] + T[r, 2] * a[k, 2] + T[r, 3]
                out[i, k, 1, r] = T[r, 0] * b[k, 0] + T[r, 1] * b[k, 1] + T[r, 2] * b[k, 2] + T[r, 3]


@numba.njit(cache=True, nogil=True, error_model="numpy")  # no fastmath: the same numbers as the numpy path
def port_rows(seg, base_z, out):
    """out[i, c] = [a, b, keep] (n, C, 7), the rows pair_clearance takes, of the segments seg
    (n, C, 2, 3) cut at the port plane z = base_z: clearance.outside then clearance.packed, without
    their temporaries (the pair search cuts every capsule of every candidate on every sample)."""
    for i in range(seg.shape[0]):
        for c in range(seg.shape[1]):
            za, zb = seg[i, c, 0, 2] - base_z, seg[i, c, 1, 2] - base_z
            keep = za >= 0.0 or zb >= 0.0
            cut_a, cut_b = keep and za < 0.0, keep and zb < 0.0  # at most one end is below the plane
            t = za / (za - zb) if cut_a or cut_b else 0.0
            for k in range(3):
                a, b = seg[i, c, 0, k], seg[i, c, 1, k]
                cross = a + t * (b - a)
                out[i, c, k] = cross if cut_a else a
                out[i, c, 3 + k] = cross if cut_b else b
            out[i, c, 6] = 1.0 if keep else 0.0


def warm_up(launch) -> None:
    """Compile (or load from numba's cache) every clearance kernel on tiny inputs of the exact
    types the callers pass (launch: as :func:`app._score_kernels.warm_up_bases`'s)."""
    seg = np.zeros((1, 1, 1, 7))
    store = seg.astype(np.float32)  # the pair search keeps its segments in float32 (app.pair)
    radius = np.zeros(1)
    tilt = np.eye(3).ravel()
    launch(pair_clearance, store, store, radius, radius, np.zeros((1, 2), dtype=np.int64), 0.0, np.zeros(1))
    launch(sample_clearance, seg[0], seg[0], radius, radius, np.zeros(1), np.zeros(1, dtype=np.int64))
    one = np.zeros(1, dtype=np.int64)
    launch(capsule_segments, np.zeros((1, 1)), np.zeros((1, 3)), 0.0, tilt, one, one, np.eye(4)[None], np.eye(3)[:1],
           one, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 1, 2, 3)))
    launch(port_rows, np.zeros((1, 1, 2, 3)), 0.0, np.zeros((1, 1, 7)))
