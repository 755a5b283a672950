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

import numpy as np
import trimesh

from app import clearance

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
    clearance.PortRegion(pts)  # at least 3 finite vertices around an area
    return tuple(pts)


def _capsule_mesh(length: float, radius: float):
    m = trimesh.creation.capsule(height=max(length, 1e-6), radius=radius * 1.04, count=[10, 10])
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
            self.g_clearance = gui.add_slider("Minimum clearance [cm]", 0.0, 5.0, 0.1, clearance.CLEARANCE * 100)
            self.g_separation = gui.add_slider("Minimum port separation [cm]", 0.0, 20.0, 0.5,
                                               clearance.PORT_SEPARATION * 100)
            self.g_regions = {arm: gui.add_text(f"{arm} port region [cm]", "",
                                                hint="x, y; x, y; … (at least 3 vertices); empty: the arm's base range")
                              for arm in ("left", "right")}
            self.g_closest = gui.add_button("Show the closest moment", disabled=True)
            self.g_readout = gui.add_markdown("Both arms on screen: the clearance shows here.")
        self.m = clearance.model()
        self._meshes = [
            _capsule_mesh(float(np.linalg.norm(b - a)), r) for a, b, r in zip(self.m.a, self.m.b, self.m.radius)
        ]
        self._red: dict[str, dict] = {"robots": {}, "ghosts": {}}  # group → {(arm, capsule): handle}
        self._lines: dict = {}
        self._floor: dict = {}
        self.closest_t: float | None = None
        self.inside = False  # the view's clearance_inside
        for h in (self.g_check, self.g_clearance, self.g_separation, *self.g_regions.values()):
            h.on_update(lambda _: dash.submit_view())
        self.g_closest.on_click(lambda _: self._show_closest())

    # ------------------------------------------------------------------ controls → the view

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

    def draw(self, res, pv, shown_q: dict, ghost_q: dict) -> None:
        """Floor drawings, collision colouring and the readout for a view result and its
        state.PairView (None: one arm, or not computed yet); shown_q / ghost_q: arm → joint
        values (6,) of the robots / ghosts as drawn."""
        d = self.dash
        view = res.view
        if pv is None:  # nothing of an older view stays on screen
            self._clear_floor()
            self.colour("robots", {}, view.base_z, None)
            self.colour("ghosts", {}, view.base_z, None)
            self.closest_t = None
            self.g_closest.disabled = True
            self.g_readout.content = ("Checking the clearance of the two arms…" if set(view.arms) == {"left", "right"}
                                      else "Show both arms to see their clearance and the port constraints.")
            return
        s = pv.settings
        bases = {arm: (view.bases[arm][0], view.bases[arm][1], np.radians(view.bases[arm][2])) for arm in view.arms}
        self._draw_floor(s, bases, view.base_z)
        threshold = s.clearance
        self.inside = s.clearance_inside
        robots = self.colour("robots", {arm: (shown_q[arm], bases[arm]) for arm in bases}, view.base_z, threshold)
        ghost_z = next(iter(d.ghost_bases.values()))[3] if d.ghost_bases else view.base_z
        ghosts = self.colour("ghosts", {arm: (ghost_q[arm], (g[0], g[1], np.radians(g[2])))
                                        for arm, g in d.ghost_bases.items() if arm in ghost_q}, ghost_z, threshold)
        sm = pv.summary
        sep = clearance.port_separation(bases["left"], bases["right"])
        sep_ok = s.port_separation <= 0 or sep >= s.port_separation
        inside = {arm: bool(s.port_region(arm).contains(np.array(bases[arm][:2])[None])[0]) for arm in bases}
        lines = [f"**Current bases**: ports {sep * 100:.1f} cm apart "
                 + ("✓" if sep_ok else f"⚠ under the minimum {s.port_separation * 100:.1f} cm")
                 + "; " + ", ".join(f"{arm} port {'inside' if ok else '⚠ outside'} its region"
                                    for arm, ok in inside.items())]
        if threshold is None:
            lines.append(f"Clearance not checked; over the recording the arms come within "
                         f"{sm['min_clearance_m'] * 100:.1f} cm.")
        else:
            bad = sm["min_clearance_m"] < threshold
            lines.append(f"Over the training recording the arms come within **{sm['min_clearance_m'] * 100:.1f} cm** "
                         f"({sm['closest_links'][0]} / {sm['closest_links'][1]}) at {sm['min_clearance_at_s']:.1f} s"
                         f"{' ⚠' if bad else ' ✓'}; closer than {threshold * 100:.1f} cm "
                         f"{100 * sm['below_threshold_share']:.1f} % of the time.")
        lines.append(self._pose_text(robots, ghosts, threshold, replaying=False))
        lines.append(f"Score maps: hatched bases come within the clearance of the other arm at its current base "
                     f"(checked at {pv.moments} moments of the recording); the dotted circle is the minimum "
                     f"separation around the other port.")
        self.closest_t = sm["min_clearance_at_s"]
        self.g_closest.disabled = False
        self.g_readout.content = "  \n".join(lines)

    def _pose_text(self, robots, ghosts, threshold, replaying: bool, t: float | None = None) -> str:
        where = f"at {t:.1f} s" if replaying else "as drawn"
        parts = []
        for name, r in (("robots", robots), ("ghosts", ghosts)):
            if r is not None:
                flag = " ⚠" if threshold is not None and r["distance"] < threshold else ""
                parts.append(f"{name} {r['distance'] * 100:.1f} cm{flag}")
        return f"Clearance {where}: " + (", ".join(parts) if parts else "—") + " (red: closer than the minimum)."

    def on_replay_frame(self, t: float, q: dict, bases: dict, base_z: float, ghost_q: dict, ghost_bases: dict,
                        ghost_z: float) -> None:
        """Colouring and readout for the arms posed at replay time t (called by the Replay panel,
        inside the dashboard's draw lock)."""
        res = self.dash.last_result
        pv = self.dash.current_pair(res.view) if res is not None else None
        if pv is None or set(q) != {"left", "right"}:
            return
        threshold = pv.settings.clearance
        robots = self.colour("robots", {arm: (q[arm], bases[arm]) for arm in q}, base_z, threshold)
        ghosts = self.colour("ghosts", {arm: (ghost_q[arm], ghost_bases[arm]) for arm in ghost_q}, ghost_z, threshold)
        text = self.g_readout.content.split("  \n")
        line = self._pose_text(robots, ghosts, threshold, replaying=True, t=t)
        self.g_readout.content = "  \n".join([ln if not ln.startswith("Clearance ") else line for ln in text])

    def colour(self, group: str, arms: dict, base_z: float, threshold: float | None) -> dict | None:
        """Red capsules where two arms of ``group`` ({arm: (q (6,), base (X, Y, Θ [rad]))}) are
        closer than threshold; returns their minimum distance and links, None unless both arms."""
        sc = self.dash.server.scene
        want: dict = {}
        result = None
        line = None
        if set(arms) == {"left", "right"}:
            segs, keeps = {}, {}
            for arm, (q, base) in arms.items():
                segs[arm], keeps[arm] = clearance.flagged(self.m, np.asarray(q)[None], base, base_z, self.inside)
            d, c1, c2 = clearance.capsule_distances(segs["left"][0], keeps["left"][0], segs["right"][0],
                                                    keeps["right"][0], self.m.radius, with_points=True)
            k = np.unravel_index(int(np.argmin(d)), d.shape)
            result = {"distance": float(d[k]), "links": (self.m.links[k[0]], self.m.links[k[1]])}
            if threshold is not None:
                close = np.argwhere(d < threshold)
                full = {arm: self.m.segments(np.asarray(q)[None], base, base_z)[0] for arm, (q, base) in arms.items()}
                for c, e in close:
                    want[("left", int(c))] = full["left"][c]
                    want[("right", int(e))] = full["right"][e]
                if len(close):
                    line = np.stack([c1[k], c2[k]])[None]
        handles = self._red[group]
        for key in [k for k in handles if k not in want]:
            handles.pop(key).remove()
        for (arm, c), seg in want.items():
            v, f = self._meshes[c]
            pos, wxyz = tuple(0.5 * (seg[0] + seg[1])), _z_to(seg[1] - seg[0])
            h = handles.get((arm, c))
            if h is None:
                handles[(arm, c)] = sc.add_mesh_simple(f"/clearance/{group}/{arm}/{c}", v, f, color=RED, opacity=0.55,
                                                       position=pos, wxyz=wxyz, cast_shadow=False, receive_shadow=False)
            else:
                h.position, h.wxyz = pos, wxyz
        if line is not None:
            self._lines[group] = sc.add_line_segments(f"/clearance/{group}/closest", line, np.array([[RED, RED]],
                                                      dtype=np.uint8), thickness=3.0,
                                                      thickness_units="screen")
        elif group in self._lines:
            self._lines.pop(group).remove()
        return result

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
            self.dash.replay.seek(self.closest_t)
            self.dash.replay.g_status.content = (f"The closest moment of the two arms at the current bases: "
                                                 f"{self.closest_t:.1f} s.")

