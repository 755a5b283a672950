"""The dashboard's 3D scene: the floor, the workspace box, the working pattern (heat map,
unvisited voxels, orientation arrows), the mean approach arrows, the reachable poses, and both
robots with their ghosts. Every method only sets nodes, from results already computed; each
drawing replaces its node by re-adding it under its name, or removes it when it has nothing to
show. Call them inside the dashboard's draw lock and ``server.atomic()``.
"""

from __future__ import annotations

import warnings

import numpy as np
import trimesh
import viser
from scipy.spatial.transform import Rotation
from viser.extras import ViserUrdf

from app import logs, robot
from app.dashboard import figures

ARM_COLOURS = {"left": (60, 130, 230), "right": (240, 140, 40)}
GHOST_RGBA = {"left": (0.35, 0.65, 1.0, 0.35), "right": (1.0, 0.65, 0.3, 0.35)}
TABLE_Z = -0.08  # floor grid under the workspace [m]
APPROACH_ARROW_M = 0.12  # length of the mean-approach arrows [m]
MOVE_RGB = (45, 45, 45)  # the move arrows: dark, unlike the arms' approach arrows
RECORDED_RGB = (150, 150, 150)  # the recorded ports' rings
MOVE_LIFT_M = 0.02  # the move arrows float this far above the port plane, over the ghosts' bases


def _cube(edge: float) -> tuple[np.ndarray, np.ndarray]:
    h = edge / 2
    v = np.array([[x, y, z] for z in (-h, h) for y in (-h, h) for x in (-h, h)])
    f = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                  [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    return v, f


# The working pattern's arrows: hundreds of them. viser's own arrows are 16-sided (about 150
# vertices each) and took about 170 ms of a 400 ms frame during Replay in a browser rendering in
# software (many hospital PCs and VMs); six-sided ones look the same at these radii and took 35–100 ms.
ARROW_SIDES = 6
ARROW_SHAFT_M, ARROW_HEAD_RADIUS_M, ARROW_HEAD_M = 0.0006, 0.0016, 0.003


def _arrow_meshes(sides: int = ARROW_SIDES):
    """A unit shaft (radius 1, z from 0 to 1) and a unit cone (base radius 1 at z = 0, apex at
    z = 1), open-ended: (vertices, faces) each, outward-facing."""
    a = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a), np.zeros(sides)])
    i = np.arange(sides)
    j = (i + 1) % sides
    shaft = (np.vstack([ring, ring + [0.0, 0.0, 1.0]]),
             np.vstack([np.column_stack([i, j, sides + j]), np.column_stack([i, sides + j, sides + i])]))
    cone = (np.vstack([ring, [[0.0, 0.0, 1.0]]]), np.column_stack([i, j, np.full(sides, sides)]))
    return shaft, cone


def _z_to(u: np.ndarray) -> np.ndarray:
    """(n, 4) wxyz quaternions turning +z onto the unit vectors u (n, 3)."""
    q = np.column_stack([1.0 + u[:, 2], -u[:, 1], u[:, 0], np.zeros(len(u))])  # [1 + z·u, z × u]
    q[q[:, 0] < 1e-9] = (0.0, 1.0, 0.0, 0.0)  # u = −z: half a turn about x
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _matte_psm(model=None):
    """The PSM's URDF of an arm model (app.arm_model.ArmModel; None: the default) as a yourdfpy.URDF
    of its own (each robot poses its own), with every link's colour as a non-metallic material.
    viser sends the links as glTF, and a glTF mesh without a material is fully metallic: lit by
    the environment map alone, black under plain lights."""
    psm = robot.load_urdf(model=model)
    for mesh in psm.scene.geometry.values():
        mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
            baseColorFactor=mesh.visual.main_color, metallicFactor=0.0, roughnessFactor=0.8))
    return psm


def _wxyz(theta_rad: float, tilt=None) -> tuple[float, float, float, float]:
    """The quaternion of Rz(Θ) · R_tilt (tilt (3, 3), None: upright)."""
    w1, z1 = float(np.cos(theta_rad / 2)), float(np.sin(theta_rad / 2))
    if tilt is None:
        return (w1, 0.0, 0.0, z1)
    x2, y2, z2, w2 = Rotation.from_matrix(np.asarray(tilt, dtype=float)).as_quat()
    return (float(w1 * w2 - z1 * z2), float(w1 * x2 - z1 * y2), float(w1 * y2 + z1 * x2), float(w1 * z2 + z1 * w2))


class Scene:
    """The scene's node handles, and the drawings that set them."""

    def __init__(self, server: viser.ViserServer, view, on_voxel_click):
        """The floor, the workspace box, both robots at the view's bases and their (hidden) ghosts;
        on_voxel_click(event): a click on the heat map."""
        self.server = server
        self._on_voxel_click = on_voxel_click
        self._drawn_patterns: tuple = ()  # the pattern objects the heat map and arrows show
        sc = server.scene
        sc.set_up_direction("+z")
        # Shadow maps draw every mesh again per light: in a browser that renders in software (many
        # hospital PCs and VMs) they cost most of each frame. The floor grid gives the depth cue.
        sc.configure_default_lights(cast_shadow=False)
        # The environment map's image-based lighting was another third of such a frame; a
        # hemisphere light fills in the sides the default lights leave dark (see _matte_psm).
        sc.configure_environment_map(None)
        sc.add_light_hemisphere("/lights/fill", sky_color=(255, 255, 255), ground_color=(110, 110, 120),
                                intensity=1.5)
        sc.add_grid("/floor", width=1.6, height=1.6, cell_size=0.05, section_size=0.25, position=(0.0, 0.0, TABLE_Z))
        box = view.workspace  # its voxels, on the lattice
        self.workspace_box = sc.add_box("/workspace", color=(90, 90, 90), dimensions=tuple(box.box_size),
                                        wireframe=True, position=tuple(box.box_center))
        # Parents of the working pattern and the reach dots, so that the Set-up view hides them at once.
        self.pattern_frames = [sc.add_frame(name, show_axes=False) for name in ("/pattern", "/reach")]
        self.heat = None
        self.unvisited = None
        self.arrows = None  # the frame /pattern/arrows (its shafts and heads: _add_arrows)
        self._arrow_shafts = None  # one instance per arrow
        self.approach_arrows = None
        self.move_arrows = None  # recorded set-up → the ghosts
        self.recorded_ports: dict = {}  # arm → the grey ring at its recorded port
        self.tolerance_nodes: dict = {}  # arm → (filled disk, rings) on the floor under its ghost
        self.reach_points: dict = {}
        self._drawn_reach: dict = {}  # arm → (pattern, parts) its points show
        self.robots: dict[str, ViserUrdf] = {}
        self.robot_frames: dict = {}
        self.ghosts: dict[str, ViserUrdf] = {}
        self.ghost_frames: dict = {}
        self.models: dict = {}  # ("robots" | "ghosts", arm) → the ArmModel drawn
        for arm in logs.ARMS:
            self.robot_frames[arm] = sc.add_frame(f"/robots/{arm}", show_axes=False)
            self.ghost_frames[arm] = sc.add_frame(f"/ghosts/{arm}", show_axes=False, visible=False)
            self.draw_model("robots", arm, view.model(arm))
            self.draw_model("ghosts", arm, view.model(arm))
            self.place(self.robot_frames[arm], view.bases[arm], view.base_z, view.tilt(arm))

    def draw_model(self, group: str, arm: str, model) -> ViserUrdf:
        """The robot (group "robots") or ghost ("ghosts") of an arm drawn as its model
        (app.arm_model.ArmModel): re-added under its frame when the model changed, so that the
        shaft and wrist are that arm's and instrument's."""
        handles = self.robots if group == "robots" else self.ghosts
        if self.models.get((group, arm)) != model:
            if arm in handles:
                with warnings.catch_warnings():  # ViserUrdf.remove() also removes what its frames took along
                    warnings.filterwarnings("ignore", "Attempted to remove already removed node")
                    handles[arm].remove()
            if group == "robots":
                handles[arm] = ViserUrdf(self.server, _matte_psm(model), root_node_name=f"/robots/{arm}")
            else:
                handles[arm] = ViserUrdf(self.server, robot.load_urdf(model=model), root_node_name=f"/ghosts/{arm}",
                                         mesh_color_override=GHOST_RGBA[arm])
            self.models[(group, arm)] = model
        return handles[arm]

    @staticmethod
    def place(frame, base_xy_theta_deg, base_z: float, tilt=None) -> None:
        """Put a robot's frame at a base (X [m], Y [m], Θ [°]) of height base_z [m], on a mount
        tilted by ``tilt`` (3, 3) where given: T_world_base, as the scores have it."""
        x, y, t = base_xy_theta_deg
        frame.position = (x, y, base_z)
        frame.wxyz = _wxyz(np.radians(t), tilt)

    def draw_patterns(self, patterns: dict, show_unvisited: bool, show_arrows: bool) -> str | None:
        """Heat map, unvisited voxels and arrows of {arm: pattern}, unless these very pattern
        objects are drawn already; returns the legend's HTML when drawn, else None. The
        visibility of the unvisited voxels and the arrows follows the checkboxes either way."""
        drawn = tuple(patterns.values())
        legend = None
        if len(drawn) != len(self._drawn_patterns) or any(a is not b for a, b in zip(drawn, self._drawn_patterns)):
            legend = self._draw_pattern(patterns, show_unvisited, show_arrows)
            self._drawn_patterns = drawn
        if self.unvisited is not None:
            self.unvisited.visible = show_unvisited
        if self.arrows is not None:
            self.arrows.visible = show_arrows
        return legend

    def draw_reach(self, arm: str, av) -> None:
        """The representative poses of an ArmView, green where reachable from its base, red where
        not (re-added only when its pattern or scores changed); removed when it has none."""
        if not len(av.pattern.rep_positions):
            self.remove_reach(arm)
            return
        drawn = self._drawn_reach.get(arm)
        if drawn and drawn[0] is av.pattern and drawn[1] is av.parts:
            return
        colours = np.where(av.parts.reachable[:, None], [[40, 190, 90]], [[220, 40, 40]]).astype(np.uint8)
        self.reach_points[arm] = self.server.scene.add_point_cloud(
            f"/reach/{arm}", av.pattern.rep_positions, colours, point_size=0.003, point_shape="circle")
        self._drawn_reach[arm] = (av.pattern, av.parts)

    def remove_reach(self, arm: str) -> None:
        if arm in self.reach_points:
            self.reach_points.pop(arm).remove()
            self._drawn_reach.pop(arm, None)

    def draw_approach(self, approach: dict) -> None:
        """One long arrow per arm along its mean tool approach axis, ending at the mean tip: a
        recording in the wrong frame shows shafts that do not come from above. approach: arm →
        (mean tip (3,), mean approach axis (3,)) [m], world."""
        if not approach:
            if self.approach_arrows is not None:
                self.approach_arrows.remove()
                self.approach_arrows = None
            return
        segs = np.array([[tip - APPROACH_ARROW_M * axis, tip] for tip, axis in approach.values()])
        cols = np.array([ARM_COLOURS[a] for a in approach], dtype=np.uint8)
        self.approach_arrows = self.server.scene.add_arrows("/frame/approach", segs, cols, shaft_radius=0.002,
                                                            head_radius=0.006, head_length=0.015)

    def show_pattern(self, visible: bool) -> None:
        """The working pattern (heat map, voxels, arrows) and the reach dots, shown or hidden."""
        for frame in self.pattern_frames:
            frame.visible = visible

    def draw_moves(self, moves: dict) -> None:
        """A grey ring at each arm's recorded port and a thick dark arrow from it to the ghost's,
        just above the ghost's port plane (clear of its meshes): moves is app.move.setup_moves
        (from/to with x, y [m]; to with height_m); removed when empty."""
        for arm in [a for a in self.recorded_ports if a not in moves]:
            self.recorded_ports.pop(arm).remove()
        if not moves:
            if self.move_arrows is not None:
                self.move_arrows.remove()
                self.move_arrows = None
            return
        z = {arm: m["to"]["height_m"] + MOVE_LIFT_M for arm, m in moves.items()}
        segs = np.array([[[m["from"]["x"], m["from"]["y"], z[arm]], [m["to"]["x"], m["to"]["y"], z[arm]]]
                         for arm, m in moves.items()])
        cols = np.tile(np.array([MOVE_RGB], dtype=np.uint8), (len(moves), 1))
        self.move_arrows = self.server.scene.add_arrows("/moves", segs, cols, shaft_radius=0.004, head_radius=0.012,
                                                        head_length=0.025)
        a = np.linspace(0.0, 2 * np.pi, 33)
        for arm, m in moves.items():
            ring = np.column_stack([m["from"]["x"] + 0.015 * np.cos(a), m["from"]["y"] + 0.015 * np.sin(a),
                                    np.full(len(a), z[arm])])
            self.recorded_ports[arm] = self.server.scene.add_line_segments(
                f"/recorded_ports/{arm}", np.stack([ring[:-1], ring[1:]], axis=1), RECORDED_RGB, thickness=4.0,
                thickness_units="screen")

    def draw_tolerance(self, tolerances: dict) -> None:
        """Under each ghost, on the floor: its tolerance disk at the first level (filled, faint) and
        a ring per level. tolerances: arm → [app.tolerance.Tolerance] (empty or absent: removed)."""
        for arm in logs.ARMS:
            for node in self.tolerance_nodes.pop(arm, ()):
                node.remove()
            ts = [t for t in tolerances.get(arm, []) if t.radius_m > 0]
            if not ts:
                continue
            a = np.linspace(0.0, 2 * np.pi, 73)
            ring = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
            z = TABLE_Z + 0.001
            x0, y0 = ts[0].base[:2]
            fan = np.vstack([[0.0, 0.0, 0.0], ring[:-1] * ts[0].radius_m])
            faces = np.array([[0, k, k % 72 + 1] for k in range(1, 73)])
            disk = self.server.scene.add_mesh_simple(f"/tolerance/disk_{arm}", fan, faces, color=ARM_COLOURS[arm],
                                                     opacity=0.25, side="double", position=(x0, y0, z))
            pts = np.concatenate([np.stack([ring[:-1] * t.radius_m, ring[1:] * t.radius_m], axis=1) for t in ts])
            rings = self.server.scene.add_line_segments(f"/tolerance/rings_{arm}", pts, ARM_COLOURS[arm],
                                                        thickness=2.0, thickness_units="screen", position=(x0, y0, z))
            self.tolerance_nodes[arm] = (disk, rings)

    def _add_arrows(self, segs: np.ndarray, cols: np.ndarray, visible: bool) -> None:
        """The pattern's arrows (segs (n, 2, 3) tail, tip [m]; cols (n, 3) uint8) as two batched
        meshes, shafts and heads, under the frame /pattern/arrows."""
        sc = self.server.scene
        self.arrows = sc.add_frame("/pattern/arrows", show_axes=False, visible=visible)
        d = segs[:, 1] - segs[:, 0]
        length = np.linalg.norm(d, axis=1)
        u = d / np.maximum(length, 1e-12)[:, None]
        wxyz = _z_to(u)
        shaft_len = np.maximum(length - ARROW_HEAD_M, 1e-6)
        n = len(segs)
        (sv, sf), (hv, hf) = _arrow_meshes()
        plain = dict(batched_colors=cols, lod="off", cast_shadow=False, receive_shadow=False)
        shaft_scale = np.column_stack([np.full((n, 2), ARROW_SHAFT_M), shaft_len])
        head_scale = np.tile([ARROW_HEAD_RADIUS_M, ARROW_HEAD_RADIUS_M, ARROW_HEAD_M], (n, 1))
        self._arrow_shafts = sc.add_batched_meshes_simple("/pattern/arrows/shafts", sv, sf, batched_wxyzs=wxyz,
                                                          batched_positions=segs[:, 0], batched_scales=shaft_scale,
                                                          **plain)
        sc.add_batched_meshes_simple("/pattern/arrows/heads", hv, hf, batched_wxyzs=wxyz,
                                     batched_positions=segs[:, 0] + u * shaft_len[:, None], batched_scales=head_scale,
                                     **plain)

    def text(self, res) -> str:
        """What is drawn for a ViewResult, read off the scene's own nodes."""
        n_heat = len(self.heat.batched_positions) if self.heat is not None else 0
        n_arrows = len(self._arrow_shafts.batched_positions) if self.arrows is not None else 0
        ghosts = [a for a in logs.ARMS if self.ghost_frames[a].visible]
        disks = [a for a in logs.ARMS if a in self.tolerance_nodes]
        return (f"Scene: {res.view.recording} · robots {', '.join(res.arms)} · heat map {n_heat} voxels · "
                f"{n_arrows} orientation arrows · ghosts {', '.join(ghosts) or 'none'}"
                + (f" · tolerance disks {', '.join(disks)}" if disks else ""))

    def _draw_pattern(self, patterns: dict, show_unvisited: bool, show_arrows: bool) -> str:
        """Heat map, unvisited voxels and arrows of {arm: pattern}, each re-added under its name,
        or removed; returns the legend's HTML."""
        sc = self.server.scene
        wp = next(iter(patterns.values()))
        counts = sum(p.visit_counts for p in patterns.values())
        centres = wp.voxel_centers
        vis = counts > 0
        v, f = _cube(wp.workspace.voxel * 0.92)
        if vis.any():
            self.heat = sc.add_batched_meshes_simple(
                "/pattern/heat",
                v,
                f,
                batched_wxyzs=np.tile([1.0, 0, 0, 0], (int(vis.sum()), 1)),
                batched_positions=centres[vis],
                batched_colors=figures.heat_colours(counts[vis]),
                opacity=0.55,
                cast_shadow=False,
                receive_shadow=False,
            )
            self.heat.on_click(self._on_voxel_click)
        elif self.heat is not None:
            self.heat.remove()
            self.heat = None
        n_un = int((~vis).sum())
        if n_un:
            self.unvisited = sc.add_batched_meshes_simple(
                "/pattern/unvisited",
                v,
                f,
                batched_wxyzs=np.tile([1.0, 0, 0, 0], (n_un, 1)),
                batched_positions=centres[~vis],
                batched_colors=(170, 180, 190),
                opacity=0.08,
                cast_shadow=False,
                receive_shadow=False,
                visible=show_unvisited,
            )
        elif self.unvisited is not None:
            self.unvisited.remove()
            self.unvisited = None
        segs, cols = [], []
        for arm, p in patterns.items():
            sel = p.rep_visited
            if not sel.any():
                continue
            size = p.rep_count[sel].astype(float)
            length = p.workspace.voxel * (0.35 + 0.65 * np.sqrt(size / size.max()))
            tool_z = p.rep_rotations[sel][:, :, 2]  # the tool axis, down the jaws
            start = p.rep_positions[sel]
            segs.append(np.stack([start, start + length[:, None] * tool_z], axis=1))
            cols.append(np.tile(ARM_COLOURS[arm], (sel.sum(), 1)))
        if segs:
            self._add_arrows(np.concatenate(segs), np.concatenate(cols).astype(np.uint8), show_arrows)
        elif self.arrows is not None:
            self.arrows.remove()
            self.arrows = None
        top = int(counts.max()) if counts.size else 0
        if top == 0:
            outside = max(p.n_outside for p in patterns.values())
            return (f"<div style='font-size:0.8em'>No recorded pose lies inside the workspace box "
                    f"({outside} outside): nothing to draw. Move or enlarge the box.</div>")
        return (
            "<div style='font-size:0.8em'>Visits per voxel (log scale)"
            "<div style='height:10px;background:linear-gradient(to right,#1f0c48,#9c2964,#f57d15,#fcffa4)'></div>"
            f"<div style='display:flex;justify-content:space-between'><span>1</span><span>{top}</span></div>"
            + "".join(f"<span style='color:rgb{ARM_COLOURS[a]}'>▶ {a} arm orientations </span>" for a in patterns)
            + "<br>Long arrows: each arm's mean tool approach axis (should come from above)</div>"
        )
