"""The Set-up view (issue 20): one click gives every page a top-down camera over the table, nearly
orthographic, with labels readable on a projector from across the room: each ghost's port (X, Y,
Θ) and tolerance, its arm's direction, the ports' separation and, where the recording holds its
own set-up, the move from it. Another click leaves it (the camera goes back to the usual view).

Drawn by the dashboard's redraw from what it draws anyway (the ghosts, their tolerance, the
moves): a label never shows a placement that is not on screen.
"""

from __future__ import annotations

import numpy as np

from app import capsules

USUAL_FOV_RAD = np.radians(50.0)  # viser's default field of view
SETUP_FOV_RAD = np.radians(8.0)  # a narrow field from far above: close to orthographic
SETUP_VIEW_M = 0.5  # the width of table in view
# Labels sized on the table, so that their boxes are known here: a line this high [m] (about 23 px
# of the 0.5 m view on a 950 px page), a character at most this share of it wide (sans-serif),
# the lines this far apart (of their height), a margin around, and above everything drawn.
LABEL_LINE_M = 0.012
CHAR_WIDTH = 0.62
LINE_SPACING = 1.3
LABEL_PAD_M = 0.004
LABEL_LIFT_M = 0.3
HEADING_M = 0.08  # the arrow along each arm's body direction
FRAME_MARGIN_M = 0.05  # room around the ports and labels in the Set-up view, each side
PANEL_PX = 420  # viser's GUI panel (control_width "large") covers this much of a page's right side
DEFAULT_PAGE_PX = (1500, 950)  # a page whose camera has not reported its size yet


class SetupViewPanel:
    """The button and the labels. ``on``: whether the view is on (for every page, new ones too)."""

    def __init__(self, dash, gui, arm_colours: dict):
        self.dash, self.colours = dash, arm_colours
        self.on = False
        self._nodes: list = []
        self._labels = 0
        self._focus = None  # (lo (2,), hi (2,), z) [m] of the ports and labels last drawn: what the camera frames
        self.boxes: dict = {}  # label node name → (x0, y0, x1, y1) [m] it covers, seen from above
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
        """A page's camera: with the set-up view on, straight down on the ports and labels last
        drawn (else the workspace), framed in the part of the page the GUI panel leaves free; else
        the dashboard's usual view."""
        if not self.on:
            client.camera.fov = USUAL_FOV_RAD
            self.dash.reset_camera(client)
            return
        if self._focus is None:
            c = np.asarray(self.dash.view.workspace_center)
            lo, hi, z = c[:2] - SETUP_VIEW_M / 2, c[:2] + SETUP_VIEW_M / 2, float(c[2])
        else:
            lo, hi, z = self._focus
        centre, view_height_m = frame_top_down(lo, hi, page_size(client))
        height = view_height_m / (2 * np.tan(SETUP_FOV_RAD / 2))
        client.camera.fov = float(SETUP_FOV_RAD)
        client.camera.up_direction = (0.0, 0.0, 1.0)
        # A hair off the vertical: looking exactly along "up" leaves the camera's roll undefined.
        # Seen so, +y is up the page and +x to the right.
        target = np.array([centre[0], centre[1], z])
        client.camera.position = tuple(target + np.array([0.0, -1e-3 * height, height]))
        client.camera.look_at = tuple(target)

    def draw(self, ghosts: dict, tolerances: dict, moves: dict, stale: list | None = None) -> None:
        """Inside the dashboard's redraw. ghosts: arm → app.dashboard.views.Ghost as drawn; tolerances: arm →
        [app.tolerance.Tolerance] of those ghosts; moves: app.move.setup_moves to them; stale: how
        the controls differ from what the recommendation was computed for (a warning label). Each label
        goes to the nearest place around its port where its box (:func:`label_size`) covers no
        ghost, arrow, ring or other label, seen from above (``boxes``)."""
        for node in self._nodes:
            node.remove()
        self._nodes, self._labels, self.boxes = [], 0, {}
        if not self.on or not ghosts:
            self._focus = None
            return
        sc = self.dash.server.scene
        ports = np.array([[g.base.x, g.base.y, g.base_z] for g in ghosts.values()]
                         + [[m["from"]["x"], m["from"]["y"], m["to"]["height_m"]] for m in moves.values()])
        segments, radii = obstacles(ghosts, moves, HEADING_M)
        texts = {}
        for arm, g in ghosts.items():
            b, z = g.base, g.base_z
            body = np.append(b.body_direction(), 0.0)
            port = np.array([b.x, b.y, z])
            lines = [f"{arm.upper()} port", f"X {b.x * 100:.1f} cm  Y {b.y * 100:.1f} cm", f"Θ {b.theta_deg:.1f}°"]
            ts = tolerances.get(arm, [])
            if ts:
                t = ts[0]
                lines.append(f"room ± {t.radius_m * 100:.1f} cm, ±{min(t.theta_margin_deg):.0f}° ({t.level:.0%})"
                             if t.radius_m > 1e-4 else f"no room: {t.limited_by}")
            m = moves.get(arm)
            if m is not None:  # from the grey ring: the recorded port
                sense = "counter-clockwise" if m["dtheta_deg"] > 0 else "clockwise"
                lines.append(f"from the grey ring: {m['distance_cm']:.1f} cm,")
                lines.append(f"turn {abs(m['dtheta_deg']):.1f}° {sense}")
            texts[f"/setup/label_{arm}"] = ("\n".join(lines), port)
            self._nodes.append(sc.add_arrows(f"/setup/heading_{arm}", np.array([[port, port + HEADING_M * body]]),
                                             np.array([self.colours[arm]], dtype=np.uint8), shaft_radius=0.003,
                                             head_radius=0.009, head_length=0.02))
        if {"left", "right"} <= set(ghosts):
            pl, pr = (np.array([ghosts[a].base.x, ghosts[a].base.y, ghosts[a].base_z]) for a in ("left", "right"))
            texts["/setup/separation"] = (f"ports {np.linalg.norm(pl[:2] - pr[:2]) * 100:.1f} cm apart", (pl + pr) / 2)
        if stale:
            texts["/setup/stale"] = ("⚠ NOT FOR THE SETTINGS ON SCREEN\ncomputed for " + "\n".join(stale),
                                     ports.mean(axis=0))
        top = float(ports[:, 2].max()) + LABEL_LIFT_M
        for name, (text, anchor) in texts.items():
            size = label_size(text)
            centre = place_label(anchor[:2], size, list(self.boxes.values()), segments, radii)
            self.boxes[name] = box(centre, size)
            self._nodes.append(sc.add_label(name, text, position=(centre[0], centre[1], top), font_size_mode="scene",
                                            font_scene_height=LABEL_LINE_M, anchor="center-center"))
            self._labels += 1
        # The camera takes in the ports, the rings and every label.
        corners = np.vstack([ports[:, :2]] + [np.reshape(b, (2, 2)) for b in self.boxes.values()])
        self._focus = (corners.min(axis=0), corners.max(axis=0), float(ports[:, 2].mean()))

    def text(self) -> str:
        """What the set-up view shows, for the scene line."""
        return f" · set-up view, {self._labels} labels" if self.on else ""


def label_size(text: str) -> tuple[float, float]:
    """(width, height) [m] a label's text covers on the table, margin included: an upper bound."""
    lines = text.split("\n")
    return (max(len(line) for line in lines) * CHAR_WIDTH * LABEL_LINE_M + 2 * LABEL_PAD_M,
            len(lines) * LINE_SPACING * LABEL_LINE_M + 2 * LABEL_PAD_M)


def box(centre, size) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) [m] of a box of ``size`` (w, h) centred on ``centre`` (x, y)."""
    (x, y), (w, h) = centre, size
    return (x - w / 2, y - h / 2, x + w / 2, y + h / 2)


def boxes_overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def covers(bx, segments: np.ndarray, radii: np.ndarray, samples: int = 24) -> bool:
    """Whether box ``bx`` comes within a capsule's radius of any of ``segments`` (N, 2, 3), seen
    from above (their X, Y), checked at ``samples`` points along each axis."""
    if not len(segments):
        return False
    f = np.linspace(0.0, 1.0, samples)[None, :, None]
    pts = segments[:, None, 0, :2] * (1 - f) + segments[:, None, 1, :2] * f  # (N, samples, 2)
    dx = np.maximum(np.maximum(bx[0] - pts[..., 0], 0.0), pts[..., 0] - bx[2])
    dy = np.maximum(np.maximum(bx[1] - pts[..., 1], 0.0), pts[..., 1] - bx[3])
    return bool((np.hypot(dx, dy) < radii[:, None]).any())


def place_label(anchor, size, taken: list, segments: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """The centre (2,) [m] nearest ``anchor`` (x, y), on rings of 24 directions every centimetre
    out to 40 cm, where a label of ``size`` overlaps no box of ``taken`` and covers no capsule;
    the anchor itself where none is free."""
    anchor = np.asarray(anchor, dtype=float)
    angles = np.radians(np.arange(0, 360, 15))
    for r in np.arange(0.0, 0.405, 0.01):
        for a in (angles if r > 0 else [0.0]):
            c = anchor + r * np.array([np.cos(a), np.sin(a)])
            bx = box(c, size)
            if not any(boxes_overlap(bx, t) for t in taken) and not covers(bx, segments, radii):
                return c
    return anchor


def obstacles(ghosts: dict, moves: dict, heading_m: float) -> tuple[np.ndarray, np.ndarray]:
    """What a label must not cover, as capsules (N, 2, 3) world segments and radii (N,) [m]: each
    ghost's links (app.clearance's capsule model of the URDF, in its drawn pose), its heading
    arrow, the move arrows and the recorded ports' rings."""
    segs, radii = [], []
    for g in ghosts.values():
        m = capsules.model(g.model)
        segs.append(m.segments(np.asarray(g.q, dtype=float)[None], g.base.to_array(), g.base_z, tilt=g.tilt)[0])
        radii.append(m.radius)
        port = np.array([g.base.x, g.base.y, g.base_z])
        segs.append(np.array([[port, port + heading_m * np.append(g.base.body_direction(), 0.0)]]))
        radii.append(np.array([0.012]))
    for mv in moves.values():
        a = np.array([mv["from"]["x"], mv["from"]["y"], mv["to"]["height_m"]])
        b = np.array([mv["to"]["x"], mv["to"]["y"], mv["to"]["height_m"]])
        segs += [np.array([[a, b]]), np.array([[a, a]])]
        radii += [np.array([0.012]), np.array([0.02])]
    return np.concatenate(segs), np.concatenate(radii)


def page_size(client) -> tuple[int, int]:
    """(width, height) [px] of a page's canvas as its camera reports it, else DEFAULT_PAGE_PX."""
    try:
        w, h = int(client.camera.image_width), int(client.camera.image_height)
    except (AssertionError, AttributeError):  # viser asserts until the page has sent its camera
        return DEFAULT_PAGE_PX
    return (w, h) if w > 0 and h > 0 else DEFAULT_PAGE_PX


def frame_top_down(lo, hi, page_px) -> tuple[np.ndarray, float]:
    """Where a top-down camera looks (x, y) [m] and how much of the table's y it shows [m] so that
    the box lo … hi (x, y) [m], with FRAME_MARGIN_M around it, fills the part of a page of
    ``page_px`` (width, height) left of the GUI panel (+x is right on the page, +y up)."""
    lo, hi = np.asarray(lo, dtype=float) - FRAME_MARGIN_M, np.asarray(hi, dtype=float) + FRAME_MARGIN_M
    w, h = page_px
    free = max(w - PANEL_PX, w / 2)
    m_per_px = max((hi[0] - lo[0]) / free, (hi[1] - lo[1]) / h, SETUP_VIEW_M / h)
    centre = (lo + hi) / 2 + np.array([(w - free) / 2 * m_per_px, 0.0])  # the box mid-way across the free part
    return centre, m_per_px * h
