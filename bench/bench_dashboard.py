"""Live-update latency of the dashboard: what follows a slider change, without a browser.

Prints the time of a view computation (two arms, exact 100 × 100 score maps) with the working
patterns cached, as after an α or Θ change, and of drawing one score-map image.
Run: python bench/bench_dashboard.py
"""

import time
from dataclasses import replace

from app.dashboard import server, state


def main() -> None:
    session = state.Session()
    view = state.default_view(session)
    t0 = time.perf_counter()
    res = session.compute_view(view, lambda: False, lambda s, f: None)
    print(f"first view (working patterns of both arms + maps): {time.perf_counter() - t0:.2f} s")
    for alpha in (0.2, 0.8):
        for arms in (("left",), ("left", "right")):
            v = replace(view, alpha=alpha, arms=arms)
            t0 = time.perf_counter()
            res = session.compute_view(v, lambda: False, lambda s, f: None)
            dt = time.perf_counter() - t0
            print(f"α = {alpha}, arms {'+'.join(arms)}: exact 100 x 100 map(s) + current score: {dt:.3f} s")
    server.contour_image(res.arms["left"], None, "left")  # first use loads fonts
    t0 = time.perf_counter()
    for _ in range(5):
        server.contour_image(res.arms["left"], None, "left")
    print(f"one score-map image (matplotlib): {(time.perf_counter() - t0) / 5:.3f} s")


if __name__ == "__main__":
    main()
