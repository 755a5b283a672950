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

from app import pattern, scoring, study_report
from app.dashboard import views, viser_adapter
from app.dashboard.clearance_panel import ClearancePanel
from app.dashboard.controls import Controls, NumberGuard, base_to_controls
from app.dashboard.data_panel import DataPanel
from app.dashboard.drawing import Drawing
from app.dashboard.model_panel import ModelPanel
from app.dashboard.optimising import Optimising
from app.dashboard.replay_panel import ReplayPanel
from app.dashboard.scene import ARM_COLOURS, Scene
from app.dashboard.setup_view import SetupViewPanel
from app.dashboard.state import DASHBOARD_KERNELS, Session, default_view
from app.dashboard.study_panel import StudyPanel
from app.dashboard.transfers import Transfers
from app.dashboard.views import OptimumResult, View, ViewResult
from app.dashboard.worker import Worker
from app.datafolder import DataFolder
from app.settings import Settings

log = logging.getLogger("baseplace.dashboard")
MAX_NOTICES = 3  # notifications a page shows at once
NOTICE_S, ERROR_NOTICE_S = 6.0, 20.0  # each closes by itself after this long [s]
#: The usual camera, from the workspace centre [m]: where it stands and where it looks.
CAMERA_FROM_M = np.array([-1.55, -0.45, 1.05])
CAMERA_AT_M = np.array([0.0, -0.14, 0.2])

class Dashboard(Drawing, Optimising, Transfers):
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
        """study: an app.study_report.StudyResults to browse (``serve --study``), or None; data: an
        app.datafolder.DataFolder whose recordings to offer (``serve --data``), or None."""
        scoring.compile_in_background(DASHBOARD_KERNELS)  # a first run after install compiles while the page loads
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
        self.drawn_ghosts: dict = {}  # arm → views.Ghost as drawn
        self._opt_ghosts = None  # views.GhostSet of a new optimum, posed on the optimisation worker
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
        self.pair_view = None  # views.PairView of the newest view with both arms, once computed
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
        bases, base_z = views.range_centres(), None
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

    def current_pair(self, view: View):
        """The PairView computed for this very view, or None (not yet, or one arm only)."""
        pv = self.pair_view
        return pv if pv is not None and pv.view == view else None


    # ------------------------------------------------------------------ drawing

    def _compute_view(self, view: View, cancel, progress) -> ViewResult:
        """The live worker's job. Until the first view is drawn, its patterns are drawn as soon
        as they exist: the page shows the working pattern while a first run compiles."""
        first = self.last_result is None
        return self.session.compute_view(view, cancel, progress, optimum=self._optimum_for(view),
                                         on_patterns=(lambda p: self._draw_first_patterns(view, p)) if first else None)









def main(train_paths=(), test_paths=(), host: str = "127.0.0.1", port: int = 8080, read_options=None,
         frame_options=None, study_dir=None, data_dir=None, split: bool = False) -> None:
    """Serve the dashboard until interrupted (options: see :class:`~app.dashboard.state.Session`);
    study_dir: a study folder (baseplace study) whose operators and optima to show instead;
    data_dir: a folder whose recordings the page may open (app.datafolder)."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    # Beside reading the logs: the mean-shift kernel first (the first view draws the patterns
    # while the scoring kernels compile), then those.
    threading.Thread(target=pattern.warm_up, name="baseplace-compile-patterns", daemon=True).start()
    scoring.compile_in_background(DASHBOARD_KERNELS)
    data = DataFolder(data_dir) if data_dir is not None else None
    results = None
    if study_dir is not None:
        results = study_report.load_results(study_dir)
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
