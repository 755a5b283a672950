"""The dashboard's drawing (a part of :class:`app.dashboard.server.Dashboard`): every redraw of the scene, the
maps and the texts, from what the workers computed; nothing is computed here."""

from __future__ import annotations

import numpy as np

from app import logs, maps
from app.dashboard import figures, readouts, views
from app.dashboard.views import View


class Drawing:
    """The dashboard's drawing: a part of the Dashboard, which holds its state."""

    def _draw_workspace(self, view: View, patterns: dict) -> None:
        """The workspace box and the working pattern (inside the draw lock and server.atomic())."""
        box = view.workspace  # where its voxels are: on the lattice, whole voxels
        self.scene.workspace_box.dimensions = tuple(box.box_size)
        self.scene.workspace_box.position = tuple(box.box_center)
        c = self.controls
        legend = self.scene.draw_patterns(patterns, bool(c.g_show_unvisited.value), bool(c.g_show_arrows.value))
        if legend is not None:
            self.controls.g_legend.content = legend

    def _draw_first_patterns(self, view: View, patterns: dict) -> None:
        with self.draw_lock, self.server.atomic():
            if self.last_result is not None:  # the first view was drawn meanwhile
                return
            self._draw_workspace(view, patterns)
            self.controls.g_scene.content = (f"Scene: {view.recording} · working pattern drawn · scores follow once "
                                             "the kernels are ready")

    def redraw(self) -> None:
        """Draw the newest results: nodes only, from what the workers computed."""
        with self.draw_lock, self.server.atomic():
            res = self.last_result
            if res is None:
                return
            view = res.view
            self._draw_workspace(view, {arm: av.pattern for arm, av in res.arms.items()})
            sc = self.scene
            opt = self._optimum_for(view, compute=False)
            stale = bool(opt and opt.differences(view))
            pv = self.current_pair(view)
            placements = views.ghost_placements(opt, view)
            ghosts = self._ghosts_for(opt, view, pv, placements)
            # The tolerance drawn is that of the ghosts drawn: none without them.
            tolerances = views.ghost_tolerance(opt, {a: p for a, p in placements.items()
                                                     if ghosts is not None and a in ghosts.arms})
            posed = {}  # arm → Ghost, as drawn
            scores = []
            for arm in logs.ARMS:
                av = res.arms.get(arm)
                # The Set-up view shows the placement alone: the ghosts, no robot in a replay pose.
                sc.robot_frames[arm].visible = av is not None and not self.setup.on
                self.controls.g_maps[arm].visible = av is not None
                ghost = ghosts.arms.get(arm) if (ghosts is not None and av is not None) else None
                sc.ghost_frames[arm].visible = ghost is not None
                if av is None:
                    sc.remove_reach(arm)
                    continue
                sc.place(sc.robot_frames[arm], av.base, view.base_z, view.tilt(arm))
                sc.draw_model("robots", arm, view.model(arm)).update_cfg(np.r_[av.q, 0.35])
                sc.draw_reach(arm, av)
                if ghost is not None:
                    # The optimum's own pattern and base height, not the view's: the ghost is
                    # the placement that was optimised, posed as it was scored.
                    sc.place(sc.ghost_frames[arm], (ghost.base.x, ghost.base.y, ghost.base.theta_deg), ghost.base_z,
                             ghost.tilt)
                    sc.draw_model("ghosts", arm, ghost.model).update_cfg(np.r_[ghost.q, 0.35])
                    posed[arm] = ghost
                reach = av.parts.reachable.mean() if len(av.parts.reachable) else 0.0
                scores.append(f"**{arm}**: score {av.score:.1f}, reachable {av.parts.reachable.sum()}/"
                              f"{len(av.parts.reachable)} ({reach:.0%}){av.note}")
                self._draw_map(arm, av, view, placements.get(arm), stale, pv, tolerances)
            self.drawn_ghosts = posed
            # The move is the recommendation's, with the ghosts that show it.
            moves = {arm: m for arm, m in opt.recommendation.moves.items() if arm in posed} if posed and opt else {}
            sc.draw_moves(moves)
            tolerances = {arm: ts for arm, ts in tolerances.items() if arm in posed}
            sc.draw_tolerance(tolerances)
            self.setup.draw(posed, tolerances, moves, opt.stale(view) if posed else [])
            sc.show_pattern(not self.setup.on)
            self.controls.g_scores.content = "  \n".join(scores)
            self.clearance.draw(res, pv, ghosts is not None and pv is not None and ghosts is pv.ghosts)
            self.controls.g_frame_note.content = f"Frame: {res.frame_note}"
            sc.draw_approach(res.approach)
            self._draw_optimum_texts(view, opt, pv, tolerances)
            if self.study is not None:
                self.study.draw()
            self.controls.g_scene.content = sc.text(res) + self.setup.text()
        self.replay.refresh()  # its timeline and time range follow what is drawn, before Play too

    def _draw_map(self, arm: str, av, view: View, where, stale: bool, pv, tolerances: dict) -> None:
        """The arm's score map, with the optimum's marker (``where``: its placement or None), the
        other arm's coupling and the level contours; redrawn only when something in it changed."""
        marker = None if where is None else (where[0].x, where[0].y, where[0].theta_deg, stale)
        coupling = self._coupling(view, pv, arm)
        # The level contours belong on a map of the optimum's own Θ and settings only.
        tols = () if stale else tuple(t for t in tolerances.get(arm, [])
                                      if abs(np.degrees(t.base[2]) - av.theta_deg) < 0.05)
        key = (view.recording, view.alpha, av.base, av.theta_deg, marker, tols,
               None if coupling is None else (coupling["threshold"], coupling["other_port"],
                                              coupling["separation"]))
        # The arrays by identity, and held here: an id() could name a newer array.
        arrays = (av.contour_parts, None if coupling is None else coupling["clearance"][2])
        drawn = self._drawn_maps.get(arm)
        if not (drawn and drawn[0][0] is arrays[0] and drawn[0][1] is arrays[1]
                and drawn[1] == key):  # redraw only what changed
            self.controls.g_maps[arm].image = figures.contour_image(
                av, None if where is None else dict(where[0].to_dict(), stale=stale),
                f"{view.recording}: {arm} arm, Θ = {av.theta_deg:.1f}°, α = {view.alpha:.2f}"
                + (f" ({len(av.contour_x)}² bases)" if len(av.contour_x) < maps.CONTOUR_RESOLUTION else ""),
                coupling, tols)
            self._drawn_maps[arm] = (arrays, key)

    def _draw_optimum_texts(self, view: View, opt, pv, tolerances: dict) -> None:
        """The recommendation's box and the Optimise panel's text, for the optimum shown."""
        shown = self.optimum if self.optimum is not None else opt
        if shown is not None:
            running = self._optimising is not None
            self.controls.g_recommendation.content = readouts.recommendation_text(shown, view, running)
            self.controls.g_place_again.visible = bool(shown.stale(view)) and not running
            self.controls.g_optimum.content = readouts.optimum_text(
                shown, view, running, views.pair_at_view_alpha(shown, view, pv)) + (
                "\n\n" + readouts.tolerance_text(tolerances) if tolerances else "")

    def _ghosts_for(self, opt, view: View, pv, placements: dict):
        """The GhostSet a worker computed for what is on screen now, or None (not yet: no ghost
        is drawn rather than one of another state)."""
        for gs in (pv.ghosts if pv is not None else None, self.last_result.ghosts, self._opt_ghosts):
            if gs is not None and gs.matches(opt, placements, view.pose_rank):
                return gs
        return None

    @staticmethod
    def _coupling(view: View, pv, arm: str) -> dict | None:
        """What an arm's score map shows of the other arm (see contour_image), or None."""
        if pv is None:
            return None
        other = "right" if arm == "left" else "left"
        ob = view.bases[other]
        return {"clearance": pv.maps[arm], "threshold": pv.settings.clearance, "other_port": (ob[0], ob[1]),
                "separation": pv.settings.port_separation, "region": pv.settings.port_region(arm).vertices}
