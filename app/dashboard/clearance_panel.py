"""The dashboard's "Two arms" panel: the clearance and port constraints, drawn and read out.

Controls: the minimum clearance, the minimum port separation and each arm's allowed port
region (a polygon typed in cm; empty: the arm's base range); they feed the live view and
the optimisation (app.pair). Drawn: the port regions and a minimum-separation circle
around each port on the plane of the ports, and red capsules wherever the drawn arms (the
robots, and the ghosts) come closer than the threshold, with a red line between the
closest points. The readout gives the clearance of the current bases over the recording
and at the pose on screen (during a replay: at the replay time).
"""

from __future__ import annotations

import functools

import numpy as np
import trimesh

from app import capsules, clearance, ports

RED = (225, 35, 35)
CIRCLE_SEGMENTS = 72


def parse_region(text: str) -> tuple[tuple[float, float], ...] | None:
    """'x, y; x, y; …' in cm → ((x, y), …) in m; '' → None (the base range). Raises ValueError."""
    text = text.strip()
    if not text:
        return None
    try:
        pts = [tuple(float(v) / 100.0 for v in part.split(",")) for part in text.split(";") if part.strip()]
    except ValueError:
        raise ValueError(f"port region {text!r}: expected 'x, y; x, y; …' in cm") from None
    if any(len(p) != 2 for p in pts):
        raise ValueError(f"port region {text!r}: each vertex is two numbers, 'x, y'")
    ports.PortRegion(pts)  # at least 3 finite vertices around an area
    return tuple(pts)


@functools.lru_cache(maxsize=256)
def _capsule_mesh(length_dmm: int, radius: float):
    """A capsule's mesh of a length in tenths of a millimetre (each arm model has its own lengths)."""
    m = trimesh.creation.capsule(height=max(length_dmm * 1e-4, 1e-6), radius=radius * 1.04, count=[10, 10])
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.uint32)


def _z_to(direction: np.ndarray) -> tuple[float, float, float, float]:
    """wxyz of the rotation taking +z onto ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    d = direction / max(np.linalg.norm(direction), 1e-12)
    axis = np.cross(z, d)
    s, c = np.linalg.norm(axis), float(np.dot(z, d))
    if s < 1e-12:
        return (1.0, 0.0, 0.0, 0.0) if c > 0 else (0.0, 1.0, 0.0, 0.0)
    half = np.arctan2(s, c) / 2
    axis = axis / s * np.sin(half)
    return (float(np.cos(half)), float(axis[0]), float(axis[1]), float(axis[2]))


class ClearancePanel:
    """GUI folder "Two arms", the constraint drawings and the collision colouring."""

    def __init__(self, dash, colours: dict):
        self.dash = dash
        self.colours = colours  # arm → RGB
        gui = dash.server.gui
        with gui.add_folder("Two arms"):
            self.g_check = gui.add_checkbox("Check the clearance", True)
            self.g_clearance = gui.add_slider("Minimum clearance [cm]", 0.0, 5.0, 0.1, ports.CLEARANCE * 100)
            self.g_separation = gui.add_slider("Minimum port separation [cm]", 0.0, 20.0, 0.5,
                                               ports.PORT_SEPARATION * 100)
            self.g_regions = {arm: gui.add_text(f"{arm} port region [cm]", "",
                                                hint="x, y; x, y; … (at least 3 vertices); empty: the arm's base range")
                              for arm in ("left", "right")}
            self.g_closest = gui.add_button("Show the closest moment", disabled=True)
            self.g_readout = gui.add_markdown("Both arms on screen: the clearance shows here.")
        # The capsules' radii are every arm model's (only their lengths follow the model).
        self.radius = capsules.model().radius
        self._red: dict[str, dict] = {"robots": {}, "ghosts": {}}  # group → {(arm, capsule): (handle, length)}
        self._lines: dict = {}
        self._floor: dict = {}
        self.closest_t: float | None = None  # None: no clearance drawn for the view on screen
        self._threshold: float | None = None
        self._lines_before_pose: list = []  # the readout around its "Clearance as drawn / at t" line
        self._lines_after_pose: list = []
        for h in (self.g_check, self.g_clearance, self.g_separation, *self.g_regions.values()):
            h.on_update(lambda _, h=h: dash.control_changed(h))
        self.g_closest.on_click(lambda _: self._show_closest())

    # ------------------------------------------------------------------ controls → the view

    def numbers(self) -> list:
        """The number controls, for the dashboard's NumberGuard."""
        return [self.g_clearance, self.g_separation]

    def read(self) -> dict:
        """View fields: clearance [m] or None, port_separation [m], port_regions. Raises
        ValueError naming a malformed region."""
        regions = []
        for arm, h in self.g_regions.items():
            try:
                v = parse_region(h.value)
            except ValueError as exc:
                raise ValueError(f"{arm} {exc}") from None
            if v is not None:
                regions.append((arm, v))
        return {"clearance": float(self.g_clearance.value) / 100.0 if self.g_check.value else None,
                "port_separation": float(self.g_separation.value) / 100.0, "port_regions": tuple(regions)}

    # ------------------------------------------------------------------ drawing (inside the dashboard's atomic redraw)

    def draw(self, res, pv, ghosts_are_pairs: bool) -> None:
        """Floor drawings, collision colouring and the readout for a view result and its
        app.dashboard.views.PairView (None: one arm, or not computed yet), from the contacts the clearance
        worker computed; ghosts_are_pairs: the ghosts drawn are pv's (their contacts apply)."""
        view = res.view
        if pv is None:  # nothing of an older view stays on screen
            self._clear_floor()
            self.show_contacts("robots", None)
            self.show_contacts("ghosts", None)
            self.closest_t = None
            self.g_closest.disabled = True
            self.g_readout.content = ("Checking the clearance of the two arms…" if set(view.arms) == {"left", "right"}
                                      else "Show both arms to see their clearance and the port constraints.")
            return
        s = pv.settings
        bases = {arm: (view.bases[arm][0], view.bases[arm][1], np.radians(view.bases[arm][2])) for arm in view.arms}
        self._draw_floor(s, bases, view.base_z)
        threshold = s.clearance
        robots = self.show_contacts("robots", pv.contacts["robots"].at(0))
        g = pv.contacts.get("ghosts") if ghosts_are_pairs else None
        ghosts = self.show_contacts("ghosts", None if g is None else g.at(0))
        sm = pv.summary
        checked = pv.ports
        lines = [f"**Current bases**: ports {checked['separation_m'] * 100:.1f} cm apart "
                 + ("✓" if checked["separation_ok"] else f"⚠ under the minimum {s.port_separation * 100:.1f} cm")
                 + "; " + ", ".join(f"{arm} port {'inside' if ok else '⚠ outside'} its region"
                                    for arm, ok in checked["inside"].items())]
        if threshold is None:
            lines.append(f"Clearance not checked; over the recording {clearance.closest_words(sm)}.")
        else:
            bad = sm["min_clearance_m"] < threshold
            lines.append(f"Over the training recording {clearance.closest_words(sm)}{' ⚠' if bad else ' ✓'}; closer "
                         f"than {threshold * 100:.1f} cm {100 * sm['below_threshold_share']:.1f} % of the time.")
        self._lines_before_pose = lines
        self._lines_after_pose = [f"Score maps: hatched bases come within the clearance of the other arm at its "
                                  f"current base (checked at {pv.moments} moments of the recording); the dotted "
                                  "circle is the minimum separation around the other port."]
        self._threshold = threshold
        self.closest_t = sm["min_clearance_at_s"]
        self.g_closest.disabled = False
        self._show_readout(self._pose_text(robots, ghosts, threshold, replaying=False))

    def _show_readout(self, pose_line: str) -> None:
        self.g_readout.content = "  \n".join([*self._lines_before_pose, pose_line, *self._lines_after_pose])

    def _pose_text(self, robots, ghosts, threshold, replaying: bool, t: float | None = None) -> str:
        where = f"at {t:.1f} s" if replaying else "as drawn"
        parts = []
        for name, r in (("robots", robots), ("ghosts", ghosts)):
            if r is not None:
                flag = " ⚠" if threshold is not None and r["distance"] < threshold else ""
                parts.append(f"{name} {r['distance'] * 100:.1f} cm{flag}")
        return f"Clearance {where}: " + (", ".join(parts) if parts else "—") + " (red: closer than the minimum)."

    def on_replay_frame(self, t: float, robots: dict | None, ghosts: dict | None) -> None:
        """Colouring and readout for the arms posed at replay time t: robots / ghosts are
        app.clearance.Contacts.at of that moment, precomputed by the Replay panel (called inside
        the dashboard's draw lock)."""
        if robots is None or self.closest_t is None:  # one arm, or no clearance drawn for this view
            return
        robots, ghosts = self.show_contacts("robots", robots), self.show_contacts("ghosts", ghosts)
        self._show_readout(self._pose_text(robots, ghosts, self._threshold, replaying=True, t=t))

    def show_contacts(self, group: str, moment: dict | None) -> dict | None:
        """Red capsules where two arms of ``group`` are closer than the threshold, and a red line
        between their closest points, from one moment of app.clearance.Contacts (None: nothing);
        returns the moment."""
        sc = self.dash.server.scene
        want = {} if moment is None else moment["close"]
        handles = self._red[group]
        for key in [k for k in handles if k not in want]:
            handles.pop(key)[0].remove()
        for (arm, c), seg in want.items():
            length = round(float(np.linalg.norm(seg[1] - seg[0])) * 1e4)
            pos, wxyz = tuple(0.5 * (seg[0] + seg[1])), _z_to(seg[1] - seg[0])
            h, drawn = handles.get((arm, c), (None, None))
            if h is None or drawn != length:  # new, or the arm's model changed its length: re-added by name
                v, f = _capsule_mesh(length, float(self.radius[c]))
                handles[(arm, c)] = (sc.add_mesh_simple(f"/clearance/{group}/{arm}/{c}", v, f, color=RED, opacity=0.55,
                                                        position=pos, wxyz=wxyz, cast_shadow=False,
                                                        receive_shadow=False), length)
            else:
                h.position, h.wxyz = pos, wxyz
        if moment is not None and moment["line"] is not None:
            self._lines[group] = sc.add_line_segments(f"/clearance/{group}/closest", moment["line"][None],
                                                      np.array([[RED, RED]], dtype=np.uint8), thickness=3.0,
                                                      thickness_units="screen")
        elif group in self._lines:
            self._lines.pop(group).remove()
        return moment

    def _draw_floor(self, s, bases: dict, base_z: float) -> None:
        """Port regions (per arm colour) and minimum-separation circles on the port plane."""
        sc = self.dash.server.scene
        for arm, base in bases.items():
            v = s.port_region(arm).vertices
            pts = np.c_[v, np.full(len(v), base_z)]
            segs = np.stack([pts, np.roll(pts, -1, axis=0)], axis=1)
            colour = np.tile(np.array(self.colours[arm], dtype=np.uint8), (len(segs), 2, 1))
            self._floor[("region", arm)] = sc.add_line_segments(
                f"/ports/{arm}/region", segs, colour, thickness=1.5, thickness_units="screen"
            )
            if s.port_separation > 0:
                phi = np.linspace(0, 2 * np.pi, CIRCLE_SEGMENTS + 1)
                ring = np.column_stack([base[0] + s.port_separation * np.cos(phi),
                                        base[1] + s.port_separation * np.sin(phi), np.full(len(phi), base_z)])
                segs = np.stack([ring[:-1], ring[1:]], axis=1)
                colour = np.tile(np.array(self.colours[arm], dtype=np.uint8), (len(segs), 2, 1))
                self._floor[("circle", arm)] = sc.add_line_segments(f"/ports/{arm}/separation", segs, colour,
                                                                    thickness=1.0, thickness_units="screen")
            elif ("circle", arm) in self._floor:
                self._floor.pop(("circle", arm)).remove()

    def _clear_floor(self) -> None:
        for key in list(self._floor):
            self._floor.pop(key).remove()

    def _show_closest(self) -> None:
        if self.closest_t is not None:
            self.dash.replay.seek(self.closest_t, f"The closest moment of the two arms at the current bases: "
                                                  f"{self.closest_t:.1f} s.")

