"""The dashboard's "Study" panel, for ``baseplace serve --study DIR``.

The study's operators are the recordings to choose from; choosing one shows its recording,
heat map and, as ghosts, the optimum the study computed for it (at the study α chosen here;
the pair's bases where the study placed both arms together). "Every operator's optimum" draws
all operators' optima at once as ghosts, a colour per operator, with a legend: placements are
operator-specific, and this is where a cohort shows it.
"""

from __future__ import annotations

import numpy as np
from viser.extras import ViserUrdf

from app import robot
from app.base_pose import BasePose
from app.dashboard.state import OptimumResult, View
from app.study import OPERATOR_COLOURS, StudyResults


def _rgb(hex_colour: str) -> tuple[float, float, float]:
    return tuple(int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5))


class StudyPanel:
    """GUI folder "Study", the study's optima per recording, and the all-operators ghosts."""

    def __init__(self, dash, results: StudyResults):
        self.dash, self.results = dash, results
        m = results.manifest
        self.colours = {op.name: OPERATOR_COLOURS[k % len(OPERATOR_COLOURS)] for k, op in enumerate(m.operators)}
        gui = dash.server.gui
        alphas = results.alphas() or list(m.alphas)
        with gui.add_folder("Study"):
            self.g_info = gui.add_markdown(
                f"**{m.name}**: {len(m.operators)} operators ({', '.join(o.name for o in m.operators)}), "
                f"arms {', '.join(m.units)}, α {', '.join(f'{a:g}' for a in m.alphas)}; "
                f"{len(results.records)} finished jobs.")
            self.g_alpha = gui.add_dropdown("Study α", options=tuple(f"{a:g}" for a in alphas),
                                            initial_value=f"{alphas[0]:g}")
            self.g_all = gui.add_checkbox("Every operator's optimum", False)
            self.g_legend = gui.add_html("")
        self._optima: dict = {}
        self._ghosts: dict = {}  # (operator, arm) → (frame handle, ViserUrdf)
        for h in (self.g_alpha, self.g_all):
            h.on_update(lambda _: dash.redraw())

    @property
    def alpha(self) -> float:
        return float(self.g_alpha.value)

    def optimum(self, view: View) -> OptimumResult | None:
        """The study's optimum for the recording on screen at the study α (cached), or None."""
        key = (view.recording, self.alpha)
        if key not in self._optima:
            got = self.results.optimum(*key)
            if got is None:
                self._optima[key] = None
            else:
                settings, arms, pair = got
                patterns = {arm: self.dash.session.pattern(view.recording, arm, settings.workspace) for arm in arms}
                regions = tuple((a, tuple(tuple(v) for v in vs)) for a, vs in settings.port_regions.items())
                study_view = View(view.recording, tuple(arms), settings.alpha, tuple(settings.workspace_center),
                                  tuple(settings.workspace_size), settings.voxel, settings.base_z, view.bases,
                                  view.contour_theta_deg, clearance=settings.clearance,
                                  port_separation=settings.port_separation, port_regions=regions)
                self._optima[key] = OptimumResult(study_view, settings, arms=arms, patterns=patterns, pair=pair,
                                                  provenance={"sources": {"study": self.results.manifest.name}})
        return self._optima[key]

    def draw(self) -> None:
        """The all-operators ghosts and their legend (inside the dashboard's atomic redraw)."""
        want = {}
        if self.g_all.value:
            for op in self.results.manifest.operators:
                got = self.results.optimum(op.name, self.alpha)
                if got is None:
                    continue
                settings, arms, pair = got
                for arm, r in arms.items():
                    if pair is not None and pair.feasible:
                        g = BasePose.from_array(pair.bases[arm]).to_dict()
                    else:
                        g = r.refined
                    want[(op.name, arm)] = (g, settings)
        sc = self.dash.server.scene
        for key in [k for k in self._ghosts if k not in want]:
            frame, _ = self._ghosts.pop(key)
            frame.remove()  # and with it every node of the ghost under it
        for (name, arm), (g, settings) in want.items():
            if (name, arm) not in self._ghosts:
                node = f"/study/{name}: {arm}"  # one level: no implicit parent left behind on removal
                frame = sc.add_frame(node, show_axes=False)
                urdf = ViserUrdf(self.dash.server, robot.URDF_PATH, root_node_name=node,
                                 mesh_color_override=(*_rgb(self.colours[name]), 0.45))
                self._ghosts[(name, arm)] = (frame, urdf)
            frame, urdf = self._ghosts[(name, arm)]
            self.dash.place(frame, (g["x"], g["y"], g["theta_deg"]), settings.base_z)
            wp = self.dash.session.pattern(name, arm, settings.workspace)
            urdf.update_cfg(np.r_[self.dash.ghost_pose(wp, g, settings.base_z), 0.35])
        shown = sorted({name for name, _ in want})
        self.g_legend.content = ("" if not shown else "<div style='font-size:0.8em'>Every operator's optimum at "
                                 f"α = {self.alpha:g}: " + " ".join(
                                     f"<span style='color:{self.colours[n]}'>■ {n}</span>" for n in shown) + "</div>")
