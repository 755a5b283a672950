"""The dashboard's Replay panel: the surgeon's recorded motion played on the arms.

The PSM at the current base and the ghost at the optimum both follow the recording, the tool
path so far is drawn coloured by the current placement's per-sample score, and a timeline
shows the score of both placements over time with the stretches near a joint limit. The
replays themselves come from :mod:`app.replay` (pure functions); this module only plays them.
Playback runs on its own thread at up to PLAY_FPS and drops frames rather than fall behind; a
frame goes out only once every connected page has taken the one before (app.dashboard.frame_pacer.FramePacer),
so pages that draw slowly are sent fewer frames instead of a queue that starves their controls.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque

import numpy as np
import viser

from app import live, logs
from app.dashboard.controls import refusal
from app.dashboard.frame_pacer import FramePacer
from app.dashboard.replay_drawing import PLAY_FPS, ReplayDrawing

log = logging.getLogger("baseplace.dashboard")

SPEEDS = {"0.5×": 0.5, "1×": 1.0, "2×": 2.0, "4×": 4.0, "8×": 8.0}
SOURCES = ("training recording", "test recording")


class ReplayPanel(ReplayDrawing):
    """GUI folder "Replay" and its playback thread, for one Dashboard."""

    def __init__(self, dash):
        self.dash = dash
        gui = dash.server.gui
        with gui.add_folder("Replay", expand_by_default=False):
            self.g_source = gui.add_dropdown("Motion", options=SOURCES, initial_value=SOURCES[0])
            self.g_play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.g_time = gui.add_slider("Time [s]", 0.0, 1.0, 1 / 30, 0.0)
            self.g_speed = gui.add_dropdown("Speed", options=tuple(SPEEDS), initial_value="1×")
            self.g_loop = gui.add_checkbox("Loop", True)
            self.g_worst = gui.add_button("Jump to the worst moment")
            self.g_status = gui.add_markdown("Press Play to replay the recorded motion on the arms.")
            self.g_timeline = gui.add_uplot((np.zeros(2), np.zeros(2)), ({"label": "time [s]"}, {"label": "score"}),
                                            title="Score over time, and near a joint limit", aspect=1.6,
                                            # Seconds of the recording on x, not a date (uPlot's default).
                                            scales={"x": {"time": False}, "y": {"auto": False, "range": [0.0, 1.05]}},
                                            axes=({"label": "time [s]"}, {"label": "score ÷ best"}))
        self._timeline_t = np.zeros(2)
        self._timeline: list = []
        self._lock = threading.Lock()
        self._cond = threading.Condition()  # guards the requests; signals when they are done
        self._requests: deque = deque()  # controls' requests, carried out on the playback thread
        self._handling = False
        self._wake = threading.Event()
        self._playing = threading.Event()
        self._stop = threading.Event()
        self._key = None  # what the prepared replays were made from
        self._contacts_key = None
        self.replays: dict = {}  # arm → (Replay at the current base, Replay at the optimum or None)
        self._frames = (np.zeros(1), {})  # the replay timeline (k,) [s], arm → its sample at each moment (k,)
        self._contacts: dict = {}  # group → app.clearance.Contacts over the timeline
        self.time = 0.0
        self._setting_time = False
        self._slow_at = 0.0  # when the path and the play hint were last drawn
        self.fps = 0.0
        self.pacer = FramePacer(dash.server, PLAY_FPS, self._wake)
        self.g_play.on_click(lambda _: self.toggle())
        self.g_time.on_update(lambda _: None if self._setting_time else self._time_typed())
        self.g_worst.on_click(lambda _: self.jump_to_worst())
        self._thread = threading.Thread(target=self._run, name="baseplace-replay", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ controls: requests to the playback thread

    def toggle(self) -> None:
        """Play or pause."""
        self._request("toggle")

    def seek(self, t: float, note: str | None = None) -> None:
        """Pose the arms at time t [s]; note: the status text to show then."""
        self._request("seek", t, note)

    def _time_typed(self) -> None:
        if refusal(self.g_time) is not None:  # a typed NaN or a time beyond the recording: back to now
            self.g_time.value = round(self.time, 3)
            return
        self.seek(float(self.g_time.value))

    def jump_to_worst(self) -> None:
        self._request("worst")

    def refresh(self) -> None:
        """Bring the replays, the timeline and the time slider's range up to the view and the
        ghosts as drawn, without moving the arms: they are right before Play too."""
        with self._cond:
            if ("prepare",) in self._requests:  # one pending is enough: it reads the view when it runs
                return
        self._request("prepare")

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until every request so far has been carried out (for tests)."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._requests and not self._handling, timeout)

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2)
        self.pacer.close()

    def _request(self, *command) -> None:
        # Preparing a replay takes IK over the whole recording: never on viser's callback thread.
        with self._cond:
            self._requests.append(command)
        self._wake.set()

    def _handle_requests(self) -> bool:
        """Carry out the pending requests; whether there were any."""
        handled = False
        while True:
            with self._cond:
                if not self._requests:
                    self._handling = False
                    self._cond.notify_all()
                    return handled
                handled = True
                command = self._requests.popleft()
                self._handling = True
            try:
                getattr(self, f"_do_{command[0]}")(*command[1:])
            except Exception as exc:  # the playback thread must outlive any request
                log.exception("replay: %s failed", command[0])
                self.g_status.content = f"⚠ Replay: {exc}"

    def _do_toggle(self) -> None:
        if self._playing.is_set():
            self._playing.clear()
            self._show(force=True)  # the arms and the slider at the paused time, not the last paced frame's
            self.g_play.label, self.g_play.icon = "Play", viser.Icon.PLAYER_PLAY
            self.g_status.content = f"Paused at {self.time:.1f} s."
            return
        if not self._prepare():
            return
        if self.time >= self._end() - 1e-9:
            self.time = self._start()
        self.g_play.label, self.g_play.icon = "Pause", viser.Icon.PLAYER_PAUSE
        # On its own, a GUI-only batch is applied by the page at once; with the first frame's
        # scene messages it would wait for the page to draw.
        self.dash.server.flush()
        self._playing.set()

    def _do_prepare(self) -> None:
        self._prepare()

    def _do_seek(self, t: float, note: str | None = None) -> None:
        if self._prepare():
            self.time = min(max(t, self._start()), self._end())
            self._show(force=True)
            if note is not None:
                self.g_status.content = note

    def _do_worst(self) -> None:
        if not self._prepare():
            return
        moments = [(m["score"], m["t_s"], arm) for arm, (cur, _) in self.replays.items()
                   for m in cur.worst_moments(k=1)]
        score, t, arm = min(moments)
        self._do_seek(t, f"The worst moment of the current placement: {arm} arm at {t:.1f} s (score {score:.2f}).")

    # ------------------------------------------------------------------ the replays (playback thread)

    def _wanted(self):
        """The view and optimum the replays must come from, as a hashable key."""
        d = self.dash
        view = d.view
        ghosts = tuple(sorted((arm, (g.base, g.base_z, None if g.tilt is None else tuple(map(tuple, g.tilt)), g.model))
                              for arm, g in d.drawn_ghosts.items()))
        return (view.recording, view.frame, view.arms, tuple(view.bases[a] for a in view.arms), view.base_z,
                self.g_source.value, ghosts, view.base_tilt, view.arm_models)

    def _prepare(self) -> bool:
        """(Re)compute the replays if the view or the optimum changed, and their contacts if the
        clearance settings did; False if impossible."""
        key = self._wanted()
        if key != self._key and not self._prepare_replays(key):
            return False
        pv = self.dash.current_pair(self.dash.view)
        ckey = (key, None if pv is None else (pv.settings.clearance, pv.settings.clearance_inside))
        if ckey != self._contacts_key:
            contacts = self._compute_contacts(pv)
            with self._lock:
                self._contacts, self._contacts_key = contacts, ckey
        return True

    def _prepare_replays(self, key) -> bool:
        recording, frame, arms, bases, base_z, source, ghosts, mounts, models = key
        mounts, models = dict(mounts), dict(models)
        try:
            placed = self.dash.session.placed(recording, frame)
        except ValueError as exc:
            self.g_status.content = f"⚠ {exc}"
            return False
        rec = placed.test if source == SOURCES[1] else placed.train
        if rec is None:
            self.g_status.content = f"⚠ {recording} has no test recording."
            return False
        out = live.replays(rec.arms, {arm: np.array([x, y, np.radians(t)]) for arm, (x, y, t) in zip(arms, bases)},
                           base_z, mounts, models, dict(ghosts))
        if not out:
            self.g_status.content = "⚠ No arm of this recording to replay."
            return False
        # One timeline for all arms, the union of their sample times: at any time each arm shows
        # its last sample (held through a gap in its recording, never one from after it), and
        # the contacts are those of that pair.
        timeline = np.unique(np.concatenate([cur.t for cur, _ in out.values()]))
        index = {arm: np.clip(np.searchsorted(cur.t, timeline, side="right") - 1, 0, len(cur.t) - 1)
                 for arm, (cur, _) in out.items()}
        with self._lock:
            self.replays, self._frames, self._key = out, (timeline, index), key
        self._show_summary()
        self._draw_timeline()
        start, end = self._start(), self._end()
        self._setting_time = True
        try:
            self.g_time.min, self.g_time.max = start, max(end, start + 1 / 30)
        finally:
            self._setting_time = False
        self.time = min(max(self.time, start), end)
        return True

    def _compute_contacts(self, pv) -> dict:
        """group → app.clearance.Contacts over the timeline of both arms as they are drawn
        (parked where unreachable); {} unless both arms replay and their clearance is shown."""
        if pv is None or set(self.replays) != {"left", "right"}:
            return {}
        return live.replay_contacts(self.replays, self._frames[1], pv.settings)

    def _start(self) -> float:
        return min(float(cur.t[0]) for cur, _ in self.replays.values())

    def _end(self) -> float:
        return max(float(cur.t[-1]) for cur, _ in self.replays.values())




    # ------------------------------------------------------------------ playback

    def _run(self) -> None:
        last = time.monotonic()
        frames, fps_since = 0, last
        while not self._stop.is_set():
            self._wake.clear()
            if self._handle_requests():  # preparing may take a while: play on from where it was asked
                last = time.monotonic()
            if not self._playing.is_set():
                self._wake.wait(timeout=0.5)
                last = time.monotonic()
                continue
            now = time.monotonic()
            self.time += (now - last) * SPEEDS[self.g_speed.value]
            last = now
            if self.time > self._end():
                if self.g_loop.value:
                    self.time = self._start()
                else:
                    self.time = self._end()
                    self._do_toggle()
            if self.pacer.ready(now) and self._prepare() and self._show():
                frames += 1
                self.pacer.sent(now)
            if now - fps_since >= 1.0:
                self.fps, frames, fps_since = frames / (now - fps_since), 0, now
            # Woken early by a control's request or by the last page's acknowledgement.
            later = time.monotonic()
            self._wake.wait(timeout=max(self.pacer.wait_s(later), 1.0 / PLAY_FPS - (later - now)))

    def _trajectory(self, arm: str) -> logs.Trajectory | None:
        recording, frame, _, _, _, source, _, _, _ = self._key
        placed = self.dash.session.placed(recording, frame)
        rec = placed.test if source == SOURCES[1] else placed.train
        return rec.arms.get(arm) if rec is not None else None
