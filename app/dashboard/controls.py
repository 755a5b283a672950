"""The dashboard's controls: the Data, Working pattern, Placement, Optimise and Score maps
folders, and the View they say. The handles live here; the dashboard wires their callbacks,
each of which only submits work or asks for a redraw.
"""

from __future__ import annotations

import math

import numpy as np
import viser

from app import logs
from app.dashboard.recordings import AS_LOADED, MAX_UPLOAD_BYTES
from app.dashboard.views import BUDGETS, View
from app.settings import Settings
from app.workspace import WEIGHTINGS

FRAME_CHOICES = (AS_LOADED, "world", "camera", "auto", "custom")
ROBOTS_AT = ("recorded set-up", "range centre", "custom")
CENTRE_LIMIT_M = 0.5  # the workspace centre, each axis within ± this [m] of the world origin
#: Custom frame: the rotation that brings the chosen log axis up (rotation spec, app.frames).
UP_AXES = {"+z": "", "-z": "x=180,", "+x": "y=-90,", "-x": "y=90,", "+y": "x=90,", "-y": "x=-90,"}


class Controls:
    """The GUI handles of the main folders."""

    def __init__(self, gui, view: View, recordings: list[str], robots_at: str = "range centre"):
        """Build the folders on ``gui`` (viser's GUI API) with the controls at ``view``;
        recordings: the names to choose from; robots_at: where the view's bases come from (ROBOTS_AT)."""
        gui.configure_theme(control_width="large")
        s = Settings()
        with gui.add_folder("Data"):
            self.g_recording = gui.add_dropdown(
                "Recording", options=recordings, initial_value=view.recording
            )
            self.g_arm = gui.add_dropdown("Arm", options=("both", "left", "right"), initial_value="both")
            self.g_upload = gui.add_upload_button(
                "Load recording…", hint=f"baseplace CSV, dVRK CSV, JIGSAWS .txt or a ROS bag file (.mcap, .db3, .bag), "
                                        f"up to {MAX_UPLOAD_BYTES // 2**20} MB")
            self.g_frame = gui.add_dropdown("Recording frame", options=FRAME_CHOICES, initial_value=AS_LOADED,
                                            hint="as loaded: the file's mark (world) or auto; camera: endoscope "
                                                 "frame, up = −z; custom: the log axis that points up, then a yaw")
            self.g_up_axis = gui.add_dropdown("Custom: log axis pointing up", options=tuple(UP_AXES),
                                              initial_value="+z", disabled=True)
            self.g_yaw = gui.add_slider("Custom: yaw about up [°]", -180.0, 180.0, 0.5, 0.0, disabled=True)
            self.g_frame_note = gui.add_markdown("")
            self.g_status = gui.add_markdown("Starting…")
            self.g_scene = gui.add_markdown("")
            self.g_progress = gui.add_progress_bar(0.0, animated=False)
        with gui.add_folder("Working pattern"):
            self.g_alpha = gui.add_slider("α (unvisited weight)", 0.0, 1.0, 0.01, view.alpha)
            self.g_weighting = gui.add_dropdown("Weighting", options=WEIGHTINGS, initial_value=view.weighting,
                                                hint="voxel: each visited representative pose counts 1 (the "
                                                     "paper); time: by its share of the recording's time")
            self.g_size = [gui.add_slider(f"Workspace {a} [m]", 0.02, 0.4, 0.01, v)
                           for a, v in zip("xyz", view.workspace_size)]
            self.g_voxel = gui.add_slider("Voxel [m]", 0.005, 0.05, 0.005, view.voxel)
            self.g_center = gui.add_vector3("Workspace centre [m]", view.workspace_center, step=0.005,
                                            min=(-CENTRE_LIMIT_M,) * 3, max=(CENTRE_LIMIT_M,) * 3)
            self.g_show_unvisited = gui.add_checkbox("Show unvisited voxels", False)
            self.g_show_arrows = gui.add_checkbox("Show orientation arrows", True)
            self.g_pose_rank = gui.add_slider("Robot pose (rank by visits)", 0, 50, 1, 0)
            self.g_legend = gui.add_html("")
            self.g_voxel_info = gui.add_markdown("Click a voxel of the heat map for its visits, clusters and scores.")
        with gui.add_folder("Placement"):
            self.g_base_z = gui.add_slider("Base height [m]", 0.05, 0.30, 0.005, view.base_z)
            self.g_base = {}
            self.g_theta_slice = {}
            for arm in logs.ARMS:
                r = s.ranges[arm]
                x, y, t = view.bases[arm]
                # In cm and degrees at the results' precision (0.1 cm, 0.1°); the View holds metres.
                self.g_base[arm] = (
                    gui.add_slider(f"{arm} X [cm]", _cm(r.x[0]), _cm(r.x[1]), 0.1, _cm(x)),
                    gui.add_slider(f"{arm} Y [cm]", _cm(r.y[0]), _cm(r.y[1]), 0.1, _cm(y)),
                    gui.add_slider(f"{arm} Θ [°]", r.theta_deg[0], r.theta_deg[1], 0.1, round(t, 1)),
                )
                self.g_theta_slice[arm] = gui.add_slider(f"{arm} map Θ [°]", r.theta_deg[0], r.theta_deg[1], 0.5, t)
            self.g_robots_at = gui.add_dropdown("Robots at", options=ROBOTS_AT, initial_value=robots_at,
                                                hint="sets the base sliders: the recording's own set-up (a ROS bag "
                                                     "that records it), the middle of each arm's range, or as set")
            self.g_scores = gui.add_markdown("")
        with gui.add_folder("Optimise"):
            self.g_recommendation = gui.add_markdown("No recommendation yet: press Optimise.")
            self.g_place_again = gui.add_button("Place again", visible=False, color="orange",
                                                hint="optimise again for the settings on screen")
            self.g_budget = gui.add_dropdown("Budget", options=tuple(BUDGETS), initial_value=tuple(BUDGETS)[0])
            self.g_robust = gui.add_vector2("Cart error [cm, °]", (view.cart_error[0] * 100, view.cart_error[1]),
                                            step=0.1, min=(0.0, 0.0), max=(5.0, 30.0),
                                            hint="how far off the cart may be placed: the recommendation keeps every "
                                                 "constraint that far off, its worst score highest; 0, 0: exact")
            self.g_optimise = gui.add_button("Optimise", icon=viser.Icon.PLAYER_PLAY)
            self.g_cancel = gui.add_button("Cancel", disabled=True, color="red")
            self.g_export = gui.add_button("Export result", disabled=True, icon=viser.Icon.DOWNLOAD)
            self.g_reset = gui.add_button("Reset view")
            with gui.add_folder("Details", expand_by_default=False):  # for engineers: each arm alone, surrogates
                self.g_optimum = gui.add_markdown("No optimisation yet.")
        with gui.add_folder("Score maps"):
            blank = np.full((10, 10, 3), 255, np.uint8)
            self.g_maps = {arm: gui.add_image(blank, label=f"{arm} arm") for arm in logs.ARMS}

    def numbers(self) -> list:
        """The controls holding numbers, each with its range: the ones :class:`NumberGuard` checks."""
        return [self.g_yaw, self.g_alpha, *self.g_size, self.g_voxel, self.g_center, self.g_pose_rank, self.g_base_z,
                self.g_robust,
                *self.g_theta_slice.values(), *(h for hs in self.g_base.values() for h in hs)]

    def live(self) -> list:
        """The controls the live view depends on: a change submits a new view."""
        return [self.g_recording, self.g_arm, self.g_frame, self.g_up_axis, self.g_yaw, self.g_alpha,
                self.g_weighting, *self.g_size,
                self.g_voxel, self.g_center, self.g_base_z, self.g_pose_rank, *self.g_theta_slice.values(),
                *(h for hs in self.g_base.values() for h in hs)]

    def read_view(self, session, extra: dict) -> View:
        """The View the controls say, for a state.Session; extra: more View fields (the Two arms
        panel's)."""
        arm = self.g_arm.value
        available = session.available_arms(self.g_recording.value)
        arms = tuple(a for a in (("left", "right") if arm == "both" else (arm,)) if a in available)
        frame = (f"rotate:{UP_AXES[self.g_up_axis.value]}z={float(self.g_yaw.value):g}"
                 if self.g_frame.value == "custom" else self.g_frame.value)
        return View(
            recording=self.g_recording.value,
            arms=arms,
            alpha=float(self.g_alpha.value),
            workspace_center=tuple(float(v) for v in self.g_center.value),
            workspace_size=tuple(float(h.value) for h in self.g_size),
            voxel=float(self.g_voxel.value),
            base_z=float(self.g_base_z.value),
            bases={a: base_from_controls(*(float(h.value) for h in self.g_base[a])) for a in logs.ARMS},
            contour_theta_deg={a: float(self.g_theta_slice[a].value) for a in logs.ARMS},
            frame=frame,
            pose_rank=int(self.g_pose_rank.value),
            cart_error=(float(self.g_robust.value[0]) / 100.0, float(self.g_robust.value[1])),
            weighting=self.g_weighting.value,
            base_tilt=session.mount(self.g_recording.value, frame),
            **extra,
        )

    def enable_custom_frame(self) -> None:
        """The custom frame's controls are live only with the custom frame chosen."""
        self.g_up_axis.disabled = self.g_yaw.disabled = self.g_frame.value != "custom"


def _cm(metres: float) -> float:
    return round(100.0 * metres, 1)


def base_from_controls(x_cm: float, y_cm: float, theta_deg: float) -> tuple[float, float, float]:
    """A base as the View holds it (X [m], Y [m], Θ [°]) from the placement sliders' values."""
    return x_cm / 100.0, y_cm / 100.0, theta_deg


def base_to_controls(base) -> tuple[float, float, float]:
    """The placement sliders' values (X [cm], Y [cm], Θ [°]) of a View's base."""
    x, y, t = base
    return 100.0 * x, 100.0 * y, t


def refusal(handle) -> str | None:
    """Why a number control's value cannot be used, naming the control, the value and its
    range; None when it can. A slider's box takes any typed number, and viser passes it on."""
    value = handle.value
    values = value if isinstance(value, tuple) else (value,)
    lows = handle.min if isinstance(handle.min, tuple) else (handle.min,) * len(values)
    highs = handle.max if isinstance(handle.max, tuple) else (handle.max,) * len(values)
    for v, lo, hi in zip(values, lows, highs):
        try:
            v = float(v)
        except (TypeError, ValueError):
            return f"{handle.label}: {value!r} is not a number"
        if not math.isfinite(v):
            return f"{handle.label}: {value} is not a number"
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            return f"{handle.label}: {v:g} is outside its range {lo:g} … {hi:g}"
    return None


class NumberGuard:
    """The last good value of each number control: a bad value is refused and the control set
    back, which every connected page shows at once."""

    def __init__(self, handles):
        self._good = {id(h): h.value for h in handles}

    def guards(self, handle) -> bool:
        return id(handle) in self._good

    def admit(self, handle) -> str | None:
        """None and the value kept if it is good; else why not, with the control restored."""
        why = refusal(handle)
        if why is None:
            self._good[id(handle)] = handle.value
            return None
        handle.value = self._good[id(handle)]  # runs the callbacks again, with the good value
        return why

