"""The dashboard's Replay panel: the surgeon's recorded motion played on the arms.

The PSM at the current base and the ghost at the optimum both follow the recording, the tool
path so far is drawn coloured by the current placement's per-sample score, and a timeline
shows the score of both placements over time with the stretches near a joint limit. The
replays themselves come from :mod:`app.replay` (pure functions); this module only plays them.
Playback runs on its own thread at up to PLAY_FPS and drops frames rather than fall behind; a
frame goes out only once every connected page has taken the one before (:class:`FramePacer`),
so pages that draw slowly are sent fewer frames instead of a queue that starves their controls.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import viser

from app import clearance, logs, replay
from app.dashboard.controls import refusal
from app.dashboard.scene import ARM_COLOURS
from app.logs.recording import sample_weights

log = logging.getLogger("baseplace.dashboard")

PLAY_FPS = 30.0
SLOW_UPDATE_S = 0.3  # the tool path and the timeline cursor: a few times a second is enough
PATH_SEGMENTS = 1500  # the drawn path is subsampled to at most this many segments
TIMELINE_POINTS = 600
SPEEDS = {"0.5×": 0.5, "1×": 1.0, "2×": 2.0, "4×": 4.0, "8×": 8.0}
SOURCES = ("training recording", "test recording")
JAW = 0.35  # jaw opening drawn while replaying [rad]
ACK_KEY = "baseplace-replay-ack"  # a localStorage key read as each page's acknowledgement of a frame
ACK_TIMEOUT_S = 5.0  # a page that takes longer counts as answered (slow): it never stops the replay
# A page that takes a frame later than this share of the frame interval (and ACK_BUSY_S) was
# still busy with earlier ones: drawing, or answering the others' controls.
BUSY_SHARE, ACK_BUSY_S = 0.25, 0.05
SLOW_DOWN, SPEED_UP = 1.6, 0.85  # the frame interval's factors after a busy / a prompt acknowledgement
MAX_INTERVAL_S = 4.0


class ReplayPanel:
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
        ghost = dict(ghosts)
        out = {}
        for arm, (x, y, t) in zip(arms, bases):
            traj = rec.arms.get(arm)
            if traj is None or not len(traj):
                continue
            cur = replay.replay(traj, (x, y, np.radians(t)), base_z, tilt=mounts.get(arm), model=models.get(arm))
            g = ghost.get(arm)
            opt = replay.replay(traj, g[0].to_array(), g[1], tilt=g[2], model=g[3]) if g else None
            out[arm] = (cur, opt)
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
        _, index = self._frames
        out = {}
        for group, which in (("robots", 0), ("ghosts", 1)):
            rs = {arm: pair[which] for arm, pair in self.replays.items()}
            if any(r is None for r in rs.values()):
                continue
            q = {arm: r.parked[index[arm]] for arm, r in rs.items()}
            caps = clearance.per_arm(models={arm: r.model for arm, r in rs.items()})
            out[group] = clearance.contacts(caps, q["left"], rs["left"].base, q["right"], rs["right"].base,
                                            rs["left"].base_z, pv.settings.clearance, pv.settings.clearance_inside,
                                            tilts={arm: r.tilt for arm, r in rs.items()})
        return out

    def _start(self) -> float:
        return min(float(cur.t[0]) for cur, _ in self.replays.values())

    def _end(self) -> float:
        return max(float(cur.t[-1]) for cur, _ in self.replays.values())

    def _show_summary(self) -> None:
        lines = []
        for arm, (cur, opt) in self.replays.items():
            if opt is None:
                s = cur.summary()
                lines.append(f"**{arm}**: near a limit {s['near_limit_share']:.1%} of the time, unreachable "
                             f"{s['unreachable_share']:.1%} (no optimum to compare)")
                continue
            c = replay.compare_replays(cur, opt)
            lines.append(f"**{arm}**: near a limit {c['current']['near_limit_share']:.1%} of the time here, "
                         f"{c['optimum']['near_limit_share']:.1%} at the optimum; unreachable "
                         f"{c['current']['unreachable_share']:.1%} / {c['optimum']['unreachable_share']:.1%}; "
                         f"over the dVRK's velocity limits {c['current']['over_velocity_share']:.1%} / "
                         f"{c['optimum']['over_velocity_share']:.1%}")
        self.g_status.content = ("  \n".join(lines) + "  \nTimeline: each arm's score per moment, out of its best "
                                 "(solid: here, dashed: at the optimum); a band: the share of that moment's time a "
                                 "joint is near a limit here; red: now.")

    def _draw_timeline(self) -> None:
        """Both arms' score over time, here and at the optimum, their stretches near a joint
        limit as bands, and a marker at the replay time (:func:`timeline_data`)."""
        t, columns, series = timeline_data(self.replays)
        data = [t, *columns, np.full(len(t), np.nan)]  # the last: the replay time, moved by _show
        series = [*series, {"label": "now", "stroke": "rgba(0,0,0,0)",
                            "points": {"show": True, "size": 9, "fill": "#d62728"}}]
        self._timeline_t = t
        self._timeline = [np.asarray(d, dtype=np.float64) for d in data]
        self.g_timeline.series = tuple(series)
        self.g_timeline.data = tuple(self._timeline)

    def _move_timeline_marker(self) -> None:
        marker = np.full(len(self._timeline_t), np.nan)
        marker[min(int(np.searchsorted(self._timeline_t, self.time)), len(marker) - 1)] = 1.0
        self._timeline[-1] = marker
        self.g_timeline.data = tuple(self._timeline)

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

    def _show(self, force: bool = False) -> bool:
        """Pose the arms at the replay time; False when the frame was dropped (drawing busy)."""
        d = self.dash
        if not d.draw_lock.acquire(blocking=force):
            return False
        try:
            with self._lock:
                replays, (timeline, index), contacts = dict(self.replays), self._frames, dict(self._contacts)
            # The last moment at or before the replay time: where the arms were (through a gap: last).
            k = max(int(np.searchsorted(timeline, self.time, side="right")) - 1, 0)
            slow = force or time.monotonic() - self._slow_at >= SLOW_UPDATE_S
            with d.server.atomic():
                ghosts_drawn = True
                for arm, (cur, opt) in replays.items():
                    i = int(index[arm][k])
                    d.scene.robots[arm].update_cfg(np.r_[cur.parked[i], JAW])
                    if opt is not None and d.scene.ghost_frames[arm].visible:
                        d.scene.ghosts[arm].update_cfg(np.r_[opt.parked[i], JAW])
                    else:
                        ghosts_drawn = False
                    if slow:
                        self._draw_path(arm, cur, i)
                robots, ghosts = contacts.get("robots"), contacts.get("ghosts") if ghosts_drawn else None
                d.clearance.on_replay_frame(self.time, None if robots is None else robots.at(k),
                                            None if ghosts is None else ghosts.at(k))
                self._setting_time = True
                try:
                    self.g_time.value = round(self.time, 3)
                finally:
                    self._setting_time = False
            if slow:
                self._slow_at = time.monotonic()
                self._move_timeline_marker()
                state = "playing" if self._playing.is_set() else "paused"
                self.g_play.hint = f"{state} at {self.time:.1f} s, {self.fps:.2g} frames/s" + (
                    f" (paced to the slowest page: {self.pacer.last_ack_s:.2f} s to take a frame)"
                    if self.pacer.interval_s > 1.5 / PLAY_FPS else "") + "".join(
                    f"; {arm} arm: no data from {a:.1f} to {b:.1f} s (a gap in the recording), held where it was"
                    for arm, (a, b) in _gaps_at(replays, self.time).items())
            return True
        finally:
            d.draw_lock.release()

    def _draw_path(self, arm: str, cur: replay.Replay, i: int) -> None:
        """The tool path up to sample i, coloured by the current placement's score there."""
        traj = self._trajectory(arm)
        if traj is None or i < 2:
            return
        step = max(1, i // PATH_SEGMENTS)
        idx = np.arange(0, i + 1, step)
        p = traj.positions[idx]
        # No segment across a break (a new recording, a gap in one): the tool never went there so.
        across = np.diff(np.searchsorted(traj.breaks, idx, side="right")) != 0
        seg = np.stack([p[:-1], p[1:]], axis=1)[~across]
        c = _score_colours(cur.total[idx[1:]][~across])
        self.dash.server.scene.add_line_segments(f"/replay/path/{arm}", seg, np.stack([c, c], axis=1),
                                                 thickness=2.0, thickness_units="screen")

    def _trajectory(self, arm: str) -> logs.Trajectory | None:
        recording, frame, _, _, _, source, _, _, _ = self._key
        placed = self.dash.session.placed(recording, frame)
        rec = placed.test if source == SOURCES[1] else placed.train
        return rec.arms.get(arm) if rec is not None else None


class FramePacer:
    """Flow control of the replay's frames to the connected pages.

    After each frame every page is asked for a localStorage item (ACK_KEY). viser's client
    handles a scene message when it next draws (its queue drains at the start of a frame), so
    the answer's delay says how busy the page was. A prompt answer from every page (within
    BUSY_SHARE of the interval) lets the frame interval shrink towards 1 / max_fps; a late one
    from any page widens it, up to MAX_INTERVAL_S. No frame is sent before every page has
    answered the one before it: the slowest page sets the pace, and no page builds up a backlog
    of frames that a click would wait behind (four pages drawing in software on two cores took
    seconds to act on a click at 30 frames/s).
    """

    def __init__(self, server: viser.ViserServer, max_fps: float, wake: threading.Event, clock=time.monotonic):
        self._server = server
        self._clock = clock  # seconds; time.monotonic, or a test's own
        self._min_interval_s = 1.0 / max_fps
        self.interval_s = self._min_interval_s  # the current frame interval [s]
        self.last_ack_s = 0.0  # the slowest page's answer to the last frame [s]
        self._wake = wake  # set when the last page has answered
        self._pool = ThreadPoolExecutor(max_workers=32, thread_name_prefix="baseplace-replay-ack")
        self._lock = threading.Lock()
        self._waiting = 0  # pages yet to answer the last frame
        self._sent_at = float("-inf")
        self._slowest_s = 0.0

    def ready(self, now: float) -> bool:
        """Whether a frame may go out at ``now`` (the clock's seconds)."""
        with self._lock:
            return self._waiting == 0 and now >= self._sent_at + self.interval_s

    def wait_s(self, now: float) -> float:
        """How long the playback thread may sleep before a frame can go [s] (while pages have
        yet to answer it is woken by the last answer)."""
        with self._lock:
            return 0.5 if self._waiting else max(0.0, self._sent_at + self.interval_s - now)

    def sent(self, at: float) -> None:
        """The frame begun at ``at`` (the clock's seconds) has been drawn: ask every connected
        page to acknowledge it."""
        self._server.flush()  # the frame's messages go out before the question
        clients = list(self._server.get_clients().values())
        with self._lock:
            self._sent_at, self._waiting, self._slowest_s = at, len(clients), 0.0
        for client in clients:
            self._pool.submit(self._ask, client)

    def _ask(self, client) -> None:
        t0 = self._clock()
        try:
            client.local_storage.get_item(ACK_KEY, timeout=ACK_TIMEOUT_S)
        except (RuntimeError, TimeoutError):  # gone, localStorage blocked, or stuck: never hold the replay
            pass
        took = self._clock() - t0
        with self._lock:
            self._slowest_s = max(self._slowest_s, took)
            self._waiting -= 1
            if self._waiting:
                return
            self.last_ack_s = self._slowest_s
            busy = self._slowest_s > max(ACK_BUSY_S, BUSY_SHARE * self.interval_s)
            factor = SLOW_DOWN if busy else SPEED_UP
            self.interval_s = min(max(self.interval_s * factor, self._min_interval_s), MAX_INTERVAL_S)
        self._wake.set()

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def _gaps_at(replays: dict, t: float) -> dict:
    """arm → (start, end) [s] of the break in its recording that time t lies in."""
    out = {}
    for arm, (cur, _) in replays.items():
        k = int(np.searchsorted(cur.t, t, side="right"))
        if k in set(cur.breaks.tolist()) and 0 < k < len(cur.t):
            out[arm] = (float(cur.t[k - 1]), float(cur.t[k]))
    return out


def timeline_data(replays: dict, n: int = TIMELINE_POINTS) -> tuple[np.ndarray, list, list]:
    """The timeline of replays (arm → (Replay here, Replay at the optimum or None)) in n equal
    stretches of time: (their centres (n,) [s], columns, uPlot series). Per arm, its score per
    sample over its best, 3 (a line here, dashed at the optimum), and a band whose height is
    the share of the stretch's time a joint is near a limit here (so the band's mean over the
    timeline is the summary's near-limit share); time-weighted (replay sample weights); NaN
    where the arm has no sample (a gap)."""
    t0 = min(float(cur.t[0]) for cur, _ in replays.values())
    t1 = max(float(cur.t[-1]) for cur, _ in replays.values())
    edges = np.linspace(t0, max(t1, t0 + 1e-9), n + 1)
    columns, series = [], [{"label": "time [s]"}]
    for arm, (cur, opt) in replays.items():
        colour = "rgb({}, {}, {})".format(*ARM_COLOURS[arm])
        for name, r, dash in (("here", cur, None), ("at the optimum", opt, [5, 4])):
            if r is not None:
                columns.append(_binned(r, np.where(r.reachable, r.total, 0.0) / 3.0, edges, share=False))
                series.append({"label": f"{arm} {name}", "stroke": colour, "width": 1.5,
                               **({"dash": dash} if dash else {})})
        columns.append(_binned(cur, cur.near_limit.any(axis=1).astype(float), edges, share=True))
        series.append({"label": f"{arm} near a limit", "stroke": "rgba(0,0,0,0)",
                       "fill": "rgba({}, {}, {}, 0.25)".format(*ARM_COLOURS[arm])})
    return 0.5 * (edges[:-1] + edges[1:]), columns, series


def _binned(r: replay.Replay, v: np.ndarray, edges: np.ndarray, share: bool) -> np.ndarray:
    """Per stretch between edges: the time-weighted mean of v (NaN where no sample is), or
    with ``share`` the time v holds over the stretch's length (0 where no sample is)."""
    w = sample_weights(r.t, r.breaks)
    k = np.clip(np.searchsorted(edges, r.t, side="right") - 1, 0, len(edges) - 2)
    weight = np.bincount(k, weights=w, minlength=len(edges) - 1)
    total = np.bincount(k, weights=w * v, minlength=len(edges) - 1)
    if share:
        return np.clip(total / np.diff(edges), 0.0, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(weight > 0, total / weight, np.nan)


def _score_colours(score: np.ndarray) -> np.ndarray:
    """Per-sample score 0 … 3 → RGB uint8 (viridis); unreachable (0) samples red."""
    import matplotlib

    rgb = (np.asarray(matplotlib.colormaps["viridis"](np.clip(score / 3.0, 0, 1)))[:, :3] * 255).astype(np.uint8)
    rgb[score <= 0] = (220, 40, 40)
    return rgb
