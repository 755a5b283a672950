"""The arm and its instrument as one value: :class:`ArmModel` (issue 35).

A dVRK PSM's kinematics is the arm file's three joints (outer yaw, outer pitch, insertion;
``share/kinematic/PSM.json`` or ``PSM_Si.json``) followed by the instrument file's three
(roll, wrist pitch, wrist yaw; ``share/tool/<NAME>_<MODEL>.json``) and the instrument's
``tooltip_offset``. Modified DH in the cisst convention: a revolute joint has
θ = theta + offset + q and d = D, a prismatic one θ = theta and d = D + offset + q; the
transform of row i is ``Rx(alpha) · Tx(A) · Rz(θ) · Tz(d)``.

The arms and every instrument of the dVRK's ``index.json`` are package data
(robots/dvrk_psm.json, read through app.resources). :meth:`ArmModel.from_dvrk` reads a lab's own
pair of files, in every spelling the dVRK has used. Only the standard wrist is modelled: the
closed-form inverse kinematics (app.kinematics.ik and the compiled kernels) needs it, and a
snake-like tool, the stapler or another DH shape is refused with a message that says why.
"""

from __future__ import annotations

import functools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.dvrk_catalogue import ModelError, catalogue, find_instrument

#: The usual tooltip_offset (a rotation, no translation): tool z runs down the jaws.
R_6_TOOL = ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0), (-1.0, 0.0, 0.0))
#: The standard chain's alpha and fixed θ (theta + offset of the revolute joints) [rad].
_ALPHA = (math.pi / 2, -math.pi / 2, math.pi / 2, 0.0, -math.pi / 2, -math.pi / 2)
_THETA = (math.pi / 2, -math.pi / 2, 0.0, 0.0, -math.pi / 2, -math.pi / 2)
_TYPES = ("revolute", "revolute", "prismatic", "revolute", "revolute", "revolute")
# The dVRK's files write π/2 as 1.5708 (3.7e-6 rad short): such angles are read as multiples
# of π/2, so that the chain is exactly the one the closed form solves.
_SNAP_RAD = 1e-4


@dataclass(frozen=True)
class DHRow:
    """One modified-DH row as the dVRK files give it (cisst convention): alpha [rad], A [m],
    theta [rad], D [m], offset [rad or m], type "revolute" | "prismatic", qmin/qmax [rad or m]."""

    alpha: float
    A: float
    theta: float
    D: float
    offset: float
    type: str
    qmin: float
    qmax: float

    @property
    def prismatic(self) -> bool:
        return self.type == "prismatic"

    @property
    def theta0(self) -> float:
        """θ at q = 0 [rad]."""
        return self.theta + (0.0 if self.prismatic else self.offset)

    @property
    def d0(self) -> float:
        """d at q = 0 [m]."""
        return self.D + (self.offset if self.prismatic else 0.0)


def _snap(v: float) -> float:
    k = round(v / (math.pi / 2))
    return k * math.pi / 2 if abs(v - k * math.pi / 2) < _SNAP_RAD else float(v)


def _column(field: str, dtype=np.float64):
    """A cached read-only (6,) array of one field of an ArmModel's DH rows."""
    return functools.cached_property(lambda self: _frozen([getattr(r, field) for r in self.rows], dtype))


@dataclass(frozen=True)
class ArmModel:
    """One arm with its instrument: what every score, replay and drawing of that arm is for.

    arm: "Classic", "Si" or a lab file's name; instrument: the model number ("400006") or the
    tool file's name; name: the instrument's name; generation: "Classic", "S" or ""; rows: the
    six DH rows (:class:`DHRow`); jaw (lo, hi) [rad]; R_6_tool: the tooltip rotation (3 × 3
    rows); source: where it came from ("catalogue" or the files). Frozen and hashable: a cache
    key, a study's job key and a Settings field all take it as it is.
    """

    arm: str
    instrument: str
    name: str
    generation: str
    rows: tuple[DHRow, ...]
    jaw: tuple[float, float]
    R_6_tool: tuple = R_6_TOOL
    source: str = "catalogue"

    def __post_init__(self):
        object.__setattr__(self, "rows", tuple(r if isinstance(r, DHRow) else DHRow(**r) for r in self.rows))
        object.__setattr__(self, "jaw", tuple(float(v) for v in self.jaw))
        object.__setattr__(self, "R_6_tool", tuple(tuple(float(v) for v in row) for row in self.R_6_tool))
        problem = self._problem()
        if problem:
            raise ModelError(f"{self.label}: {problem}")

    # ----------------------------------------------------------------- construction

    @classmethod
    def of(cls, arm_type: str = "classic", instrument: str | None = None) -> ArmModel:
        """A catalogue arm ("classic" or "si") with a catalogue instrument (model number or name;
        default: the large needle driver of a generation the arm takes, 400006 or 420006)."""
        arms, _ = catalogue()
        key = str(arm_type).strip().lower()
        if key not in arms:
            raise ModelError(f"arm type {arm_type!r}: expected one of {', '.join(arms)}")
        arm = arms[key]
        tool = find_instrument(instrument or ("400006" if "Classic" in arm.fits else "420006"), key)
        if tool.refusal():
            raise ModelError(tool.refusal())
        if tool.generation not in arm.fits:
            raise ModelError(f"{tool.label} is a {tool.family} instrument: it does not fit the {arm.name} arm "
                             f"(the {arm.name} takes {' and '.join(arm.fits)} instruments)")
        h = math.pi / 2
        rows = (DHRow(h, 0.0, 0.0, 0.0, h, "revolute", *arm.yaw),
                DHRow(-h, 0.0, 0.0, 0.0, -h, "revolute", *arm.pitch),
                DHRow(h, 0.0, 0.0, 0.0, arm.insertion_offset, "prismatic", *arm.insertion),
                DHRow(0.0, 0.0, 0.0, tool.roll_d, 0.0, "revolute", *tool.roll),
                DHRow(-h, 0.0, 0.0, 0.0, -h, "revolute", *tool.pitch),
                DHRow(-h, tool.wrist_a, 0.0, 0.0, -h, "revolute", *tool.yaw))
        return cls(arm.name, tool.model, tool.names[0], tool.generation, rows, tool.jaw)

    @classmethod
    def classic(cls, instrument: str | None = None) -> ArmModel:
        """The Classic PSM, with the Classic large needle driver 400006 unless told."""
        return cls.of("classic", instrument)

    @classmethod
    def si(cls, instrument: str | None = None) -> ArmModel:
        """The Si PSM, with the S/Si large needle driver 420006 unless told."""
        return cls.of("si", instrument)

    @classmethod
    def from_dvrk(cls, arm_json, tool_json, names: tuple[str, str] | None = None) -> ArmModel:
        """The model of a lab's own files: the arm's (joints 1–3; ``PSM.json``, ``psm.json``,
        ``PSM_Si.json`` …) and the instrument's (joints 4–6, jaw, ``tooltip_offset``). Each a path,
        JSON text (comments allowed, as the dVRK writes them) or a parsed dict. Reads
        ``"DH": {"joints": …}`` and 2019's ``"DH": {"links": …}``, ``tooltip_offset`` and
        ``tooltip-offset``. names: the files' names where they are given as text or dicts (an
        upload). Raises :class:`ModelError` naming the file and what is wrong."""
        arm_name, arm = _read_dvrk(arm_json, names[0] if names else "arm file")
        tool_name, tool = _read_dvrk(tool_json, names[1] if names else "instrument file")
        arm_rows = _rows(arm, arm_name)
        tool_rows = _rows(tool, tool_name)
        if len(arm_rows) < 3:
            raise ModelError(f"{arm_name}: an arm file gives the first 3 joints; it has {len(arm_rows)}")
        if tool.get("snake-like") or len(tool_rows) != 3:
            raise ModelError(f"{tool_name}: {len(tool_rows)} wrist joints"
                             + (" (a snake-like instrument)" if tool.get("snake-like") else "")
                             + ": baseplace's closed-form inverse kinematics covers the standard three-joint wrist")
        offset = tool.get("tooltip_offset", tool.get("tooltip-offset"))
        R = R_6_TOOL
        if offset is not None:
            T = np.asarray(offset, dtype=float)
            if T.shape != (4, 4):
                raise ModelError(f"{tool_name}: tooltip_offset must be a 4 × 4 matrix, got shape {T.shape}")
            if np.abs(T[:3, 3]).max() > 1e-9:
                raise ModelError(f"{tool_name}: tooltip_offset translates the tool point by {T[:3, 3].tolist()} m: "
                                 "baseplace's closed-form inverse kinematics covers the standard wrist only")
            R = tuple(tuple(float(v) for v in row) for row in T[:3, :3])
        jaw = tool.get("jaw", {})
        number = re.search(r"\d{6}", tool_name)
        known = None
        if number:
            try:
                known = find_instrument(number[0])
            except ModelError:
                known = None
        rows = tuple(arm_rows[:3]) + tuple(tool_rows)
        arms, _ = catalogue()
        arm_label = next((a.name for a in arms.values() if math.isclose(rows[2].offset, a.insertion_offset,
                                                                       abs_tol=1e-9)), Path(arm_name).stem)
        try:
            return cls(arm_label, known.model if known else Path(tool_name).stem,
                       known.names[0] if known else Path(tool_name).stem, known.generation if known else "",
                       rows, (float(jaw.get("qmin", 0.0)), float(jaw.get("qmax", 0.0))), R,
                       source=f"{arm_name} + {tool_name}")
        except ModelError as exc:
            raise ModelError(f"{arm_name} + {tool_name}: {exc}") from None

    # ----------------------------------------------------------------- checks

    def _problem(self) -> str | None:
        """Why the closed form cannot solve this chain, or None."""
        if len(self.rows) != 6:
            return f"{len(self.rows)} joints: the closed form solves 6 (3 of the arm, 3 of a standard wrist)"
        for i, (r, t) in enumerate(zip(self.rows, _TYPES)):
            if r.type != t:
                return f"joint {i + 1} is {r.type}, the standard chain's is {t}"
            if not (math.isfinite(r.qmin) and math.isfinite(r.qmax)) or r.qmin >= r.qmax:
                return f"joint {i + 1}: limits [{r.qmin}, {r.qmax}] are not finite with qmin < qmax"
        for i, r in enumerate(self.rows):
            if not math.isclose(r.alpha, _ALPHA[i], abs_tol=1e-12):
                return f"joint {i + 1}: alpha {r.alpha:.6g}, the standard chain's is {_ALPHA[i]:.6g}"
            if i != 2 and not math.isclose(r.theta0, _THETA[i], abs_tol=1e-12):
                return (f"joint {i + 1}: theta + offset {r.theta0:.6g}, the standard chain's is {_THETA[i]:.6g}"
                        + (" (the stapler's roll theta)" if i == 3 else ""))
            if i == 2 and r.theta != 0.0:
                return f"joint 3: theta {r.theta:.6g}, the standard chain's is 0"
            if (r.A != 0.0) != (i == 5):
                return f"joint {i + 1}: A {r.A:.6g} m; the standard chain has A only on the wrist yaw"
            if i in (0, 1, 4, 5) and r.d0 != 0.0:
                return f"joint {i + 1}: D {r.d0:.6g} m, the standard chain's is 0"
        if self.rows[5].A <= 0:
            return f"wrist A {self.rows[5].A} m: the closed form needs a wrist length > 0"
        if np.abs(np.asarray(self.R_6_tool) - np.asarray(R_6_TOOL)).max() > 1e-9:
            return "its tooltip_offset rotation is not the standard wrist's [[0,-1,0],[0,0,1],[-1,0,0]]"
        return None

    # ----------------------------------------------------------------- derived values

    @property
    def label(self) -> str:
        """What every output names: "Classic PSM + LARGE_NEEDLE_DRIVER 400006"."""
        return f"{self.arm} PSM + {self.name} {self.instrument}" if self.name != self.instrument \
            else f"{self.arm} PSM + {self.instrument}"

    @property
    def is_default(self) -> bool:
        return self == default()

    # The rows' fields as read-only (6,) arrays, for the vectorised kinematics.
    alpha = _column("alpha")  # [rad]
    a = _column("A")  # [m]
    theta0 = _column("theta0")  # θ at q = 0 [rad]
    d0 = _column("d0")  # d at q = 0 [m]
    prismatic = _column("prismatic", bool)
    q_min = _column("qmin")  # [rad, rad, m, rad, rad, rad]
    q_max = _column("qmax")

    @functools.cached_property
    def q_mid(self) -> np.ndarray:
        return _frozen(0.5 * (self.q_min + self.q_max))

    @functools.cached_property
    def q_half_range(self) -> np.ndarray:
        return _frozen(0.5 * (self.q_max - self.q_min))

    @functools.cached_property
    def R6_tool(self) -> np.ndarray:
        return _frozen(self.R_6_tool)

    @property
    def wrist_length(self) -> float:
        """Distance between the wrist-pitch and wrist-yaw axes [m] (the wrist's A)."""
        return float(self.rows[5].A)

    @property
    def shaft_offset(self) -> float:
        """The wrist-pitch point sits at r = q3 − shaft_offset from the RCM along the shaft [m]:
        minus (the arm's insertion offset + the instrument's roll D)."""
        return float(-(self.rows[2].d0 + self.rows[3].d0))

    @functools.cached_property
    def kernel(self) -> np.ndarray:
        """The model as the compiled kernels take it (app._score_kernels, one array so that one compile
        serves every model): [wrist length, shaft offset, q_min (6), q_max (6), q_mid (6),
        half range (6)], float64 (26,)."""
        return _frozen(np.concatenate([[self.wrist_length, self.shaft_offset], self.q_min, self.q_max,
                                       self.q_mid, self.q_half_range]))

    def geometry(self) -> tuple[float, float]:
        """What the pose of the tool point depends on: (shaft offset, wrist length) [m]."""
        return round(self.shaft_offset, 9), round(self.wrist_length, 9)

    def to_dict(self) -> dict:
        return {"arm": self.arm, "instrument": self.instrument, "name": self.name, "generation": self.generation,
                "label": self.label, "source": self.source,
                "rows": [{k: getattr(r, k) for k in ("alpha", "A", "theta", "D", "offset", "type", "qmin", "qmax")}
                         for r in self.rows],
                "jaw": list(self.jaw), "R_6_tool": [list(r) for r in self.R_6_tool]}

    @classmethod
    def from_dict(cls, d) -> ArmModel:
        if isinstance(d, ArmModel):
            return d
        if not isinstance(d, dict):
            raise ModelError(f"an arm model must be an object, got {type(d).__name__}")
        if "rows" not in d:  # the short form: {"arm": "si", "instrument": "420006"}
            return cls.of(d.get("arm", "classic"), d.get("instrument"))
        try:
            return cls(d["arm"], d["instrument"], d["name"], d.get("generation", ""),
                       tuple(DHRow(**r) for r in d["rows"]), tuple(d["jaw"]), tuple(map(tuple, d["R_6_tool"])),
                       d.get("source", "catalogue"))
        except (KeyError, TypeError) as exc:
            raise ModelError(f"arm model: bad or missing field ({exc})") from None


def _frozen(values, dtype=np.float64) -> np.ndarray:
    out = np.array(values, dtype=dtype)
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=1)
def default() -> ArmModel:
    """The Classic PSM with the Classic large needle driver 400006: the paper's robot."""
    return ArmModel.classic()


def standard_models() -> list[ArmModel]:
    """Every catalogue arm with every standard-wrist instrument that fits it."""
    arms, tools = catalogue()
    return [ArmModel.of(a.key, t.model) for a in arms.values() for t in tools
            if t.wrist == "standard" and t.generation in a.fits]


def candidates(arm_type: str | None = None) -> list[ArmModel]:
    """One model per distinct tool-point geometry (shaft offset, wrist length), over the arms
    (or the one arm type given): what a recording's motion can tell apart. The first instrument of
    each geometry in model-number order, the large needle drivers first."""
    out: dict = {}
    order = sorted(standard_models(), key=lambda m: (m.instrument not in ("400006", "420006"), m.instrument))
    for m in order:
        if arm_type is not None and m.arm.lower() != arm_type:
            continue
        out.setdefault(m.geometry(), m)
    return list(out.values())


def strip_comments(text: str) -> str:
    """JSON with the dVRK's // and /* */ comments → JSON (strings kept as they are)."""
    out, i, n, in_string = [], 0, len(text), False
    while i < n:
        c = text[i]
        if in_string:
            out.append(c)
            if c == "\\" and i + 1 < n:
                out.append(text[i + 1])
                i += 2
                continue
            in_string = c != '"'
            i += 1
        elif c == '"':
            in_string = True
            out.append(c)
            i += 1
        elif text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            i = n if j < 0 else j + 2
        else:
            out.append(c)
            i += 1
    return "".join(out)


def _read_dvrk(source, what: str) -> tuple[str, dict]:
    """(its name, the parsed object) of a dVRK JSON file given as a path, text or dict."""
    if isinstance(source, dict):
        return what, source
    if isinstance(source, Path) or (isinstance(source, str) and not source.lstrip().startswith(("{", "/"))):
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ModelError(f"{what} {path}: cannot be read ({exc.strerror or exc})") from None
        name = path.name
    else:
        text, name = str(source), what
    try:
        data = json.loads(strip_comments(text))
    except json.JSONDecodeError as exc:
        raise ModelError(f"{name}: not JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})") from None
    if not isinstance(data, dict):
        raise ModelError(f"{name}: a dVRK {what} is a JSON object")
    return name, data


def _rows(data: dict, name: str) -> list[DHRow]:
    dh = data.get("DH")
    if not isinstance(dh, dict):
        raise ModelError(f"{name}: no \"DH\" object (a dVRK kinematic or tool file has one)")
    joints = dh.get("joints", dh.get("links"))
    if not isinstance(joints, list) or not joints:
        raise ModelError(f"{name}: \"DH\" has no \"joints\" (or 2019's \"links\") list")
    rows = []
    for k, j in enumerate(joints):
        where = f"{name}: DH joint {k + 1}"
        if not isinstance(j, dict):
            raise ModelError(f"{where} is not an object")
        convention = j.get("convention", dh.get("convention", "modified"))
        if convention != "modified":
            raise ModelError(f"{where}: convention {convention!r}; baseplace reads modified DH")
        try:
            values = {key: float(j.get(key, 0.0)) for key in ("alpha", "A", "theta", "D", "offset")}
            qmin, qmax = float(j["qmin"]), float(j["qmax"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"{where}: a missing or non-numeric value ({exc})") from None
        kind = j.get("type", "revolute")
        if kind not in ("revolute", "prismatic"):
            raise ModelError(f"{where}: type {kind!r} (expected revolute or prismatic)")
        for key in ("alpha", "theta"):
            values[key] = _snap(values[key])
        if kind == "revolute":
            values["offset"] = _snap(values["offset"])
        rows.append(DHRow(values["alpha"], values["A"], values["theta"], values["D"], values["offset"], kind,
                          qmin, qmax))
    return rows
