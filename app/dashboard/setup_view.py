"""The Set-up view (issue 20): one click gives every page a top-down camera over the table, nearly
orthographic, with labels readable on a projector from across the room: each ghost's port (X, Y,
Θ) and tolerance, its arm's direction, the ports' separation and, where the recording holds its
own set-up, the move from it. Another click leaves it (the camera goes back to the usual view).

Drawn by the dashboard's redraw from what it draws anyway (the ghosts, their tolerance, the
moves): a label never shows a placement that is not on screen.
"""

from __future__ import annotations

import numpy as np

USUAL_FOV_RAD = np.radians(50.0)  # viser's default field of view
SETUP_FOV_RAD = np.radians(8.0)  # a narrow field from far above: close to orthographic
SETUP_VIEW_M = 0.5  # the width of table in view
LABEL_SCALE = 2.2  # labels this many times viser's screen font size
HEADING_M = 0.08  # the arrow along each arm's body direction
FRAME_MARGIN_M = 0.4  # room around the ports for their labels


class SetupViewPanel:
    """The button and the labels. ``on``: whether the view is on (for every page, new ones too)."""

    def __init__(self, dash, gui, arm_colours: dict):
        self.dash, self.colours = dash, arm_colours
        self.on = False
        self._nodes: list = []
        self._labels = 0
        self._focus = None  # (centre (3,), width [m]) of the ports last drawn: where the camera looks
        with gui.add_folder("Set-up"):
            self.g_toggle = gui.add_button("Set-up view", hint="a top-down view of the placement for the room: "
                                                               "ports, directions, tolerance, separation")
        self.g_toggle.on_click(lambda _: self.toggle())

    def toggle(self) -> None:
        """On or off, for every connected page: the labels are drawn (or removed), then each page's
        camera is framed on the ports."""
        self.on = not self.on
        self.g_toggle.label = "Leave set-up view" if self.on else "Set-up view"
        self.dash.redraw()
        for client in self.dash.server.get_clients().values():
            self.point_camera(client)

    def point_camera(self, client) -> None:
        """A page's camera: straight down over the workspace centre with the set-up view on, else
        the dashboard's usual view."""
        if not self.on:
            client.camera.fov = USUAL_FOV_RAD
            self.dash.reset_camera(client)
            return
        c, width = self._focus if self._focus is not None else (np.asarray(self.dash.view.workspace_center),
                                                                SETUP_VIEW_M)
        height = width / (2 * np.tan(SETUP_FOV_RAD / 2))
        client.camera.fov = float(SETUP_FOV_RAD)
        client.camera.up_direction = (0.0, 0.0, 1.0)
        # A hair off the vertical: looking exactly along "up" leaves the camera's roll undefined.
        client.camera.position = tuple(c + np.array([0.0, -1e-3 * height, height]))
        client.camera.look_at = tuple(c)

    def draw(self, ghosts: dict, tolerances: dict, moves: dict) -> None:
        """Inside the dashboard's redraw. ghosts: arm → state.Ghost as drawn; tolerances: arm →
        [app.tolerance.Tolerance] of those ghosts; moves: app.move.setup_moves to them."""
        for node in self._nodes:
            node.remove()
        self._nodes, self._labels = [], 0
        if not self.on or not ghosts:
            self._focus = None
            return
        sc = self.dash.server.scene
        ports = np.array([[g.base.x, g.base.y, g.base_z] for g in ghosts.values()]
                         + [[m["from"]["x"], m["from"]["y"], m["to"]["height_m"]] for m in moves.values()])
        # The ports, their labels beyond the heading arrows and the rings all in view.
        spread = float(np.ptp(ports[:, :2], axis=0).max())
        self._focus = (ports.mean(axis=0), max(SETUP_VIEW_M, spread + FRAME_MARGIN_M))
        for arm, g in ghosts.items():
            b, z = g.base, g.base_z
            body = np.append(b.body_direction(), 0.0)
            port = np.array([b.x, b.y, z])
            lines = [f"{arm.upper()} port", f"X {b.x * 100:.1f} cm  Y {b.y * 100:.1f} cm", f"Θ {b.theta_deg:.1f}°"]
            ts = tolerances.get(arm, [])
            if ts:
                t = ts[0]
                lines.append(f"± {t.radius_m * 100:.1f} cm, ±{min(t.theta_margin_deg):.0f}° ({t.level:.0%})"
                             if t.radius_m > 1e-4 else f"no room: {t.limited_by}")
            m = moves.get(arm)
            if m is not None:  # from the grey ring: the recorded port
                sense = "counter-clockwise" if m["dtheta_deg"] > 0 else "clockwise"
                lines.append(f"from the grey ring: {m['distance_cm']:.1f} cm, turn {abs(m['dtheta_deg']):.1f}° {sense}")
            where = tuple(port + 1.6 * HEADING_M * body)  # beyond the arrow's tip, clear of the other arm
            self._nodes.append(sc.add_label(f"/setup/label_{arm}", "\n".join(lines), position=where,
                                            font_screen_scale=LABEL_SCALE, anchor="center-center"))
            self._labels += 1
            self._nodes.append(sc.add_arrows(f"/setup/heading_{arm}", np.array([[port, port + HEADING_M * body]]),
                                             np.array([self.colours[arm]], dtype=np.uint8), shaft_radius=0.003,
                                             head_radius=0.009, head_length=0.02))
        if {"left", "right"} <= set(ghosts):
            pl, pr = (np.array([ghosts[a].base.x, ghosts[a].base.y, ghosts[a].base_z]) for a in ("left", "right"))
            self._nodes.append(sc.add_label("/setup/separation", f"ports {np.linalg.norm(pl[:2] - pr[:2]) * 100:.1f} "
                                            "cm apart", position=tuple((pl + pr) / 2), font_screen_scale=LABEL_SCALE,
                                            anchor="center-left"))
            self._labels += 1

    def text(self) -> str:
        """What the set-up view shows, for the scene line."""
        return f" · set-up view, {self._labels} labels" if self.on else ""
