"""Live-update latency of the dashboard: what follows each kind of control change, no browser.

Prints the time of the live view computation (both arms, exact 100 × 100 score maps and the
current scores) after an α change, a "what if" base change of one arm and a workspace change,
with the caches as the dashboard has them, the time to draw one score-map image, and the
clearance of both arms that its own worker computes after the view (the pair over the whole
recording and the maps' collision shading).
Run: python bench/bench_dashboard.py
"""

import time
from dataclasses import replace

from app import scoring
from app.dashboard import figures, state


def timed(session, view, label: str):
    calls = {"score_bases": 0, "score_poses": 0}
    wrapped = {name: getattr(scoring, name) for name in calls}

    def counting(name):
        def call(*args, **kwargs):
            calls[name] += 1
            return wrapped[name](*args, **kwargs)
        return call

    for name in calls:
        setattr(scoring, name, counting(name))
    try:
        t0 = time.perf_counter()
        res = session.compute_view(view, lambda: False, lambda s, f: None)
        dt = time.perf_counter() - t0
    finally:
        for name, fn in wrapped.items():
            setattr(scoring, name, fn)
    print(f"{label}: {dt:.3f} s ({calls['score_bases']} map scorings, {calls['score_poses']} base scorings)")
    return res


def main() -> None:
    session = state.Session()
    view = state.default_view(session)
    timed(session, view, "first view (working patterns of both arms + maps)")
    timed(session, replace(view, alpha=0.2), "alpha change (both arms)")
    x, y, t = view.bases["left"]
    moved = replace(view, alpha=0.2, bases={**view.bases, "left": (x + 0.01, y, t)})
    timed(session, moved, "base change (one arm)")
    ws = replace(view, alpha=0.2, workspace_size=(0.22, 0.1, 0.1))
    res = timed(session, ws, "workspace change (both arms)")
    timed(session, replace(ws, voxel=0.005, workspace_size=(0.2, 0.1, 0.1)), "voxel 5 mm (both arms)")
    figures.contour_image(res.arms["left"], None, "left")  # first use loads fonts
    t0 = time.perf_counter()
    for _ in range(5):
        figures.contour_image(res.arms["left"], None, "left")
    print(f"one score-map image (matplotlib): {(time.perf_counter() - t0) / 5:.3f} s")
    for label, v in (("first view", view), ("after a base change of one arm", moved),
                     ("after an α change", replace(moved, alpha=0.7))):
        res = session.compute_view(v, lambda: False, lambda s, f: None)  # cached: the pair follows the view
        t0 = time.perf_counter()
        session.compute_pair((res, None), lambda: False, lambda s, f: None)
        print(f"clearance worker, {label}: {time.perf_counter() - t0:.3f} s")


if __name__ == "__main__":
    main()
