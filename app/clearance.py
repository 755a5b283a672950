"""Arm–arm clearance of the two PSMs and the port constraints (pure functions, no dashboard).

The arm is modelled as capsules (a segment and a radius), one around each visual primitive
of robots/psm.urdf, read from the file itself so that the model is what the browser draws:
a box becomes a capsule along its longest side with half its cross-section's diagonal as the
radius, a cylinder the capsule of its axis and radius (``tests/test_clearance.py`` checks
that every primitive lies inside its capsule). Link poses come from the URDF's own joint
tree, batched over samples, so the parallelogram's mimic links move as drawn.

Frames: ``T_world_base = Trans(X, Y, base_z) · Rz(Θ)`` (· R_tilt on a tilted mount: the
``tilt``/``tilts`` arguments) as in :mod:`app.scoring`; the base
origin is the arm's remote centre of motion (RCM), i.e. its port. Lengths in metres.

By default the clearance is that of the arms outside the patient: every capsule is cut at
the plane of the ports (z = base_z, both ports lie on it), and what lies below is left out.
Inside, the recording itself puts the instrument tips where they are, and surgeons bring
them together on purpose (a needle handover: the sample operators' tips come within 2 mm),
so no placement changes how close the shafts' ends get; outside, the housings, spars and
parallelograms are what a placement moves into each other (the external collisions
port-placement planners avoid). ``inside=True`` measures the whole arms, tips included.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app import _clearance_kernels, scoring
from app import kinematics as kin
from app.arm_model import ArmModel
from app.base_pose import BasePose
from app.capsules import CapsuleModel, per_arm
from app.logs.recording import sample_weights
from app.ports import CLEARANCE, port_separation
from app.replay import longest_run, lowest_apart


def outside(segments: np.ndarray, base_z: float) -> tuple[np.ndarray, np.ndarray]:
    """Segments (…, 2, 3) cut at the port plane z = base_z, keeping the part above it, and
    (…) bool: whether anything is left."""
    za, zb = segments[..., 0, 2] - base_z, segments[..., 1, 2] - base_z
    keep = (za >= 0) | (zb >= 0)
    out = segments.copy()
    cut = keep & ((za < 0) | (zb < 0))  # one end below: move it to where the segment meets the plane
    if cut.any():
        a, b = segments[cut][:, 0], segments[cut][:, 1]
        ca, cb = za[cut], zb[cut]
        cross = a + (ca / (ca - cb))[:, None] * (b - a)
        ends = out[cut]
        ends[ca < 0, 0] = cross[ca < 0]
        ends[cb < 0, 1] = cross[cb < 0]
        out[cut] = ends
    return out, keep


def segment_distance(p1, q1, p2, q2, with_points: bool = False):
    """Exact distance between segments p1–q1 and p2–q2, broadcast over leading axes (…, 3).

    Closed form (Ericson, Real-Time Collision Detection, §5.1.9), safe for parallel and
    zero-length segments. Returns (…) distances, or (distances, closest point on the first
    (…, 3), closest point on the second) with ``with_points``.
    """
    p1, q1, p2, q2 = (np.asarray(v, dtype=float) for v in (p1, q1, p2, q2))
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    eps = 1e-18
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > eps * np.maximum(a * e, eps), np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = np.where(e > eps, (b * s + f) / e, 0.0)
        # t outside [0, 1]: clamp it and recompute s for the clamped t.
        s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
        t = np.clip(t, 0.0, 1.0)
        s = np.where(a > eps, s, 0.0)
        s = np.where((a > eps) & (e <= eps), np.clip(-c / a, 0.0, 1.0), s)
    c1 = p1 + s[..., None] * d1
    c2 = p2 + t[..., None] * d2
    dist = np.linalg.norm(c1 - c2, axis=-1)
    return (dist, c1, c2) if with_points else dist


@dataclass(frozen=True)
class ArmDistance:
    """Per sample: the smallest capsule distance between the two arms [m] (negative: the
    capsules overlap), the links that attain it and the closest points (n, 3), world frame."""

    distance: np.ndarray
    left_link: np.ndarray
    right_link: np.ndarray
    left_point: np.ndarray
    right_point: np.ndarray


def arm_distance(q_left, base_left, q_right, base_right, base_z: float, *, inside: bool = False,
                 capsules=None, chunk: int = 2048, tilts=None, models=None) -> ArmDistance:
    """Minimum distance between the two arms' capsules, sample by sample.

    q_left, q_right: (n, 6) joint values; base_left, base_right: (X [m], Y [m], Θ [rad]);
    base_z: the ports' height [m]; inside: also the parts below the port plane (see the
    module docstring); tilts: arm → its mount's R_tilt (3, 3) where tilted; capsules, models: the
    arms' capsules as :func:`per_arm` takes them. Vectorised over samples and capsule pairs (chunks
    of ``chunk`` samples bound the memory).
    """
    tilts = tilts or {}
    caps = per_arm(capsules, models)
    m, mr = caps["left"], caps["right"]
    q_left, q_right = np.atleast_2d(q_left), np.atleast_2d(q_right)
    if q_left.shape != q_right.shape or q_left.shape[1:] != (6,):
        raise ValueError(f"q_left and q_right must both be (n, 6), got {q_left.shape} and {q_right.shape}")
    n, C = len(q_left), len(m.links)
    dist, k = np.empty(n), np.empty(n, dtype=np.int64)
    L, R = np.empty((n, C, 2, 3)), np.empty((n, C, 2, 3))
    for s in range(0, n, chunk):
        sl = slice(s, s + chunk)
        seg_l, keep_l = flagged(m, q_left[sl], base_left, base_z, inside, tilts.get("left"))
        seg_r, keep_r = flagged(mr, q_right[sl], base_right, base_z, inside, tilts.get("right"))
        L[sl], R[sl] = seg_l, seg_r
        dist[sl], k[sl] = _sample_minimum(seg_l, keep_l, seg_r, keep_r, m.radius, mr.radius)
    found = k >= 0
    il, ir = np.where(found, k // C, 0), np.where(found, k % C, 0)
    rows = np.arange(n)
    _, pl, pr = segment_distance(L[rows, il, 0], L[rows, il, 1], R[rows, ir, 0], R[rows, ir, 1], with_points=True)
    names = np.array(m.links + ("",))
    return ArmDistance(dist, names[np.where(found, il, C)], names[np.where(found, ir, C)],
                       np.where(found[:, None], pl, np.nan), np.where(found[:, None], pr, np.nan))


def flagged(m: CapsuleModel, q, base, base_z: float, inside: bool, tilt=None) -> tuple[np.ndarray, np.ndarray]:
    """World segments (n, C, 2, 3) and (n, C) bool: measured (all, or what is above the ports)."""
    return _measured(m.segments(q, base, base_z, tilt=tilt), base_z, inside)


def flagged_rows(m: CapsuleModel, q, base, base_z: float, inside: bool, tilt=None) -> np.ndarray:
    """:func:`flagged` as the compiled kernels take it: (n, C, 7) rows [a, b, keep] (:func:`packed`)."""
    seg = m.segments(q, base, base_z, tilt=tilt)
    return packed(seg, np.ones(seg.shape[:2], dtype=bool)) if inside else _cut_rows(seg, base_z)


def _measured(seg: np.ndarray, base_z: float, inside: bool) -> tuple[np.ndarray, np.ndarray]:
    if inside:
        return seg, np.ones(seg.shape[:2], dtype=bool)
    rows = _cut_rows(seg, base_z)
    return rows[..., :6].reshape(seg.shape), rows[..., 6] > 0


def _cut_rows(seg: np.ndarray, base_z: float) -> np.ndarray:
    """packed(*outside(seg, base_z)), compiled where numba is: the pair search cuts every capsule
    of every candidate on every sample, and the numpy temporaries cost 20 times the kernel."""
    if not scoring.HAVE_NUMBA:
        return packed(*outside(seg, base_z))
    out = np.empty(seg.shape[:-2] + (7,))
    _clearance_kernels.port_rows(np.ascontiguousarray(seg, dtype=float), float(base_z), out)
    return out


def packed(seg: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """(…, C, 7) rows [a, b, keep] for the compiled kernels."""
    return np.ascontiguousarray(np.concatenate([seg.reshape(seg.shape[:-2] + (6,)), keep[..., None]], axis=-1))


def capsule_distances(seg_l, keep_l, seg_r, keep_r, r_left, r_right, with_points: bool = False):
    """Every capsule pair's distance (…, C, D) [m] between segments (…, C, 2, 3) and (…, D, 2, 3)
    of radii r_left (C,), r_right (D,) with their keep flags (…, C), (…, D): inf where either is
    not measured. With ``with_points`` also the closest points on the segments (…, C, D, 3) each."""
    d, c1, c2 = segment_distance(seg_l[..., :, None, 0, :], seg_l[..., :, None, 1, :], seg_r[..., None, :, 0, :],
                                 seg_r[..., None, :, 1, :], with_points=True)
    d = np.where(keep_l[..., :, None] & keep_r[..., None, :], d - r_left[:, None] - r_right[None, :], np.inf)
    return (d, c1, c2) if with_points else d


@dataclass(frozen=True)
class Contacts:
    """Two posed arms at n moments, for drawing: the smallest capsule distance [m] (n,) and
    its capsule pair (n, 2), which capsule pairs are closer than the threshold (n, C, C) with
    the capsules' whole world segments (n, C, 2, 3) per arm, and the segment between the
    closest points (n, 2, 3). :meth:`at` gives one moment."""

    links: tuple[str, ...]
    distance: np.ndarray
    pair: np.ndarray
    close: np.ndarray
    segments: dict  # arm → (n, C, 2, 3)
    closest: np.ndarray

    def at(self, i: int) -> dict:
        """Moment i: ``distance`` [m], ``links`` (left, right), ``close`` ((arm, capsule) →
        segment (2, 3)) and ``line`` (2, 3) between the closest points, None when none is close."""
        c, e = np.nonzero(self.close[i])
        close = {("left", int(a)): self.segments["left"][i, a] for a in c}
        close.update({("right", int(b)): self.segments["right"][i, b] for b in e})
        k = self.pair[i]
        return {"distance": float(self.distance[i]), "links": (self.links[k[0]], self.links[k[1]]), "close": close,
                "line": self.closest[i] if len(c) else None}


def contacts(m, q_left, base_left, q_right, base_right, base_z: float, threshold: float | None,
             inside: bool = False, chunk: int = 1024, tilts=None) -> Contacts:
    """:class:`Contacts` of the arms posed q_left, q_right (n, 6) at bases (X [m], Y [m], Θ [rad])
    of height base_z [m]; threshold None: nothing is flagged close. The minimum comes from the
    compiled per-sample kernel; every capsule pair is measured only at the moments closer than
    the threshold (in chunks of ``chunk``), the only ones with anything to flag. m: the capsules,
    one CapsuleModel for both arms or arm → CapsuleModel (:func:`per_arm`); tilts: arm → its
    mount's R_tilt where tilted."""
    caps = per_arm(m)
    q_left, q_right = np.atleast_2d(q_left), np.atleast_2d(q_right)
    n, C = len(q_left), len(caps["left"].links)
    tilts = tilts or {}
    full = {"left": caps["left"].segments(q_left, base_left, base_z, tilt=tilts.get("left")),
            "right": caps["right"].segments(q_right, base_right, base_z, tilt=tilts.get("right"))}
    (seg_l, keep_l), (seg_r, keep_r) = (_measured(full[arm], base_z, inside) for arm in ("left", "right"))
    r_l, r_r = caps["left"].radius, caps["right"].radius
    dist, k = _sample_minimum(seg_l, keep_l, seg_r, keep_r, r_l, r_r)
    k = np.maximum(k, 0)  # −1: nothing measured (dist inf); any pair names it
    pair = np.column_stack([k // C, k % C])
    close = np.zeros((n, C, C), dtype=bool)
    closest = np.zeros((n, 2, 3))
    if threshold is not None:
        near = np.flatnonzero(dist < threshold)
        for s in range(0, len(near), chunk):
            idx = near[s : s + chunk]
            d, c1, c2 = capsule_distances(seg_l[idx], keep_l[idx], seg_r[idx], keep_r[idx], r_l, r_r, with_points=True)
            close[idx] = d < threshold
            rows, a, b = np.arange(len(idx)), pair[idx, 0], pair[idx, 1]
            closest[idx] = np.stack([c1[rows, a, b], c2[rows, a, b]], axis=1)
    return Contacts(caps["left"].links, dist, pair, close, full, closest)


def _sample_minimum(seg_l, keep_l, seg_r, keep_r, r_left, r_right) -> tuple[np.ndarray, np.ndarray]:
    """Per sample the smallest capsule distance and the index c · C + d of its pair (−1: none)."""
    n = seg_l.shape[0]
    if scoring.HAVE_NUMBA:
        out, arg = np.empty(n), np.empty(n, dtype=np.int64)
        scoring.launch(_clearance_kernels.sample_clearance, packed(seg_l, keep_l), packed(seg_r, keep_r), r_left,
                       r_right, out, arg)
        return out, arg
    flat = capsule_distances(seg_l, keep_l, seg_r, keep_r, r_left, r_right).reshape(n, -1)
    arg = np.argmin(flat, axis=1)
    out = flat[np.arange(n), arg]
    return out, np.where(np.isfinite(out), arg, -1)


#: The URDF's links as the staff at the cart name them.
LINK_WORDS = {"psm_base_link": "base", "outer_yaw_link": "yaw joint", "outer_pitch_link": "pitch arm",
              "pitch_back_link": "rear parallelogram bar", "pitch_top_link": "top parallelogram bar",
              "outer_insertion_link": "insertion stage", "tool_main_link": "instrument shaft",
              "tool_wrist_link": "wrist", "tool_wrist_yaw_link": "wrist", "jaw_1_link": "jaws", "jaw_2_link": "jaws"}


def closest_words(summary: dict) -> str:
    """A PairReplay summary's closest approach in words: "the arms overlap by 8.0 cm (the left
    arm's insertion stage and the right arm's insertion stage) at 6:46.6 (406.6 s)" when the
    capsules overlap (a negative clearance), else "the arms come within 1.2 cm (…) at …"."""
    d, t = summary["min_clearance_m"], summary["min_clearance_at_s"]
    left, right = (LINK_WORDS.get(n, n.removesuffix("_link").replace("_", " ")) for n in summary["closest_links"])
    how = f"overlap by {-d * 100:.1f} cm" if d < 0 else f"come within {d * 100:.1f} cm"
    return (f"the arms {how} (the left arm's {left} and the right arm's {right}) at {int(t // 60)}:{t % 60:04.1f} "
            f"({t:.1f} s)")


#: Two arms' samples further apart in time than this are not "at the same moment".
ALIGN_TOLERANCE_S = 0.05


def align(t_left: np.ndarray, t_right: np.ndarray, tolerance_s: float = ALIGN_TOLERANCE_S):
    """Pair the two arms' samples in time: (index into left (k,), index into right (k,)).

    Identical time columns (one recording of both arms) pair sample by sample; otherwise
    each left sample inside the common time span takes the right sample nearest in time,
    and pairs more than ``tolerance_s`` apart are dropped. Raises ValueError when nothing
    overlaps.
    """
    t_left, t_right = np.asarray(t_left, dtype=float), np.asarray(t_right, dtype=float)
    if len(t_left) == len(t_right) and np.allclose(t_left, t_right, rtol=0.0, atol=1e-9):
        return np.arange(len(t_left)), np.arange(len(t_right))
    if len(t_left) == 0 or len(t_right) == 0:
        raise ValueError("align: an arm has no samples")
    j = (
        np.clip(np.searchsorted(t_right, t_left), 1, len(t_right) - 1)
        if len(t_right) > 1
        else np.zeros(len(t_left), int)
    )
    if len(t_right) > 1:
        j = np.where(np.abs(t_right[j - 1] - t_left) <= np.abs(t_right[j] - t_left), j - 1, j)
    keep = np.abs(t_right[j] - t_left) <= tolerance_s
    if not keep.any():
        raise ValueError(f"align: the two arms' recordings do not overlap in time (left {t_left[0]:.1f}–"
                         f"{t_left[-1]:.1f} s, right {t_right[0]:.1f}–{t_right[-1]:.1f} s)")
    return np.flatnonzero(keep), j[keep]


def arm_q(trajectory, base, base_z: float, index=None,
          min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE, tilt=None, model: ArmModel | None = None
          ) -> np.ndarray:
    """Joint values (k, 6) of an arm (its model: None, Classic + 400006) at ``base`` (on a mount
    tilted by ``tilt`` where given) following ``trajectory`` (at samples ``index``): ik, held at
    the joint limits where a pose is out of reach (where the arm would stop)."""
    return arm_qs(trajectory, np.asarray(base, dtype=float)[None], base_z, index, min_shaft_distance, tilt, model)[0]


def arm_qs(trajectory, bases, base_z: float, index=None,
           min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE, tilt=None, model: ArmModel | None = None
           ) -> np.ndarray:
    """:func:`arm_q` at each of ``bases`` (m, 3): (m, k, 6)."""
    model = scoring.validate_model(model)
    idx = slice(None) if index is None else index
    each = scoring.score_poses_each(bases, trajectory.positions[idx], trajectory.rotations[idx], base_z,
                                    min_shaft_distance=min_shaft_distance, tilt=tilt, model=model)
    return np.stack([np.clip(parts.q, model.q_min, model.q_max) for parts in each])


@dataclass(frozen=True)
class PairReplay:
    """Both arms following their recordings at two bases: per aligned sample the time t [s]
    and the clearance (ArmDistance); ``threshold`` [m] and the ports' separation [m]."""

    t: np.ndarray
    distance: ArmDistance
    threshold: float
    port_separation: float
    bases: dict
    breaks: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # where either arm's recording breaks

    def summary(self) -> dict:

        d = self.distance.distance
        w = sample_weights(self.t, self.breaks)
        below = d < self.threshold
        run, length = longest_run(below, w)
        i = int(np.argmin(d))
        return {
            "threshold_m": self.threshold,
            "port_separation_m": self.port_separation,
            "min_clearance_m": float(d[i]),
            "min_clearance_at_s": float(self.t[i]),
            "closest_links": [str(self.distance.left_link[i]), str(self.distance.right_link[i])],
            "below_threshold_share": float(w[below].sum() / w.sum()) if w.sum() > 0 else float(below.mean()),
            "longest_below": {"start_s": float(self.t[run.start]) if length else 0.0, "duration_s": length},
            "worst_moments": [{"t_s": float(self.t[k]), "clearance_m": float(d[k]),
                               "links": [str(self.distance.left_link[k]), str(self.distance.right_link[k])]}
                              for k in lowest_apart(self.t, np.argsort(d, kind="stable"))],
            "bases": self.bases,
        }


def pair_replay(left, right, base_left, base_right, base_z: float, threshold: float = CLEARANCE, *,
                inside: bool = False, min_shaft_distance: float = kin.DEFAULT_MIN_SHAFT_DISTANCE,
                tilts=None, models=None) -> PairReplay:
    """Both arms' trajectories (app.logs.Trajectory, world frame) replayed time-aligned at
    base_left and base_right (X [m], Y [m], Θ [rad]), on mounts tilted by tilts (arm → R_tilt
    where tilted), each arm its model (models: arm → ArmModel; missing: the default): the
    clearance at every moment."""
    tilts, models = tilts or {}, models or {}
    il, ir = align(left.t, right.t)
    q_l = arm_q(left, base_left, base_z, il, min_shaft_distance, tilts.get("left"), models.get("left"))
    q_r = arm_q(right, base_right, base_z, ir, min_shaft_distance, tilts.get("right"), models.get("right"))
    dist = arm_distance(q_l, base_left, q_r, base_right, base_z, inside=inside, tilts=tilts, models=models)
    bases = {"left": BasePose.from_array(base_left).to_dict(), "right": BasePose.from_array(base_right).to_dict()}
    breaks = np.union1d(_breaks_at(left.breaks, il), _breaks_at(right.breaks, ir)).astype(int)
    return PairReplay(np.asarray(left.t, dtype=float)[il], dist, float(threshold),
                      port_separation(base_left, base_right), bases, breaks)


def _breaks_at(breaks, idx: np.ndarray) -> np.ndarray:
    """The positions of idx (increasing sample indices) where a new stretch of the trajectory
    (after one of its breaks) starts."""
    piece = np.searchsorted(np.asarray(breaks, dtype=int), idx, side="right")
    return np.flatnonzero(np.diff(piece) != 0) + 1
