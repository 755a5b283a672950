"""The drawn PSM: robots/psm.urdf, generated from the DH model in :mod:`app.kinematics` for the
default arm (Classic + 400006); any other app.arm_model.ArmModel is drawn from a URDF built the
same way (:func:`build_urdf`, :func:`load_urdf`), its shaft and wrist of that model's lengths.

No licensed meshes ship with the project, so the arm is built from boxes and
cylinders sized from the real dVRK Classic PSM (README: "The drawn PSM"). Every link on the
kinematic chain has exactly the frame of its DH counterpart, so what the browser
draws is what the scorer scores; ``tests/test_robot.py`` proves it with yourdfpy.

Regenerate the file with ``baseplace urdf`` after changing the kinematics.
"""

from __future__ import annotations

import functools
import io
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from app import arm_model
from app import kinematics as kin
from app.arm_model import ArmModel
from app.files import write_atomic
from app.resources import URDF_PATH

# Link that each DH frame 1…6 becomes, with the actuated joint that moves it.
CHAIN = (
    ("outer_yaw", "outer_yaw_link"),
    ("outer_pitch", "outer_pitch_link"),
    ("outer_insertion", "outer_insertion_link"),
    ("outer_roll", "tool_main_link"),
    ("outer_wrist_pitch", "tool_wrist_link"),
    ("outer_wrist_yaw", "tool_wrist_yaw_link"),
)

COLOURS = {
    "bracket": (0.30, 0.31, 0.33, 1.0),
    "arm": (0.86, 0.87, 0.89, 1.0),
    "accent": (0.20, 0.42, 0.75, 1.0),
    "housing": (0.95, 0.95, 0.93, 1.0),
    "shaft": (0.08, 0.08, 0.08, 1.0),
    "metal": (0.70, 0.72, 0.75, 1.0),
}

# Parallelogram geometry in the base frame at q = 0 (shaft along -z, arm body along +y).
PITCH_PIVOT = np.array([0.0, 0.33, 0.0])  # back pivot on the yaw link
PARALLELOGRAM_HEIGHT = 0.53  # back link length, m


# The file must be byte-identical on every machine, but the last bits of computed floats
# differ between BLAS kernels and CPUs: write 12 significant digits, and 0 below 1e-12.
_DIGITS = 12
_ZERO = 1e-12


def _num(v) -> str:
    v = float(v)
    return "0" if abs(v) < _ZERO else f"{v:.{_DIGITS}g}"


def _fmt(x) -> str:
    return " ".join(_num(v) for v in np.atleast_1d(x))


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    # Round the matrix before the Euler split too: near gimbal lock, last-bit noise would
    # otherwise move angle between roll and yaw (same rotation, different text).
    T = np.round(T, _DIGITS) + 0.0
    with warnings.catch_warnings():  # gimbal lock still gives a valid rpy for the matrix
        warnings.simplefilter("ignore", UserWarning)
        rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz")
    ET.SubElement(parent, "origin", xyz=_fmt(T[:3, 3]), rpy=_fmt(rpy))


def _transform(R=None, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.eye(3) if R is None else R
    T[:3, 3] = p
    return T


class _Builder:
    def __init__(self, model: ArmModel) -> None:
        self.model = model
        self.robot = ET.Element("robot", name=f"dvrk_{model.arm.lower()}_psm_{model.name.lower()}_{model.instrument}")
        for name, rgba in COLOURS.items():
            m = ET.SubElement(self.robot, "material", name=name)
            ET.SubElement(m, "color", rgba=_fmt(rgba))
        self.frames: dict[str, np.ndarray] = {}  # base-frame pose of each link at q = 0

    def joint_origin(self, i: int) -> np.ndarray:
        """Fixed part of DH row i: Rx(α) Tx(a) Rz(θ0) Tz(d0); the joint then adds Rz(q) or Tz(q)."""
        return kin.dh_transforms(np.zeros(6), self.model)[0, i]

    def at_zero(self, i: int) -> np.ndarray:
        """T_base_i at q = 0 (i = 6: the tool point)."""
        return kin.fk_frames(np.zeros(6), self.model)[0, i]

    def link(self, name: str, T_base_link: np.ndarray) -> ET.Element:
        self.frames[name] = T_base_link
        return ET.SubElement(self.robot, "link", name=name)

    def joint(self, name, kind, parent, child, T_parent_child, axis=None, limits=None, mimic=None):
        j = ET.SubElement(self.robot, "joint", name=name, type=kind)
        _origin(j, T_parent_child)
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=child)
        if axis is not None:
            ET.SubElement(j, "axis", xyz=_fmt(axis))
        if limits is not None:
            ET.SubElement(j, "limit", lower=_num(limits[0]), upper=_num(limits[1]), effort="100", velocity="2")
        if mimic is not None:
            ET.SubElement(j, "mimic", joint=mimic[0], multiplier=_num(mimic[1]), offset="0")

    def box(self, link: ET.Element, a, b, size_xy, material: str) -> None:
        """A box between base-frame points a and b (at q = 0) of cross-section size_xy."""
        self._shape(link, a, b, material, lambda g, length: ET.SubElement(
            g, "box", size=_fmt([size_xy[0], size_xy[1], length])))

    def cylinder(self, link: ET.Element, a, b, radius: float, material: str) -> None:
        self._shape(link, a, b, material, lambda g, length: ET.SubElement(
            g, "cylinder", radius=_num(radius), length=_num(length)))

    def _shape(self, link, a, b, material, make) -> None:
        a, b = np.asarray(a, float), np.asarray(b, float)
        T_link_base = np.linalg.inv(self.frames[link.get("name")])
        a_l = T_link_base[:3, :3] @ a + T_link_base[:3, 3]
        b_l = T_link_base[:3, :3] @ b + T_link_base[:3, 3]
        axis = b_l - a_l
        length = float(np.linalg.norm(axis))
        z = axis / length
        # Any rotation taking the shape's z axis onto the segment.
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        v = ET.SubElement(link, "visual")
        _origin(v, _transform(R, 0.5 * (a_l + b_l)))
        make(ET.SubElement(v, "geometry"), length)
        ET.SubElement(v, "material", name=material)


def build_urdf(model: ArmModel | None = None) -> str:
    """The PSM URDF of a model (default: Classic + 400006) as a string (deterministic)."""
    m = arm_model.default() if model is None else model
    b = _Builder(m)
    base = b.link("psm_base_link", np.eye(4))
    # Base bracket 0.17 × 0.40 × 0.23 m, 0.37–0.77 m behind the RCM along the yaw axis.
    b.box(base, (0, 0.37, 0), (0, 0.77, 0), (0.17, 0.23), "bracket")

    parent = "psm_base_link"
    links = {}
    for i, (joint, child) in enumerate(CHAIN):
        links[child] = b.link(child, b.at_zero(i))
        b.joint(joint, "prismatic" if m.prismatic[i] else "revolute", parent, child,
                b.joint_origin(i), axis=(0, 0, 1), limits=(m.q_min[i], m.q_max[i]))
        parent = child
        if i == 1:
            _add_parallelogram(b)

    yaw_link, pitch_link = links["outer_yaw_link"], links["outer_pitch_link"]
    b.cylinder(yaw_link, (0, 0.28, 0), (0, 0.37, 0), 0.07, "arm")
    b.box(yaw_link, PITCH_PIVOT + (0, 0, -0.05), PITCH_PIVOT + (0, 0, 0.04), (0.10, 0.08), "arm")
    # Insertion spar: the front side of the parallelogram, on the shaft line, set back 4 cm.
    b.box(pitch_link, (0, 0.045, 0.17), (0, 0.045, PARALLELOGRAM_HEIGHT + 0.03), (0.05, 0.04), "accent")

    ins = links["outer_insertion_link"]
    # Instrument housing 68 × 43 × 97 mm with the shaft adaptor at the frame 3 origin.
    bottom = b.at_zero(2)[:3, 3]
    top = bottom + np.array([0.0, 0.0, 0.097])
    b.box(ins, bottom, top, (0.068, 0.043), "housing")
    b.box(ins, bottom + (0, 0.0215, 0.02), bottom + (0, 0.0215, 0.08), (0.05, 0.03), "accent")

    shaft = links["tool_main_link"]
    p_wrist = b.at_zero(3)[:3, 3]  # the wrist-pitch point
    shaft_top = b.at_zero(2)[:3, 3]  # the shaft adaptor under the housing
    b.cylinder(shaft, shaft_top, p_wrist, 0.0042, "shaft")
    b.box(shaft, shaft_top + (0.0042, 0, -0.03), shaft_top + (0.0042, 0, -0.01), (0.002, 0.004), "metal")

    wrist = links["tool_wrist_link"]
    T5 = b.at_zero(4)
    z5 = T5[:3, 2]
    b.cylinder(wrist, p_wrist - 0.0045 * z5, p_wrist + 0.0045 * z5, 0.0042, "metal")
    p_tool = b.at_zero(5)[:3, 3]
    b.box(wrist, p_wrist, p_tool, (0.003, 0.006), "metal")
    z6 = b.at_zero(5)[:3, 2]
    b.cylinder(links["tool_wrist_yaw_link"], p_tool - 0.003 * z6, p_tool + 0.003 * z6, 0.002, "metal")

    T_tool = b.at_zero(6)
    b.link("tool_point_link", T_tool)
    b.joint("tool_point", "fixed", "tool_wrist_yaw_link", "tool_point_link", _transform(m.R6_tool))
    # The jaw opening is one actuated joint on a massless link; the two jaws mimic ±half of it.
    b.link("jaw_link", T_tool)
    b.joint("jaw", "revolute", "tool_point_link", "jaw_link", np.eye(4), axis=(1, 0, 0), limits=m.jaw)
    z_tool = T_tool[:3, 2]
    y_tool = T_tool[:3, 1]
    for k, sign in ((1, 1.0), (2, -1.0)):
        jaw = b.link(f"jaw_{k}_link", T_tool)
        b.joint(f"jaw_mimic_{k}", "revolute", "tool_point_link", f"jaw_{k}_link", np.eye(4),
                axis=(1, 0, 0), limits=(-np.pi, np.pi), mimic=("jaw", 0.5 * sign))
        off = 0.0008 * sign * y_tool
        b.box(jaw, p_tool + off, p_tool + off + kin.JAW_LENGTH * z_tool, (0.0025, 0.0014), "metal")

    ET.indent(b.robot)
    header = ("<?xml version='1.0' encoding='utf-8'?>\n"
              "<!-- Generated by app/robot.py (baseplace urdf); do not edit by hand. -->\n")
    return header + ET.tostring(b.robot, encoding="unicode") + "\n"


def _add_parallelogram(b: _Builder) -> None:
    """Back and top links of the remote-centre parallelogram, as mimics of outer_pitch."""
    T_pitch = b.at_zero(1)
    lo, hi = b.model.q_min[1], b.model.q_max[1]
    # The back link pivots at PITCH_PIVOT with the same axis as outer_pitch.
    T_back = _transform(T_pitch[:3, :3], PITCH_PIVOT)
    back = b.link("pitch_back_link", T_back)
    T_yaw_back = np.linalg.inv(b.frames["outer_yaw_link"]) @ T_back
    b.joint("outer_pitch_back", "revolute", "outer_yaw_link", "pitch_back_link", T_yaw_back,
            axis=(0, 0, 1), limits=(lo, hi), mimic=("outer_pitch", 1.0))
    top_corner = PITCH_PIVOT + np.array([0.0, 0.0, PARALLELOGRAM_HEIGHT])
    b.box(back, PITCH_PIVOT, top_corner, (0.06, 0.045), "arm")
    # The top link counter-rotates so it stays parallel to the yaw axis.
    T_top = _transform(T_pitch[:3, :3], top_corner)
    top = b.link("pitch_top_link", T_top)
    b.joint("outer_pitch_top", "revolute", "pitch_back_link", "pitch_top_link",
            np.linalg.inv(T_back) @ T_top, axis=(0, 0, 1),
            limits=(-hi, -lo), mimic=("outer_pitch", -1.0))
    b.box(top, top_corner, (0.0, 0.0, PARALLELOGRAM_HEIGHT), (0.05, 0.04), "arm")


def write_urdf(path: Path = URDF_PATH) -> Path:
    return write_atomic(path, build_urdf())


def urdf_source(model: ArmModel | None = None):
    """What a URDF reader opens for the model: the shipped robots/psm.urdf for the default,
    else the built text as a file object (nothing is written to disk)."""
    if model is None or model.is_default:
        return URDF_PATH
    return io.BytesIO(_built(model).encode("utf-8"))


@functools.lru_cache(maxsize=8)
def _built(model: ArmModel) -> str:
    return build_urdf(model)


def load_urdf(path: Path = URDF_PATH, model: ArmModel | None = None):
    """The PSM as a yourdfpy.URDF (meshes are primitives, so nothing else to load): the file
    at path, or the model's when one is given."""
    import yourdfpy

    source = str(path) if model is None or model.is_default else urdf_source(model)
    return yourdfpy.URDF.load(source, build_collision_scene_graph=False, load_meshes=False)
