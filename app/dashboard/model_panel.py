"""The dashboard's "Arm and instrument" panel: for each arm its PSM (Classic or Si) and its
instrument from the dVRK's list, or the lab's own pair of dVRK JSON files uploaded one after the
other. A recording that says which it had (a ROS bag: app.logs.instruments.choose) sets them when
it is chosen; any change submits the view, which rescores and redraws like any other control.
"""

from __future__ import annotations

import json
import logging

from app import arm_model, dvrk_catalogue, logs
from app.arm_model import ArmModel
from app.dvrk_catalogue import ModelError

log = logging.getLogger("baseplace.dashboard")

ARM_TYPES = {"Classic": "classic", "Si": "si"}
FROM_FILES = "the uploaded dVRK files"
MAX_JSON_BYTES = 1 << 20  # a dVRK kinematic or tool file is a few kB


def instrument_label(tool: dvrk_catalogue.Instrument) -> str:
    """A dropdown entry: "420006 LARGE_NEEDLE_DRIVER (S/Si)"."""
    return f"{tool.model} {tool.names[0]} ({tool.family})"


def instrument_options(arm_type: str, uploaded: bool = False) -> tuple[str, ...]:
    """The standard-wrist instruments that fit an arm type ("classic", "si"), and the uploaded files."""
    arms, tools = dvrk_catalogue.catalogue()
    out = tuple(instrument_label(t) for t in tools if t.wrist == "standard" and t.generation in arms[arm_type].fits)
    return out + ((FROM_FILES,) if uploaded else ())


class ModelPanel:
    """GUI folder "Arm and instrument", for one Dashboard."""

    def __init__(self, dash):
        self.dash = dash
        gui = dash.server.gui
        self.files: dict = {arm: {} for arm in logs.ARMS}  # arm → {"arm" | "tool": (file name, parsed JSON)}
        self.uploaded: dict = {}  # arm → the ArmModel of its uploaded files
        self.g_type, self.g_tool, self.g_upload = {}, {}, {}
        with gui.add_folder("Arm and instrument", expand_by_default=False):
            for arm in logs.ARMS:
                m = dash.view.model(arm)
                key = m.arm.lower() if m.arm.lower() in ARM_TYPES.values() else "classic"
                self.g_type[arm] = gui.add_dropdown(f"{arm} PSM", options=tuple(ARM_TYPES),
                                                    initial_value=next(k for k, v in ARM_TYPES.items() if v == key))
                self.g_tool[arm] = gui.add_dropdown(f"{arm} instrument", options=instrument_options(key),
                                                    initial_value=self._label(m))
                self.g_upload[arm] = gui.add_upload_button(
                    f"{arm}: dVRK JSON…", hint="the lab's own files, one after the other: the arm's kinematic file "
                                               "(PSM.json, PSM_Si.json, psm.json …) and the instrument's tool file")
            self.g_status = gui.add_markdown(self._status())
        dash.controls.g_recording.on_update(
            lambda _: self.show(dash.session.recorded_models(dash.controls.g_recording.value)))
        for arm in logs.ARMS:
            self.g_type[arm].on_update(lambda _, arm=arm: self._type_changed(arm))
            self.g_tool[arm].on_update(lambda _: self._changed())
            self.g_upload[arm].on_upload(
                lambda event, arm=arm: self.add_file(arm, self.g_upload[arm].value.name,
                                                     self.g_upload[arm].value.content, event.client))

    @staticmethod
    def _label(m: ArmModel) -> str:
        try:
            return instrument_label(dvrk_catalogue.find_instrument(m.instrument))
        except ModelError:
            return FROM_FILES

    def model(self, arm: str) -> ArmModel:
        """The arm's model as the controls say it."""
        value = self.g_tool[arm].value
        if value == FROM_FILES and arm in self.uploaded:
            return self.uploaded[arm]
        arm_type = ARM_TYPES[self.g_type[arm].value]
        try:
            return ArmModel.of(arm_type, value.split()[0])
        except ModelError:  # a moment between the two dropdowns' updates: the arm's own default
            return ArmModel.of(arm_type)

    def read(self) -> dict:
        """The View fields of this panel."""
        return {"arm_models": tuple((arm, m) for arm in logs.ARMS if not (m := self.model(arm)).is_default)}

    def show(self, models: tuple) -> None:
        """Set the controls to a recording's models ((arm, ArmModel), …; an arm left out: the
        default), each change submitting the view as a hand would."""
        given = dict(models)
        for arm in logs.ARMS:
            m = given.get(arm) or arm_model.default()
            if m.arm.lower() not in ARM_TYPES.values() or self._label(m) == FROM_FILES:
                continue  # a lab file's model is shown as the files' once uploaded, not set from here
            key = m.arm.lower()
            self.g_tool[arm].options = instrument_options(key, arm in self.uploaded)
            self.g_type[arm].value = next(k for k, v in ARM_TYPES.items() if v == key)
            self.g_tool[arm].value = self._label(m)
        self.g_status.content = self._status(given)

    def _type_changed(self, arm: str) -> None:
        key = ARM_TYPES[self.g_type[arm].value]
        options = instrument_options(key, arm in self.uploaded)
        keep = self.g_tool[arm].value if self.g_tool[arm].value in options else self._label(ArmModel.of(key))
        self.g_tool[arm].options = options
        self.g_tool[arm].value = keep
        self._changed()

    def _changed(self) -> None:
        self.g_status.content = self._status(dict(self.read()["arm_models"]))
        self.dash.submit_view()

    def add_file(self, arm: str, name: str, content: bytes, client=None) -> None:
        """A dVRK JSON file uploaded for an arm (the upload button's, told apart by its prismatic
        joint: the arm's kinematic file, else the tool's); with both, the arm's model is theirs
        and chosen. A file that cannot be used is named in a notification, and nothing changes."""
        try:
            if len(content) > MAX_JSON_BYTES:
                raise ModelError(f"{name}: {len(content):,} bytes; a dVRK JSON file is a few kB")
            try:
                data = json.loads(arm_model.strip_comments(content.decode("utf-8", errors="replace")))
            except ValueError as exc:
                raise ModelError(f"{name}: not JSON ({exc})") from None
            dh = data.get("DH") if isinstance(data, dict) else None
            joints = dh.get("joints", dh.get("links")) if isinstance(dh, dict) else None
            if not isinstance(joints, list):
                raise ModelError(f"{name}: no \"DH\" joints: not a dVRK kinematic or tool file")
            kind = "arm" if any(isinstance(j, dict) and j.get("type") == "prismatic" for j in joints) else "tool"
            self.files[arm][kind] = (name, data)
            if set(self.files[arm]) == {"arm", "tool"}:
                (arm_name, arm_data), (tool_name, tool_data) = self.files[arm]["arm"], self.files[arm]["tool"]
                try:
                    m = self.uploaded[arm] = ArmModel.from_dvrk(arm_data, tool_data, names=(arm_name, tool_name))
                except ModelError:
                    del self.files[arm][kind]  # the pair stays the last good one's
                    raise
                self.g_tool[arm].options = instrument_options(ARM_TYPES[self.g_type[arm].value], True)
                self.g_tool[arm].value = FROM_FILES
                self.dash.notify("Arm and instrument", f"{arm} arm: {m.label} from {m.source}", client=client)
            else:
                missing = "the instrument's tool file" if kind == "arm" else "the arm's kinematic file"
                self.dash.notify("Arm and instrument", f"{arm} arm: {name} read as the {kind} file; now "
                                 f"upload {missing}", client=client)
        except ModelError as exc:
            self.dash.notify("Could not use the dVRK file", str(exc), error=True, client=client)
            log.warning("dVRK file refused: %s", exc)
        self.g_status.content = self._status(dict(self.read()["arm_models"]))

    def _status(self, models: dict | None = None) -> str:
        models = models if models is not None else dict(self.dash.view.arm_models)
        return "Scored for: " + "; ".join(
            f"**{arm}** {(models.get(arm) or arm_model.default()).label}" for arm in logs.ARMS) + "."
