"""A background worker that always works on the newest request.

Callbacks on the UI side call :meth:`Worker.submit`; it returns at once. The worker thread
takes the newest pending request, cancels the one it is running when a newer one arrives
(the compute function polls ``cancel()`` between chunks), and publishes a result only if
no newer request was submitted meanwhile, so stale results never replace newer ones and a
slider dragged continuously never builds a backlog. An exception in the compute function
goes to ``on_error``; the worker keeps running.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from app.errors import Cancelled, is_input_error

log = logging.getLogger("baseplace.worker")


class Worker:
    """Runs ``compute(request, cancel, progress) -> result`` for the newest request.

    on_result(generation, request, result), on_error(generation, request, exc) and
    on_progress(generation, stage, fraction) run on the worker thread.
    """

    def __init__(
        self,
        name: str,
        compute: Callable[[Any, Callable[[], bool], Callable[[str, float], None]], Any],
        on_result: Callable[[int, Any, Any], None],
        on_error: Callable[[int, Any, BaseException], None],
        on_progress: Callable[[int, str, float], None] | None = None,
        on_cancelled: Callable[[int, Any], None] | None = None,
    ):
        self.name = name
        self._compute, self._on_result, self._on_error = compute, on_result, on_error
        self._on_progress, self._on_cancelled = on_progress, on_cancelled
        self._cond = threading.Condition()
        self._pending: tuple[int, Any] | None = None
        self._generation = 0
        self._cancelled_generation = 0  # requests up to this one are cancelled
        self._busy = False
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name=f"baseplace-{name}", daemon=True)
        self._thread.start()

    @property
    def generation(self) -> int:
        return self._generation

    @property
    def busy(self) -> bool:
        with self._cond:
            return self._busy or self._pending is not None

    def submit(self, request) -> int:
        """Queue request, superseding anything pending or running. Returns its generation."""
        with self._cond:
            self._generation += 1
            self._pending = (self._generation, request)
            self._cond.notify_all()
            return self._generation

    def cancel(self) -> None:
        """Cancel the running and pending requests."""
        with self._cond:
            self._cancelled_generation = self._generation
            self._pending = None
            self._cond.notify_all()

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until nothing is pending or running (for tests and shutdown)."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._busy and self._pending is None, timeout)

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cancelled_generation = self._generation
            self._pending = None
            self._cond.notify_all()
        self._thread.join(timeout=5)

    def _is_stale(self, generation: int) -> bool:
        return generation != self._generation or generation <= self._cancelled_generation or self._stopped

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._stopped)
                if self._stopped:
                    return
                generation, request = self._pending
                self._pending = None
                self._busy = True
            try:
                # Bound now: a callback the job hands to a thread of its own may outlive this turn.
                cancel = lambda generation=generation: self._is_stale(generation)

                def progress(stage: str, fraction: float, generation=generation, cancel=cancel) -> None:
                    if self._on_progress is not None and not cancel():
                        self._on_progress(generation, stage, fraction)

                result = self._compute(request, cancel, progress)
                if not self._is_stale(generation):
                    self._on_result(generation, request, result)
                elif self._on_cancelled is not None and generation <= self._cancelled_generation:
                    self._on_cancelled(generation, request)
            except Cancelled:
                if self._on_cancelled is not None and generation <= self._cancelled_generation:
                    self._on_cancelled(generation, request)
            except Exception as exc:  # the worker must outlive any bad request
                if is_input_error(exc):  # the user's mistake, told to them: one line, no traceback
                    log.warning("%s worker: request %d refused: %s", self.name, generation, exc)
                else:
                    log.exception("%s worker: request %d failed", self.name, generation)
                try:
                    self._on_error(generation, request, exc)
                except Exception:
                    log.exception("%s worker: error handler failed", self.name)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()
