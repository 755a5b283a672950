"""The dashboard's "Study" panel, for ``baseplace serve --study DIR``.

The study's operators are the recordings to choose from; choosing one shows its recording,
heat map and, as ghosts, the optimum the study computed for it (at the study α chosen here;
the pair's bases where the study placed both arms together). "Every operator's optimum" draws
all operators' optima at once as ghosts, a colour per operator, with a legend: placements are
operator-specific, and this is where a cohort shows it. A study with ``team`` adds the team's
placement (one base per arm for every operator), in black, posed in the recording on screen;
with both arms, the team pair's bases (the clearance kept over every operator's recording).
"""

from __future__ import annotations

import threading

import numpy as np
from viser.extras import ViserUrdf

from app import live, robot
from app.base_pose import BasePose
from app.dashboard.views import Ghost, OptimumResult, View
from app.dashboard.worker import Worker
from app.errors import Cancelled
from app.study_manifest import TEAM
from app.study_report import OPERATOR_COLOURS, StudyResults

TEAM_COLOUR = "#222222"


def _rgb(hex_colour: str) -> tuple[float, float, float]:
    return tuple(int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5))


class StudyPanel:
    """GUI folder "Study", the study's optima per recording, and the all-operators ghosts
    (posed by a worker of their own; :meth:`draw` only draws them)."""

    def __init__(self, dash, results: StudyResults):
        self.dash, self.results = dash, results
        m = results.manifest
        self.colours = {op.name: OPERATOR_COLOURS[k % len(OPERATOR_COLOURS)] for k, op in enumerate(m.operators)}
        self.colours[TEAM] = TEAM_COLOUR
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
        self._lock = threading.Lock()
        self._optima: dict = {}
        self._everyone: tuple | None = None  # (request, {(operator, arm): Ghost}, team label) from the worker
        self._asked = None
        self._ghosts: dict = {}  # (operator, arm) → (frame handle, ViserUrdf, its ArmModel)
        self.worker = Worker("study", self._pose_everyone, self._on_everyone, self._on_error)
        self.g_alpha.on_update(lambda _: dash.submit_view())  # the optimum on screen is the study's at this α
        self.g_all.on_update(lambda _: self.follow(dash.view))

    @property
    def alpha(self) -> float:
        return float(self.g_alpha.value)

    def _request(self, view: View) -> tuple:
        return (self.alpha, bool(self.g_all.value), view.pose_rank, view.recording)

    def optimum(self, view: View, compute: bool = True) -> OptimumResult | None:
        """The study's optimum for the recording on screen at the study α (cached), or None;
        compute False: None unless a worker has read it already."""
        key = (view.recording, self.alpha)
        with self._lock:
            if key in self._optima or not compute:
                return self._optima.get(key)
        got = self.results.optimum(*key)
        result = None
        if got is not None:
            settings, arms, pair = got
            patterns = {arm: self.dash.session.pattern(view.recording, arm, settings.workspace) for arm in arms}
            regions = tuple((a, tuple(tuple(v) for v in vs)) for a, vs in settings.port_regions.items())
            study_view = View(view.recording, tuple(arms), settings.alpha, tuple(settings.workspace_center),
                              tuple(settings.workspace_size), settings.voxel, settings.base_z, view.bases,
                              view.contour_theta_deg, clearance=settings.clearance,
                              port_separation=settings.port_separation, port_regions=regions,
                              base_tilt=tuple(sorted(settings.base_tilt.items())))
            result = OptimumResult(study_view, settings, arms=arms, patterns=patterns, pair=pair,
                                   provenance={"sources": {"study": self.results.manifest.name}})
        with self._lock:
            return self._optima.setdefault(key, result)

    # ------------------------------------------------------------------ every operator's optimum

    def follow(self, view: View) -> None:
        """Pose every operator's ghosts for the study α, the checkbox and the view's pose rank,
        unless that is posed or being posed already."""
        request = self._request(view)
        if request != self._asked:
            self._asked = request
            self.worker.submit(request)

    def _pose_everyone(self, request: tuple, cancel, progress) -> tuple[dict, str]:
        """({(operator or TEAM, arm): Ghost}, the team's legend label)."""
        alpha, on, rank, recording = request
        out = {}
        for op in self.results.manifest.operators if on else ():
            got = self.results.optimum(op.name, alpha)
            if got is None:
                continue
            settings, arms, pair = got
            for arm, r in arms.items():
                paired = pair is not None and pair.feasible
                base = BasePose.from_array(pair.bases[arm]) if paired else r.refined.base
                wp = self.dash.session.pattern(op.name, arm, settings.workspace)
                out[(op.name, arm)] = _ghost(wp, settings, arm, base, rank)
            if cancel():
                raise Cancelled("superseded")
        team = self.results.team(alpha) if on else {}
        both = self.results.team_pair(alpha) if on else None
        paired = both is not None and both[1]["feasible"]  # the team pair keeps the clearance: its bases
        for arm, (settings, t) in team.items():
            if arm not in self.dash.session.available_arms(recording):
                continue
            base = BasePose.from_dict(both[1]["bases"][arm] if paired else t["base"])
            wp = self.dash.session.pattern(recording, arm, settings.workspace)
            out[(TEAM, arm)] = _ghost(wp, settings, arm, base, rank)
        objectives = sorted({t["objective"] for _, t in team.values()})
        return out, f"Team placement ({', '.join(objectives)})"

    def _on_everyone(self, generation, request, posed: tuple) -> None:
        self._everyone = (request, *posed)
        self.dash.redraw()

    def _on_error(self, generation, request, exc) -> None:
        self.g_legend.content = f"<div style='font-size:0.8em'>⚠ Could not pose the operators' optima: {exc}</div>"

    def draw(self) -> None:
        """The all-operators ghosts and their legend (inside the dashboard's atomic redraw):
        those posed for what is on screen now, else none."""
        res = self.dash.last_result
        done = self._everyone
        current = done is not None and res is not None and done[0] == self._request(res.view)
        want, team_label = done[1:] if current else ({}, "")
        sc = self.dash.server.scene
        for key in [k for k in self._ghosts if k not in want]:
            frame = self._ghosts.pop(key)[0]
            frame.remove()  # and with it every node of the ghost under it
        for (name, arm), g in want.items():
            if (name, arm) in self._ghosts and self._ghosts[(name, arm)][2] != g.model:  # drawn for another model
                self._ghosts.pop((name, arm))[0].remove()
            if (name, arm) not in self._ghosts:
                node = f"/study/{name}: {arm}"  # one level: no implicit parent left behind on removal
                frame = sc.add_frame(node, show_axes=False)
                urdf = ViserUrdf(self.dash.server, robot.load_urdf(model=g.model), root_node_name=node,
                                 mesh_color_override=(*_rgb(self.colours[name]), 0.45))
                self._ghosts[(name, arm)] = (frame, urdf, g.model)
            frame, urdf, _ = self._ghosts[(name, arm)]
            self.dash.scene.place(frame, (g.base.x, g.base.y, g.base.theta_deg), g.base_z, g.tilt)
            urdf.update_cfg(np.r_[g.q, 0.35])
        shown = sorted({name for name, _ in want if name != TEAM})
        label = lambda n: n if n != TEAM else team_label  # noqa: E731
        shown += [TEAM] if any(name == TEAM for name, _ in want) else []
        self.g_legend.content = ("" if not shown else "<div style='font-size:0.8em'>Every operator's optimum at "
                                 f"α = {self.alpha:g}: " + " ".join(
                                     f"<span style='color:{self.colours[n]}'>■ {label(n)}</span>" for n in shown)
                                 + "</div>")


def _ghost(wp, settings, arm: str, base: BasePose, rank: int) -> Ghost:
    """A study optimum's ghost at ``base``, posed in the ranked pose of its pattern."""
    q = live.posed(wp, settings, arm, base.to_array(), rank)
    return Ghost(base, settings.base_z, q, settings.tilt(arm), settings.arm_model(arm))
