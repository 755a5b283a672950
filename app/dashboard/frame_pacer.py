"""Flow control of a stream of scene frames to every connected page (the replay's): the slowest
page sets the pace, and no page builds up a backlog of frames."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import viser

ACK_KEY = "baseplace-replay-ack"  # a localStorage key read as each page's acknowledgement of a frame
ACK_TIMEOUT_S = 5.0  # a page that takes longer counts as answered (slow): it never stops the replay
# A page that takes a frame later than this share of the frame interval (and ACK_BUSY_S) was
# still busy with earlier ones: drawing, or answering the others' controls.
BUSY_SHARE, ACK_BUSY_S = 0.25, 0.05
SLOW_DOWN, SPEED_UP = 1.6, 0.85  # the frame interval's factors after a busy / a prompt acknowledgement
MAX_INTERVAL_S = 4.0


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
