"""What a recording says of its arms and instruments, and the model each arm is scored with.

A dVRK bag's ``tool_type`` (``LARGE_NEEDLE_DRIVER:420006[12..]``; 2.0 wrote
``LARGE_NEEDLE_DRIVER_420006``) names the instrument; the arm's generation is not on ROS, but
its joint values beyond the Classic PSM's limits mean an Si arm, and fk(measured_js) against
local/measured_cp tells the tool point's geometry (shaft and wrist lengths) apart. :func:`choose`
puts these together into one app.arm_model.ArmModel per arm, with notes and warnings that say
what fits, never only that ours is not theirs.
"""

from __future__ import annotations

import re

import numpy as np

from app import arm_model, dvrk_catalogue
from app import kinematics as kin
from app.arm_model import ArmModel
from app.dvrk_catalogue import ModelError

#: The model check: fk(measured_js) and local/measured_cp agree to this (99th percentile).
MODEL_TOLERANCE_M = 0.001
MODEL_TOLERANCE_DEG = 1.0
CHECK_SAMPLES = 20_000  # the model check's percentiles, over this many samples at most
_LIMIT_SLACK = 1e-3  # joint values this far beyond a limit [rad, m] are beyond it (not encoder noise)


def model_number(name: str) -> str:
    """The model number in a ``tool_type`` value; "" when it names none."""
    m = re.search(r"(\d{6})", name)
    return m[1] if m else ""


def lines(arm: str, tools: list) -> tuple[list[str], list[str]]:
    """(notes, warnings) of the instruments an arm held, tools = [(from t [s], name)]: a note of
    them, and a warning for a change mid-recording."""
    names = list(dict.fromkeys(name for _, name in tools))
    notes = [f"{arm} arm: instrument{'s' * (len(names) > 1)} (tool_type) "
             + ", ".join(f"{name} from {t0:.1f} s" for t0, name in tools)]
    warnings = []
    if len(tools) > 1:
        warnings.append(f"{arm} arm: the instrument changes mid-recording (" + "; ".join(
            f"at {t0:.1f} s to {name}" for t0, name in tools[1:]) + "): --split-at-setup-change reads one segment "
                        "per instrument")
    return notes, warnings


def fit(q: np.ndarray, T_local: np.ndarray, model: ArmModel) -> tuple[float, float, float, float]:
    """How fk(q) of a model matches the recorded local poses (n, 4, 4): (median mm, median °,
    99th percentile mm, 99th percentile °)."""
    T_fk = kin.fk(q, model)
    dp = np.linalg.norm(T_fk[:, :3, 3] - T_local[:, :3, 3], axis=1) * 1000
    R = np.einsum("nji,njk->nik", T_fk[:, :3, :3], T_local[:, :3, :3])
    dr = np.degrees(np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)))
    return float(np.median(dp)), float(np.median(dr)), float(np.percentile(dp, 99)), float(np.percentile(dr, 99))


def _fits(f) -> bool:
    return f[2] <= MODEL_TOLERANCE_M * 1000 and f[3] <= MODEL_TOLERANCE_DEG


def geometry_words(m: ArmModel) -> str:
    """What a fit tells: "an S/Si instrument (0.4670 m roll D, 9.1 mm wrist) on the Classic arm"."""
    kind = "a Classic instrument" if m.generation == "Classic" else "an S/Si instrument" if m.generation \
        else "an instrument"
    return f"{kind} ({m.rows[3].d0:.4f} m roll D, {m.wrist_length * 1000:.1f} mm wrist) on the {m.arm} arm"


def beyond_classic(q: np.ndarray | None) -> str:
    """Where joint values (n, 6) go beyond the Classic PSM's arm limits, in words, or ""."""
    if q is None or not len(q):
        return ""
    classic = ArmModel.classic()
    out = []
    for j, name in enumerate(("yaw", "pitch", "insertion")):
        lo, hi = float(q[:, j].min()), float(q[:, j].max())
        unit = "m" if j == 2 else "rad"
        if hi > classic.q_max[j] + _LIMIT_SLACK:
            out.append(f"{name} up to {hi:.3f} {unit} (Classic ≤ {classic.q_max[j]:g})")
        if lo < classic.q_min[j] - _LIMIT_SLACK:
            out.append(f"{name} down to {lo:.3f} {unit} (Classic ≥ {classic.q_min[j]:g})")
    return ", ".join(out)


def choose(arm: str, tools: list, q: np.ndarray | None, T_local: np.ndarray | None,
           forced: ArmModel | None = None) -> tuple[ArmModel, list[str], list[str]]:
    """The model an arm of a bag is scored with, and (notes, warnings) saying why.

    tools: [(from t [s], tool_type)] (the first names the instrument); q (n, 6) measured_js or
    None; T_local (n, 4, 4) local/measured_cp or None (the caller thins both to CHECK_SAMPLES:
    the whole recording's poses need not be held);
    forced: the user's model (--instrument, --arm-type, --dvrk-config), which always wins and is
    still checked. Otherwise: the arm type from the joint values (beyond the Classic limits: the
    Si), the instrument from tool_type, and where local poses are recorded the catalogue geometry
    that fits them, arm and instrument both.
    """
    notes, warnings = [], []
    over = beyond_classic(q)
    arm_types = ("si",) if over else ("classic", "si")
    if over:
        notes.append(f"{arm} arm: joint values beyond the Classic PSM's limits ({over}): an Si arm")
    named = None
    if tools:
        number = model_number(tools[0][1])
        try:
            named = dvrk_catalogue.find_instrument(number) if number else None
        except ModelError:
            named = None
        if named is None:
            warnings.append(f"{arm} arm: tool_type {tools[0][1]!r} names no instrument of the dVRK's list; the "
                            "instrument is taken from the recorded motion or the default")
        elif named.refusal():
            warnings.append(f"{arm} arm: {named.refusal()}; it is scored as a standard-wrist instrument of the "
                            "same shaft, which its wrist is not")
            named = dvrk_catalogue.find_instrument("420006" if named.generation != "Classic" else "400006")
    fits = None if q is None or T_local is None else {m: fit(q, T_local, m) for m in _candidates(arm_types, named)}
    if forced is not None:
        model, why = forced, "as given"
    elif named is not None:
        options = [ArmModel.of(a, named.model) for a in arm_types
                   if named.generation in dvrk_catalogue.catalogue()[0][a].fits]
        if not options:  # a Classic instrument with joint values only the Si reaches
            options = [ArmModel.classic(named.model)]
            warnings.append(f"{arm} arm: {named.label} is a Classic instrument, which does not fit the Si arm, "
                            f"but the joint values go beyond the Classic PSM's limits ({over})")
        if fits is not None:
            options.sort(key=lambda m: fits[m][2])
        model, why = options[0], f"tool_type {tools[0][1]!r}"
    elif fits:
        model = min(fits, key=lambda m: fits[m][2])
        why = "the recorded motion (no tool_type)"
        if not _fits(fits[model]):
            model = ArmModel.si() if over else arm_model.default()
    else:
        model = ArmModel.si() if over else arm_model.default()
        why = ("the joint values (no tool_type, no local poses to tell the instrument)" if over
               else "the default (no tool_type, no local poses to tell the arm or instrument)")
    if q is not None and T_local is not None:
        f = fits[model] if model in fits else fit(q, T_local, model)
        text = (f"{arm} arm: scored as {model.label} ({why}); fk(measured_js) against local/measured_cp: "
                f"{f[0]:.2f} mm / {f[1]:.2f}° median, {f[2]:.2f} mm / {f[3]:.2f}° 99th percentile")
        if _fits(f):
            if why.startswith("the recorded motion"):
                text += f": the recorded motion fits {geometry_words(model)}"
                if model.geometry() == ArmModel.si().geometry() and model.arm == "Classic":
                    text += " (an Si arm with an S/Si instrument has the same geometry: give --arm-type si if so)"
            notes.append(text)
        else:
            best = min(fits, key=lambda m: fits[m][2]) if fits else None
            tail = (f"; the recorded motion fits {geometry_words(best)} to {fits[best][2]:.2f} mm "
                    f"(e.g. {best.label}): give --instrument {best.instrument}"
                    + (" --arm-type si" if best.arm == "Si" else "") + " to score with it"
                    if best is not None and _fits(fits[best]) else
                    "; no instrument of the dVRK's list fits it either: another tool-point convention or other "
                    "kinematics, and the scores do not describe this arm")
            warnings.append(text + f": more than {MODEL_TOLERANCE_M * 1000:g} mm / {MODEL_TOLERANCE_DEG:g}°" + tail)
    else:
        notes.append(f"{arm} arm: scored as {model.label} ({why})")
    if over and model.arm == "Classic":
        warnings.append(f"{arm} arm: scored as {model.label}, but its joint values go beyond the Classic PSM's "
                        f"limits ({over}): an Si arm's motion is not reachable on the Classic model")
    return model, notes, warnings


def for_segment(arm: str, tools: list, model: ArmModel) -> tuple[ArmModel, list[str]]:
    """A segment's model where the instrument changed mid-recording: the recording's arm with the
    segment's instrument (its first tool_type), or the recording's model where that names none of
    the list, or one that does not fit the arm; and a note saying which."""
    try:
        number = model_number(tools[0][1]) if tools else None
        tool = dvrk_catalogue.find_instrument(number) if number else None
    except ModelError:
        tool = None
    if tool is None or tool.model == model.instrument or not model.generation:
        return model, []
    try:
        m = ArmModel.of(model.arm.lower(), tool.model)
    except ModelError as exc:
        return model, [f"{arm} arm: {exc}; this segment is scored as {model.label}"]
    return m, [f"{arm} arm: this segment scored as {m.label} (tool_type {tools[0][1]!r})"]


def _candidates(arm_types, named) -> list[ArmModel]:
    """The models a fit compares: the named instrument on each arm it fits, else one per distinct
    catalogue geometry of those arms."""
    arms = dvrk_catalogue.catalogue()[0]
    if named is not None:
        out = [ArmModel.of(a, named.model) for a in arm_types if named.generation in arms[a].fits]
        return out + [m for m in arm_model.candidates() if m.geometry() not in {o.geometry() for o in out}]
    return [m for a in arm_types for m in arm_model.candidates(a)]
