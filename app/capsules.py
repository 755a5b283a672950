"""The PSM as capsules (a segment and a radius each) around every box and cylinder of its URDF, posed
through the URDF's own joint tree by a compiled kernel: what the arm–arm clearance measures."""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from app import _clearance_kernels, robot, scoring
from app.arm_model import ArmModel
from app.base_pose import base_transform
from app.resources import URDF_PATH
from app.validation import validate_tilt

#: The joints ``q`` columns drive, in kinematics order, and the jaw.
ACTUATED = ("outer_yaw", "outer_pitch", "outer_insertion", "outer_roll", "outer_wrist_pitch", "outer_wrist_yaw")
JAW = "jaw"


def _vec(text: str | None, default=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.array(default, dtype=float)


def _origin(el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = Rotation.from_euler("xyz", _vec(el.get("rpy"))).as_matrix()
        T[:3, 3] = _vec(el.get("xyz"))
    return T


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str  # revolute, prismatic, fixed
    parent: str
    child: str
    T_parent_joint: np.ndarray  # (4, 4)
    axis: np.ndarray  # (3,) unit
    mimic: tuple[str, float, float] | None  # (joint, multiplier, offset)


@dataclass(frozen=True)
class CapsuleModel:
    """The PSM as capsules: ``a``, ``b`` (C, 3) segment ends in their link's frame, ``radius``
    (C,), ``links`` (C,) the link each belongs to; ``joints`` the URDF joint tree, parents first."""

    links: tuple[str, ...]
    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray
    joints: tuple[_Joint, ...]
    root: str

    @classmethod
    def from_urdf(cls, path=URDF_PATH) -> CapsuleModel:
        """The capsules of a URDF: a path, or a file object (app.robot.urdf_source)."""
        robot = ET.parse(path).getroot()
        path = path if isinstance(path, (str, Path)) else "the model's URDF"  # for the messages
        links, a, b, radius = [], [], [], []
        for link in robot.iter("link"):
            for visual in link.iter("visual"):
                T = _origin(visual.find("origin"))
                geom = visual.find("geometry")
                box, cyl = geom.find("box"), geom.find("cylinder")
                if box is not None:
                    size = _vec(box.get("size"))
                    k = int(np.argmax(size))  # along the longest side
                    half = 0.5 * size[k]
                    r = 0.5 * float(np.hypot(*np.delete(size, k)))
                elif cyl is not None:
                    k, half, r = 2, 0.5 * float(cyl.get("length")), float(cyl.get("radius"))
                else:
                    raise ValueError(f"{path}: link {link.get('name')}: only boxes and cylinders are modelled")
                end = np.zeros(3)
                end[k] = half
                links.append(link.get("name"))
                a.append(T[:3, :3] @ -end + T[:3, 3])
                b.append(T[:3, :3] @ end + T[:3, 3])
                radius.append(r)
        joints = []
        for j in robot.iter("joint"):
            m = j.find("mimic")
            mimic = (
                None if m is None else (m.get("joint"), float(m.get("multiplier", 1.0)), float(m.get("offset", 0.0)))
            )
            axis_el = j.find("axis")
            axis = _vec(axis_el.get("xyz") if axis_el is not None else None, (1.0, 0.0, 0.0))
            joints.append(
                _Joint(
                    j.get("name"),
                    j.get("type"),
                    j.find("parent").get("link"),
                    j.find("child").get("link"),
                    _origin(j.find("origin")),
                    axis / np.linalg.norm(axis),
                    mimic,
                )
            )
        children = {j.child for j in joints}
        roots = [ln.get("name") for ln in robot.iter("link") if ln.get("name") not in children]
        if len(roots) != 1:
            raise ValueError(f"{path}: expected one root link, found {roots}")
        ordered, known = [], {roots[0]}
        while len(ordered) < len(joints):  # parents before children
            ready = [j for j in joints if j.parent in known and j.child not in known]
            if not ready:
                raise ValueError(f"{path}: the joints do not form a tree from {roots[0]}")
            ordered += ready
            known |= {j.child for j in ready}
        return cls(tuple(links), np.array(a), np.array(b), np.array(radius), tuple(ordered), roots[0])

    def link_poses(self, q: np.ndarray, jaw: float = 0.0) -> dict[str, np.ndarray]:
        """``T_base_link`` (n, 4, 4) of every link for joint values q (n, 6) and a jaw opening [rad]."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = len(q)
        values = {name: q[:, i] for i, name in enumerate(ACTUATED)}
        values[JAW] = np.full(n, float(jaw))
        poses = {self.root: np.broadcast_to(np.eye(4), (n, 4, 4))}
        for j in self.joints:
            T = poses[j.parent] @ j.T_parent_joint
            if j.kind != "fixed":
                if j.mimic is not None:
                    v = values[j.mimic[0]] * j.mimic[1] + j.mimic[2]
                else:
                    v = values[j.name]
                M = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
                if j.kind == "prismatic":
                    M[:, :3, 3] = v[:, None] * j.axis
                else:
                    M[:, :3, :3] = Rotation.from_rotvec(v[:, None] * j.axis).as_matrix()
                T = T @ M
            poses[j.child] = T
        return poses

    @functools.cached_property
    def _tree(self) -> tuple:
        """The joint tree as the compiled kernel's arrays (_clearance_kernels.capsule_segments), and per
        joint the column of [q, jaw] that drives it with its mimic multiplier and offset."""
        index = {self.root: 0} | {j.child: k + 1 for k, j in enumerate(self.joints)}
        kinds = {"fixed": 0, "revolute": 1, "continuous": 1, "prismatic": 2}
        columns = {name: i for i, name in enumerate(ACTUATED + (JAW,))}
        source = np.array([0 if j.kind == "fixed" else columns[j.mimic[0] if j.mimic else j.name]
                           for j in self.joints])
        scale = np.array([(j.mimic[1] if j.mimic else 1.0) if j.kind != "fixed" else 0.0 for j in self.joints])
        shift = np.array([j.mimic[2] if j.mimic else 0.0 for j in self.joints])
        arrays = (np.array([index[j.parent] for j in self.joints], dtype=np.int64),
                  np.array([kinds[j.kind] for j in self.joints], dtype=np.int64),
                  np.ascontiguousarray([j.T_parent_joint for j in self.joints], dtype=float),
                  np.ascontiguousarray([j.axis for j in self.joints], dtype=float),
                  np.array([index[ln] for ln in self.links], dtype=np.int64),
                  np.ascontiguousarray(self.a, dtype=float), np.ascontiguousarray(self.b, dtype=float))
        return arrays, source, scale, shift

    def segments(self, q: np.ndarray, base, base_z: float, jaw: float = 0.0, tilt=None) -> np.ndarray:
        """World-frame capsule segments (n, C, 2, 3) for joint values q (n, 6) at ``base``
        (X [m], Y [m], Θ [rad]; one (3,) or one per sample (n, 3)) and height base_z [m], on a
        mount tilted by ``tilt`` (3, 3) where given.
        Compiled where numba is (the pair search calls this for every candidate); the same
        numbers as :meth:`link_poses` to rounding (tests/test_clearance.py)."""
        if scoring.HAVE_NUMBA:
            q = np.atleast_2d(np.asarray(q, dtype=float))
            arrays, source, scale, shift = self._tree
            values = np.ascontiguousarray(np.column_stack([q, np.full(len(q), float(jaw))])[:, source] * scale + shift)
            bases = np.array(np.broadcast_to(np.asarray(base, dtype=float), (len(q), 3)), order="C")  # one signature
            out = np.empty((len(q), len(self.links), 2, 3))
            scoring.launch(_clearance_kernels.capsule_segments, values, bases, float(base_z), validate_tilt(tilt),
                           *arrays, out)
            return out
        return self.segments_numpy(q, base, base_z, jaw, tilt)

    def segments_numpy(self, q: np.ndarray, base, base_z: float, jaw: float = 0.0, tilt=None) -> np.ndarray:
        """:meth:`segments` from :meth:`link_poses`, in numpy: the reference, and the path without numba."""
        poses = self.link_poses(q, jaw)
        T_world_base = base_transform(base, base_z, tilt)
        out = np.empty((len(np.atleast_2d(q)), len(self.links), 2, 3))
        for name in dict.fromkeys(self.links):
            idx = [i for i, ln in enumerate(self.links) if ln == name]
            T = T_world_base @ poses[name]  # (n, 4, 4)
            for end, pts in ((0, self.a[idx]), (1, self.b[idx])):
                out[:, idx, end] = np.einsum("nij,cj->nci", T[:, :3, :3], pts) + T[:, None, :3, 3]
        return out


@functools.lru_cache(maxsize=8)
def model(arm: ArmModel | None = None) -> CapsuleModel:
    """The capsule model of an arm as it is drawn (cached): robots/psm.urdf for the default
    (Classic + 400006), else the URDF app.robot builds for the model."""
    return CapsuleModel.from_urdf(robot.urdf_source(arm))


def per_arm(capsules=None, models=None) -> dict:
    """arm → CapsuleModel: ``capsules`` as given (one for both arms, or a dict per arm), else
    each arm's :func:`model` of ``models`` (arm → ArmModel; an arm without one: the default)."""
    if isinstance(capsules, dict):
        return capsules
    if capsules is not None:
        return {"left": capsules, "right": capsules}
    models = models or {}
    return {arm: model(models.get(arm)) for arm in ("left", "right")}
