"""What the Replay panel draws (a part of :class:`app.dashboard.replay_panel.ReplayPanel`): the arms at the
replay time, the tool path, the timeline and the summary, from the replays prepared."""

from __future__ import annotations

import time

import numpy as np

from app import replay
from app.dashboard.scene import ARM_COLOURS
from app.logs.recording import sample_weights

PLAY_FPS = 30.0
SLOW_UPDATE_S = 0.3  # the tool path and the timeline cursor: a few times a second is enough
PATH_SEGMENTS = 1500  # the drawn path is subsampled to at most this many segments
TIMELINE_POINTS = 600
JAW = 0.35  # jaw opening drawn while replaying [rad]


class ReplayDrawing:
    """The Replay panel's drawing: a part of the panel, which holds its state."""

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
                    for arm, (a, b) in gaps_at(replays, self.time).items())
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


def gaps_at(replays: dict, t: float) -> dict:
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
