"""Progress on stderr: a tqdm bar per task on a terminal, a line per finished stage in a log."""

from __future__ import annotations

import shutil
import sys
import threading
import time

from tqdm import tqdm

from app import scoring
from app.cli.parsers import KERNELS
from app.progress import Progress


class ProgressBars:
    """Progress of the pipeline's stages on stderr: called with :class:`app.progress.Progress` events.

    Tasks (e.g. the two arms, which run at the same time) each get their own line. On a
    terminal, a live tqdm bar per task whose stage, rate and ETA follow the work; otherwise
    (a log file, a pipe, CI) one line per stage with its time, written when the stage reaches
    100 % (or the next stage starts), so logs get no ``\\r`` frames. A stage ``done`` ends the
    task's current one and shows nothing itself. Thread-safe.
    """

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.live = bool(getattr(self.stream, "isatty", lambda: False)())
        self._tasks: dict[str, list] = {}  # task → [stage, fraction, t0, bar, line written]
        self._lock = threading.Lock()

    def __call__(self, event: Progress) -> None:
        task, stage, fraction, label = event.task, event.stage, event.fraction, event.label
        with self._lock:
            cur = self._tasks.get(task)
            if cur is None or cur[0] != stage:
                if cur is not None:
                    self._finish(task, cur)
                if stage == "done":
                    if cur is not None and cur[3] is not None:
                        cur[3].close()
                    self._tasks.pop(task, None)
                    return
                bar = cur[3] if cur is not None else None
                if self.live and bar is None:
                    # tqdm asks the terminal for its size and hides every bar when a pty reports
                    # 0 rows; shutil falls back to 80 × 24 there.
                    size = shutil.get_terminal_size()
                    bar = tqdm(total=100, file=self.stream, mininterval=0.2, leave=True, ncols=size.columns,
                               nrows=size.lines, position=len(self._tasks), unit="%",
                               bar_format="{desc} {percentage:3.0f}%|{bar:20}| {elapsed}<{remaining} {rate_fmt}")
                if bar is not None:
                    bar.reset(total=100)
                    bar.set_description_str(f"{label:<32}", refresh=False)
                cur = self._tasks[task] = [stage, 0.0, time.perf_counter(), bar, False]
            cur[1] = min(max(float(fraction), 0.0), 1.0)
            if cur[3] is not None:
                cur[3].update(round(100 * cur[1]) - cur[3].n)
            elif cur[1] >= 1.0:
                self._finish(task, cur)

    def _finish(self, task: str, cur: list) -> None:
        if cur[3] is None and not cur[4]:
            cur[4] = True
            prefix = f"{task}: " if task else ""
            self.stream.write(f"{prefix}{cur[0]}: {cur[1]:.0%} in {time.perf_counter() - cur[2]:.1f} s\n")
            self.stream.flush()

    def close(self) -> None:
        with self._lock:
            for task, cur in self._tasks.items():
                self._finish(task, cur)
                if cur[3] is not None:
                    cur[3].close()
            self._tasks.clear()


def wait_for_kernels(args) -> None:
    """Before the first score. On a first run after install (numba compiling, not loading
    its cache) stderr says what the wait is for, and how long it took."""
    t0 = time.perf_counter()
    said = []

    def note(text: str, waited: float) -> None:
        if not said:
            tqdm.write(f"baseplace {args.command}: {text} …", file=sys.stderr)
            said.append(True)

    scoring.wait_for_kernels(note, kernels=KERNELS[args.command])
    if said:
        tqdm.write(f"baseplace {args.command}: compiled in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
