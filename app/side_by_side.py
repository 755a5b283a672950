"""The two arms' work on both cores: one thread per arm, the way every stage that handles the arms
one by one runs them (patterns, answers, surrogates, the dashboard's maps).

The threads share the cores through what releases the GIL: numpy's larger operations, scikit-learn's
libsvm, the MLP's child process, and the numba kernels (the parallel ones take turns on
``scoring.launch``'s thread, each using every core; the serial ones are ``nogil``). Each arm's work
is the same computation as when run alone, so the results are the serial ones.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor, wait

from app.errors import Cancelled


def per_arm(fn, arms, workers: int = 2, cancel=None) -> dict:
    """arm → fn(arm, stop) for each of ``arms``, in ``workers`` threads (1: one after the other,
    here). stop() is True once another arm has failed or cancel() returns True; fn passes it on as
    its cancel. A failure is raised once every arm has stopped: the first real error, else the
    :class:`~app.errors.Cancelled`."""
    arms = list(arms)
    failed = []

    def stop() -> bool:
        return bool(failed) or (cancel is not None and cancel())

    def run(arm):
        try:
            return fn(arm, stop)
        except BaseException:
            failed.append(arm)
            raise

    if workers <= 1 or len(arms) <= 1:
        return {arm: run(arm) for arm in arms}
    with ThreadPoolExecutor(max_workers=min(workers, len(arms)), thread_name_prefix="baseplace-arm") as pool:
        futures = {arm: pool.submit(run, arm) for arm in arms}
        wait(futures.values())
    errors = [f.exception() for f in futures.values() if f.exception() is not None]
    real = [e for e in errors if not isinstance(e, Cancelled)]
    if errors:
        raise (real or errors)[0]
    return {arm: f.result() for arm, f in futures.items()}
