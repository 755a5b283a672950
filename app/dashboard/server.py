"""The Viser dashboard: the working pattern in 3D, live controls, score maps, ghost robots.

``main()`` builds the scene and the GUI; GUI callbacks only read the controls into a new
:class:`~app.dashboard.state.View` and submit it to a background worker. Workers draw their
results on the shared scene, so every connected browser sees the same state, and a browser
that connects later gets the current scene.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque

import numpy as np
import viser
from scipy.spatial.transform import Rotation

from app import logs, scoring, study
from app.dashboard import figures, readouts, state, viser_adapter
from app.dashboard.clearance_panel import ClearancePanel
from app.dashboard.controls import Controls, NumberGuard, base_to_controls
from app.dashboard.data_panel import DataPanel
from app.dashboard.model_panel import ModelPanel
from app.dashboard.replay_panel import ReplayPanel
from app.dashboard.scene import ARM_COLOURS, Scene
from app.dashboard.setup_view import SetupViewPanel
from app.dashboard.state import (
    CONTOUR_RESOLUTION,
    MAX_UPLOAD_BYTES,
    MAX_UPLOADS,
    OptimumResult,
    Session,
    View,
    ViewResult,
    default_view,
    display_name,
    export_filename,
    export_notice,
    export_zip,
)
from app.dashboard.study_panel import StudyPanel
from app.dashboard.worker import Worker
from app.datafolder import DataFolder
from app.settings import Settings

log = logging.getLogger("baseplace.dashboard")
MAX_NOTICES = 3  # notifications a page shows at once
NOTICE_S, ERROR_NOTICE_S = 6.0, 20.0  # each closes by itself after this long [s]
#: The usual camera, from the workspace centre [m]: where it stands and where it looks.
CAMERA_FROM_M = np.array([-1.55, -0.45, 1.05])
CAMERA_AT_M = np.array([0.0, -0.14, 0.2])

class Dashboard:
    """Scene, GUI and workers of one server. Handles live here; callbacks only submit work.

    Every drawing is made from a result and the settings it was computed with, and each
    redraw replaces or removes every node it owns inside ``server.atomic()``, so what a
    browser shows is always one consistent, current state.

    The 3D nodes are the :class:`~app.dashboard.scene.Scene`'s (``scene``). The panels
    (clearance_panel, model_panel, replay_panel, study_panel) use only public members:
    ``server``, ``session``, ``scene``, ``controls``, the other panels (``clearance``,
    ``models``, ``replay``), ``view``, ``last_result``, ``drawn_ghosts``, ``draw_lock`` (held
    while drawing), ``redraw()``, ``notify()``, ``submit_view()`` and ``current_pair()``.
    """

    def __init__(self, session: Session, host: str = "127.0.0.1", port: int = 8080, study=None, data=None):
        """study: an app.study.StudyResults to browse (``serve --study``), or None; data: an
        app.datafolder.DataFolder whose recordings to offer (``serve --data``), or None."""
        scoring.compile_in_background()  # a first run after install compiles while the page loads
        self.session = session
        self.server = viser.ViserServer(host=host, port=port, label="baseplace")
        self.view: View = default_view(session)
        self.last_result: ViewResult | None = None
        self.optimum: OptimumResult | None = None
        self.draw_lock = threading.Lock()
        self._submit_lock = threading.Lock()  # read the controls and submit as one step
        self._status_lock = threading.Lock()  # the status line and the progress bar change together
        self._optimising: View | None = None  # the view of the optimisation in flight
        self._warned: set = set()  # (recording, frame, warning) already notified
        self._notices: dict = {}  # client id → deque of ((title, body), NotificationHandle) shown
        self._notice_lock = threading.Lock()
        self._started_s = time.perf_counter()
        self._first_view_logged = False
        self._drawn_maps: dict = {}  # arm → what its map image was drawn from
        self.drawn_ghosts: dict = {}  # arm → state.Ghost as drawn
        self._opt_ghosts = None  # state.GhostSet of a new optimum, posed on the optimisation worker
        self.scene = Scene(self.server, self.view, self._on_voxel_click)
        recorded = session.recorded_setup(self.view.recording) is not None
        self.controls = Controls(self.server.gui, self.view, self.session.names(),
                                 robots_at="recorded set-up" if recorded else "range centre")
        self._wire_gui()
        self.clearance = ClearancePanel(self, ARM_COLOURS)
        self.models = ModelPanel(self)
        self.replay = ReplayPanel(self)
        self.setup = SetupViewPanel(self, self.server.gui, ARM_COLOURS)
        self.study = StudyPanel(self, study) if study is not None else None
        self.data = DataPanel(self, data) if data is not None else None
        self.guard = NumberGuard([*self.controls.numbers(), *self.clearance.numbers()])
        self.live = Worker("live", self._compute_view, self._on_view, self._on_error, self._on_live_progress)
        self.pair_view = None  # state.PairView of the newest view with both arms, once computed
        self.pairs = Worker("clearance", session.compute_pair, self._on_pair, self._on_pair_error)
        self._answered = False  # the optimisation in flight has shown its exact answer
        self.opt = Worker("optimise", self._compute_optimum, self._on_optimum, self._on_error,
                          self._on_opt_progress, self._on_opt_cancelled)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        # viser buffers a whole upload before on_upload fires; refuse an oversized one as soon as
        # the browser announces its size. (viser has no public hook for this: the handler sits
        # beside viser's own on the websocket, and drops the transfer viser just registered.)
        viser_adapter.on_upload_announced(self.server, self._refuse_oversized_upload)
        self.submit_view()

    def workers(self) -> list:
        """Every background worker of this dashboard."""
        return [self.live, self.pairs, self.opt] + [p.worker for p in (self.study, self.data) if p is not None]

    def wait_idle(self, timeout: float = 120.0) -> bool:
        """Block until no worker has anything to do and the replay has carried out its requests:
        what is drawn is then the state of the controls (for tests and scripts)."""
        deadline = time.monotonic() + timeout
        while True:  # a worker's result submits to another (view → clearance): wait until all are idle at once
            for w in self.workers():
                if not w.wait_idle(max(0.0, deadline - time.monotonic())):
                    return False
            if not self.replay.wait_idle(max(0.0, deadline - time.monotonic())):
                return False
            if not any(w.busy for w in self.workers()):
                return True

    def stop(self) -> None:
        self.replay.stop()
        for w in self.workers():
            w.stop()
        self.server.stop()

    # ------------------------------------------------------------------ GUI

    def _wire_gui(self) -> None:
        """The controls' callbacks: each only submits work or asks for a redraw."""
        c = self.controls
        for h in c.live():
            h.on_update(lambda _, h=h: self.control_changed(h))
        c.g_robust.on_update(lambda _: self.control_changed(c.g_robust, submit=False))  # read at Optimise
        c.g_frame.on_update(lambda _: c.enable_custom_frame())
        c.g_robots_at.on_update(lambda _: self._set_robots())
        c.g_recording.on_update(lambda _: self._set_robots() if c.g_robots_at.value == "recorded set-up" else None)
        for h in (c.g_show_unvisited, c.g_show_arrows):
            h.on_update(lambda _: self.redraw())
        c.g_upload.on_upload(self._on_upload)
        c.g_optimise.on_click(lambda _: self.submit_optimum())
        c.g_place_again.on_click(lambda _: self.submit_optimum())
        c.g_cancel.on_click(lambda _: self.opt.cancel())
        c.g_export.on_click(self._on_export)
        c.g_reset.on_click(lambda _: self.setup.toggle() if self.setup.on else
                           [self.reset_camera(client) for client in self.server.get_clients().values()])

    # ------------------------------------------------------------------ callbacks: state only

    def read_view(self) -> View:
        return self.controls.read_view(self.session, {**self.clearance.read(), **self.models.read()})

    def submit_view(self) -> int:
        # viser runs callbacks on many threads: reading the controls and submitting is one
        # step, so the view submitted last is always the one read last.
        with self._submit_lock:
            try:
                self.view = self.read_view()
            except ValueError as exc:  # a recording dropped between two callbacks, a malformed port region
                self.notify("Could not update", str(exc), error=True)
                with self._status_lock:
                    self._show_status(f"⚠ {exc}  \nShowing the last good result.", 0.0)
                return self.live.generation
            if not self.view.arms:
                self.notify("Nothing to show", f"{self.view.recording} has no {self.controls.g_arm.value} arm.",
                            error=True)
                return self.live.generation
            return self.live.submit(self.view)

    def control_changed(self, handle, submit: bool = True) -> None:
        """A control changed: a bad number is refused (the control set back on every page, the
        user told, one log line) and never computed; anything else submits the view (a live
        control's: ``submit``)."""
        why = self.guard.admit(handle) if self.guard.guards(handle) else None
        if why is not None:
            self.notify("Value refused", f"{why}; it is back at its last good value.", error=True)
            log.warning("refused: %s", why)
            return
        if submit:
            self.submit_view()

    def _set_robots(self) -> None:
        """Move the base sliders (and so the robots) to the recorded set-up or the range centres;
        each slider's change submits the view as a hand would."""
        c = self.controls
        if c.g_robots_at.value == "custom":
            return
        bases, base_z = state.range_centres(), None
        if c.g_robots_at.value == "recorded set-up":
            try:
                recorded = self.session.recorded_setup(c.g_recording.value, self.view.frame)
            except ValueError as exc:
                self.notify("Could not place the robots", str(exc), error=True)
                return
            if recorded is None:
                self.notify("No recorded set-up", f"{c.g_recording.value} does not say where its arms were (a ROS "
                            "bag with local poses, joint values or set-up joints does); the robots stay.")
                return
            bases, base_z = {**bases, **recorded[0]}, recorded[1]
        outside = []
        for arm, base in bases.items():
            for h, v in zip(c.g_base[arm], base_to_controls(base)):
                if not h.min <= v <= h.max:
                    outside.append(f"{h.label} = {v:g} (range {h.min:g} … {h.max:g})")
                h.value = min(max(v, h.min), h.max)
        if base_z is not None:
            if not c.g_base_z.min <= base_z <= c.g_base_z.max:
                outside.append(f"{c.g_base_z.label} = {base_z:g}")
            c.g_base_z.value = min(max(base_z, c.g_base_z.min), c.g_base_z.max)
        if outside:
            self.notify("The recorded set-up lies outside the controls",
                        "; ".join(outside) + ": the sliders hold the nearest values, not the recorded set-up.",
                        error=True)

    def submit_optimum(self) -> int:
        with self._submit_lock:
            try:
                view = self.read_view()
            except ValueError as exc:
                self.notify("Could not optimise", str(exc), error=True)
                return self.opt.generation
            budget = self.controls.g_budget.value
            with self._status_lock:
                self._optimising = view
                self._answered = False
                self.controls.g_cancel.disabled = False
                self.controls.g_optimise.disabled = True
                self._show_status(f"Optimising {view.recording} ({', '.join(view.arms)}; {budget}) — 0 %", 0.0)
            return self.opt.submit((view, budget))

    def _on_upload(self, event) -> None:
        f = self.controls.g_upload.value
        try:
            name, dropped = self.session.add_upload(f.name, f.content)
        except (logs.LogFormatError, ValueError) as exc:
            more = f" {self.open_instead()}" if isinstance(exc, state.UploadTooLarge) else ""
            self.notify("Could not read the recording", str(exc) + more, error=True, client=event.client)
            return
        self.recording_added(name, dropped, event.client)

    def recording_added(self, name: str, dropped: list, client=None) -> None:
        """A recording the user brought (an upload, a file opened from the data folder) is in the
        session: choose it, start at its recorded set-up where it has one, and say what it holds."""
        self.controls.g_recording.options = self.session.names()
        self.controls.g_recording.value = name  # a new, unique name: triggers submit_view through on_update
        if self.session.recorded_setup(name) is not None:  # a bag that says where its arms were: start there
            self.controls.g_robots_at.value = "recorded set-up"
        self.notify("Recording loaded", f"{name}: " + self.session.recording(name)[0].summary(), client=client)
        if dropped:
            self.notify("Older recordings dropped", f"At most {MAX_UPLOADS} uploaded or opened recordings are kept; "
                        "dropped: " + ", ".join(dropped), client=client)

    def _refuse_oversized_upload(self, client_id, message: viser_adapter.FileTransferStartUpload) -> None:
        if message.size_bytes <= MAX_UPLOAD_BYTES:
            return
        viser_adapter.drop_upload(self.server, message.transfer_uuid)
        client = self.server.get_clients().get(client_id)
        if client is not None:
            self.notify("Could not read the recording",
                        f"{display_name(message.filename)}: {message.size_bytes / 2**20:.1f} MB is over the "
                        f"{MAX_UPLOAD_BYTES // 2**20} MB upload limit; nothing of it was kept. {self.open_instead()}",
                        error=True, client=client)

    def open_instead(self) -> str:
        """How to open a recording too large to upload."""
        if self.data is not None:
            return (f"Copy it into the data folder, {self.data.folder.root}, and open it from \"Open from the data "
                    "folder\" (large bags load from disk with a progress bar).")
        return ("Start the dashboard with `baseplace serve --data DIR`, DIR a folder that holds it, and open it from "
                "\"Open from the data folder\".")

    def _on_export(self, event) -> None:
        opt = self.optimum
        if opt is None:
            return
        try:
            data = export_zip(opt, self.read_view())
        except Exception as exc:
            log.exception("export failed")
            self.notify("Export failed", str(exc), error=True, client=event.client)
            return
        event.client.send_file_download(export_filename(opt), data, save_immediately=True)
        notice = export_notice(opt, self.read_view())
        self.notify("Exported", f"{export_filename(opt)}: the recommendation for {opt.recording}."
                    + (f" ⚠ {notice}" if notice else ""), error=bool(notice), client=event.client)

    def _on_voxel_click(self, event) -> None:
        res = self.last_result
        if res is None:
            return
        ws = next(iter(res.arms.values())).pattern.workspace
        visited = np.flatnonzero(sum(av.pattern.visit_counts for av in res.arms.values()))
        v = ws.first_hit(np.asarray(event.ray_origin), np.asarray(event.ray_direction), visited)
        if v is None:
            return
        lines = [f"**Voxel {v}** at ({', '.join(f'{c * 100:.0f}' for c in ws.voxel_centers()[v])}) cm"]
        for arm, av in res.arms.items():
            wp = av.pattern
            sel = np.flatnonzero(wp.rep_voxel == v)
            lines.append(f"*{arm} arm*: {int(wp.visit_counts[v])} visits, "
                         f"{int(wp.rep_visited[sel].sum()) if wp.visit_counts[v] else 0} clusters")
            if not wp.visit_counts[v]:
                continue
            for i in sel:
                rv = Rotation.from_matrix(wp.rep_rotations[i]).as_rotvec()
                p = av.parts
                state_text = (f"JM {p.joint_margin[i]:.2f} · LM {p.lm[i]:.2f} · AM {p.am[i]:.2f}" if p.reachable[i]
                              else "unreachable from the current base")
                lines.append(
                    f"- {int(wp.rep_count[i])} samples, rotvec ({', '.join(f'{x:.2f}' for x in rv)}): {state_text}"
                )
        self.controls.g_voxel_info.content = "  \n".join(lines)

    def _on_connect(self, client) -> None:
        self.setup.point_camera(client)  # the usual view, or the set-up view when it is on

    def _on_disconnect(self, client) -> None:
        with self._notice_lock:
            self._notices.pop(client.client_id, None)

    def reset_camera(self, client) -> None:
        """The usual view: both robots whole, from the foot of the table, a little from the right
        arm's side; the look-at shifted so that the scene sits left of the GUI panel (the page's
        right is −y from here)."""
        c = np.asarray(self.view.workspace_center)
        client.camera.up_direction = (0.0, 0.0, 1.0)
        client.camera.position = tuple(c + CAMERA_FROM_M)
        client.camera.look_at = tuple(c + CAMERA_AT_M)

    # ------------------------------------------------------------------ worker results (worker threads)

    def notify(self, title: str, body: str, error: bool = False, client=None) -> None:
        """A notification on one page (client) or on every page. Each closes by itself (an
        error after longer); a page shows at most MAX_NOTICES, the oldest closed for a new one,
        and the same notice again replaces itself instead of stacking."""
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            with self._notice_lock:
                shown = self._notices.setdefault(c.client_id, deque())
                for old in [n for n in shown if n[0] == (title, body)]:
                    shown.remove(old)
                    old[1].remove()
                while len(shown) >= MAX_NOTICES:
                    shown.popleft()[1].remove()  # one the page closed already is removed again: harmless
                shown.append(((title, body), c.add_notification(
                    title, body, color="red" if error else "blue",
                    auto_close_seconds=ERROR_NOTICE_S if error else NOTICE_S)))

    def _show_status(self, text: str, fraction: float) -> None:
        """Status line and progress bar, always together (call with _status_lock held)."""
        with self.server.atomic():
            self.controls.g_progress.value = 100.0 * fraction
            self.controls.g_status.content = text

    def _on_error(self, generation, request, exc) -> None:
        msg = str(exc) or type(exc).__name__
        live = isinstance(request, View)
        self.notify("Could not update" if live else "Optimisation failed", msg, error=True)
        with self._status_lock:
            if not live:
                self._optimising = None
                self.controls.g_cancel.disabled, self.controls.g_optimise.disabled = True, False
            if self._optimising is None:
                self._show_status(f"⚠ {msg}  \nShowing the last good result.", 0.0)

    def _on_live_progress(self, generation, stage, fraction) -> None:
        with self._status_lock:
            if self._optimising is None:  # an optimisation owns the bar while it runs
                text = stage if stage == scoring.COMPILE_NOTE else f"{stage} — {100 * fraction:.0f} %"
                self._show_status(f"Updating {self.view.recording}: {text}", fraction)

    def _on_opt_progress(self, generation, label, overall) -> None:
        with self._status_lock:
            if self._optimising is not None:
                doing = "the exact answer is shown; the surrogates run" if self._answered else "optimising"
                self._show_status(f"{self._optimising.recording}: {doing}: {label} — {100 * overall:.0f} %", overall)

    def _on_opt_cancelled(self, generation, request) -> None:
        with self._status_lock:
            self._optimising = None
            self.controls.g_cancel.disabled, self.controls.g_optimise.disabled = True, False
            self._show_status(
                "Optimisation cancelled; the exact answer stays, without the surrogates."
                if self._answered
                else "Optimisation cancelled; the previous result stays.",
                0.0,
            )

    def _compute_optimum(self, request, cancel, progress) -> OptimumResult:
        """The optimisation worker's job: the exact answer is drawn as soon as it is known."""
        return self.session.compute_optimum(request, cancel, progress,
                                            on_answer=lambda result: None if cancel() else self._on_answer(result))

    def _on_answer(self, result: OptimumResult) -> None:
        with self._status_lock:
            if result.view is not self._optimising:  # another optimisation was submitted meanwhile
                return
            self.optimum = result
            self._answered = True
            self.controls.g_export.disabled = False
            self.controls.g_export.label = f"Export result ({result.recording}, answer)"
            self._show_status(f"{result.recording}: the exact answer is shown; the surrogates run.", 0.5)
        self._follow_optimum(result)

    def _follow_optimum(self, result: OptimumResult) -> None:
        """A new optimum (on the optimisation worker): pose its ghosts here, draw, and let the
        clearance worker follow."""
        res = self.last_result
        if res is not None:
            self._opt_ghosts = self.session.ghosts(result, res.view)
        self.redraw()
        if res is not None:
            self.pairs.submit((res, self._optimum_for(res.view)))

    def _on_view(self, generation, view: View, result: ViewResult) -> None:
        self.last_result = result
        self.redraw()
        if not self._first_view_logged:  # when the page first has everything: the one line a user waits for
            self._first_view_logged = True
            log.info("first view up to date, %.1f s after start: %s", time.perf_counter() - self._started_s,
                     view.recording)
        self.pairs.submit((result, self._optimum_for(view)))  # the clearance follows the view
        if self.study is not None:
            self.study.follow(view)
        fresh = [w for w in result.warnings if (view.recording, view.frame, w) not in self._warned]
        if fresh:  # once per recording and frame, not on every slider move
            self._warned.update((view.recording, view.frame, w) for w in fresh)
            self.notify(f"Check the recording {view.recording}", "\n\n".join(fresh), error=True)
        with self._status_lock:
            if self._optimising is None:
                self._show_status(f"Up to date ({result.seconds:.2f} s): {result.view.recording}", 1.0)

    def _on_pair(self, generation, request, result) -> None:
        self.pair_view = result
        self.redraw()

    def _on_pair_error(self, generation, request, exc) -> None:
        self.notify("Could not check the two arms", str(exc) or type(exc).__name__, error=True)

    def _optimum_for(self, view: View, compute: bool = True):
        """The optimum to draw for the recording on screen: this session's own optimisation of
        it, else the study's result for it (serve --study; compute False: only if a worker has
        read it already), else None."""
        if self.optimum is not None and self.optimum.recording == view.recording:
            return self.optimum
        return self.study.optimum(view, compute) if self.study is not None else None

    def current_pair(self, view: View):
        """The PairView computed for this very view, or None (not yet, or one arm only)."""
        pv = self.pair_view
        return pv if pv is not None and pv.view == view else None

    def _on_optimum(self, generation, request, result: OptimumResult) -> None:
        self.optimum = result
        with self._status_lock:
            self._optimising = None
            c = self.controls
            c.g_cancel.disabled, c.g_optimise.disabled, c.g_export.disabled = True, False, False
            c.g_export.label = f"Export result ({result.recording})"
            self._show_status(f"Optimum found for {result.recording}.", 1.0)
        self._follow_optimum(result)  # the ghosts, the clearance, and the pair at the α on screen
        warnings = [w for r in result.arms.values() for w in r.warnings] + (
            result.pair.warnings() if result.pair else []
        )
        if warnings:
            self.notify(f"Check the optimum for {result.recording}", "\n\n".join(warnings), error=True)

    # ------------------------------------------------------------------ drawing

    def _draw_workspace(self, view: View, patterns: dict) -> None:
        """The workspace box and the working pattern (inside the draw lock and server.atomic())."""
        self.scene.workspace_box.dimensions = view.workspace_size
        self.scene.workspace_box.position = view.workspace_center
        c = self.controls
        legend = self.scene.draw_patterns(patterns, bool(c.g_show_unvisited.value), bool(c.g_show_arrows.value))
        if legend is not None:
            self.controls.g_legend.content = legend

    def _compute_view(self, view: View, cancel, progress) -> ViewResult:
        """The live worker's job. Until the first view is drawn, its patterns are drawn as soon
        as they exist: the page shows the working pattern while a first run compiles."""
        first = self.last_result is None
        return self.session.compute_view(view, cancel, progress, optimum=self._optimum_for(view),
                                         on_patterns=(lambda p: self._draw_first_patterns(view, p)) if first else None)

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
            placements = state.ghost_placements(opt, view)
            ghosts = self._ghosts_for(opt, view, pv, placements)
            # The tolerance drawn is that of the ghosts drawn: none without them.
            tolerances = state.ghost_tolerance(opt, {a: p for a, p in placements.items()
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
                where = placements.get(arm)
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
                        + (f" ({len(av.contour_x)}² bases)" if len(av.contour_x) < CONTOUR_RESOLUTION else ""),
                        coupling, tols)
                    self._drawn_maps[arm] = (arrays, key)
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
            shown = self.optimum if self.optimum is not None else opt
            if shown is not None:
                running = self._optimising is not None
                self.controls.g_recommendation.content = readouts.recommendation_text(shown, view, running)
                self.controls.g_place_again.visible = bool(shown.stale(view)) and not running
                self.controls.g_optimum.content = readouts.optimum_text(
                    shown, view, running, state.pair_at_view_alpha(shown, view, pv)) + (
                    "\n\n" + readouts.tolerance_text(tolerances) if tolerances else "")
            if self.study is not None:
                self.study.draw()
            self.controls.g_scene.content = sc.text(res) + self.setup.text()
        self.replay.refresh()  # its timeline and time range follow what is drawn, before Play too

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



def main(train_paths=(), test_paths=(), host: str = "127.0.0.1", port: int = 8080, read_options=None,
         frame_options=None, study_dir=None, data_dir=None, split: bool = False) -> None:
    """Serve the dashboard until interrupted (options: see :class:`~app.dashboard.state.Session`);
    study_dir: a study folder (baseplace study) whose operators and optima to show instead;
    data_dir: a folder whose recordings the page may open (app.datafolder)."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    scoring.compile_in_background()  # beside reading the logs
    data = DataFolder(data_dir) if data_dir is not None else None
    results = None
    if study_dir is not None:
        results = study.load_results(study_dir)
        session = study_session(results, read_options)
    else:
        session = Session(train_paths, test_paths, read_options=read_options, frame_options=frame_options,
                          split=split)
    dash = Dashboard(session, host, port, study=results, data=data)
    print(f"baseplace dashboard: http://{host}:{dash.server.get_port()}", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        dash.stop()


def study_session(results, read_options=None) -> Session:
    """A Session of a study's operators (one training and at most one test path each)."""
    ops = results.manifest.operators
    for op in ops:
        if len(op.train) != 1 or len(op.test) > 1:
            raise ValueError(f"serve --study: operator {op.name!r} has {len(op.train)} training and {len(op.test)} "
                             "test paths; the dashboard shows one of each (a folder holds many recordings)")
    points = {str(op.frame.get("tool_point", "dvrk")) for op in ops}
    if len(points) > 1:
        raise ValueError(f"serve --study: the operators log different tool points ({', '.join(sorted(points))}); "
                         "the dashboard reads all recordings with one")
    frames = [{k: v for k, v in Settings().replace(**op.frame).frame_options().items() if k != "tool_point"}
              for op in ops]
    read = {**(read_options or {}), "tool_point": Settings().replace(**ops[0].frame).tool_point}
    return Session([op.train[0] for op in ops], [op.test[0] if op.test else None for op in ops],
                   read_options=read, frame_options=frames, names=[op.name for op in ops])
