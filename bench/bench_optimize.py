"""The whole two-arm optimisation of one sample operator with default settings, as the CLI and
the dashboard run it (app.pipeline.optimize): the answer first (both arms exact, and the pair
under the constraints, then the pair robust to the cart error), then the paper's
surrogates. Time per stage, accuracy, and a check of the exact search against the whole exact grid.

The arms run side by side (app.side_by_side: their patterns, answers and surrogate stages), so
per-arm stage times overlap; the totals are wall times, and "cores used" is each stage's CPU time
over its wall time. With a cart error (the default 1 cm and ±5°, or
--robust R_CM,THETA_DEG as the CLI's; 0,0 for none) each arm's answer also finds the base robust
to it, and the extra time of tolerance + robust is printed per arm.
Run: python bench/bench_optimize.py [operator_a] [--robust 0,0]
"""

import argparse
import os
import time

from app import logs, pattern, pipeline, scoring
from app.cli import options as cli_options
from app.grid import grid_bases
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import Settings


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("operator", nargs="?", default="operator_a")
    p.add_argument("--robust", type=cli_options.cart_error_arg, default=None, metavar="R_CM,THETA_DEG")
    args = p.parse_args()
    op = args.operator
    settings = Settings()
    if args.robust is not None:
        settings = settings.replace(robust_radius=args.robust[0] / 100, robust_theta_deg=args.robust[1])
    scoring.wait_for_kernels(kernels=scoring.KERNEL_SETS)  # compiled before timing: bench_coldstart measures that
    def cpu() -> float:  # this process and its finished children (the MLPs' child processes)
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system

    marks = [("start", time.perf_counter(), cpu())]

    def mark(name):
        marks.append((name, time.perf_counter(), cpu()))

    t_all = marks[0][1]
    train = logs.load(SAMPLE_LOGS / op / "train")
    test = logs.load(SAMPLE_LOGS / op / "test", frame_of=train)
    mark("load logs")
    print(f"load logs: {marks[-1][1] - t_all:.2f} s")

    def analyze(traj, ws, arm, is_test):  # computed, not read from app.pattern_cache: a first run's
        return pattern.analyze(traj.positions, traj.rotations, ws, durations=traj.durations())

    patterns, trajectories = pipeline.working_patterns([train], [test], ("left", "right"), settings, analyze=analyze)
    mark("working patterns")
    print(f"working patterns (train + test, both arms): {marks[-1][1] - marks[-2][1]:.2f} s, "
          f"{', '.join(f'{arm} {len(p[0].rep_visited)}' for arm, p in patterns.items())} representative poses")
    answered = {}

    def on_answer(placement):
        mark("answer" if "placement" not in answered else "robust pair")
        answered.setdefault("at", time.perf_counter() - t_all)
        answered.setdefault("placement", placement)

    done = pipeline.optimize(patterns, trajectories, settings, on_answer=on_answer)
    mark("surrogates")
    total = time.perf_counter() - t_all
    answer = answered["placement"]
    for arm, r in answer.arms.items():
        f = r.refined
        print(f"{arm}: answer X {f.x * 100:.2f} cm, Y {f.y * 100:.2f} cm, Θ {f.theta_deg:.2f}°, exact "
              f"{f.exact:.2f} ({', '.join(f'{k} {v:.2f} s' for k, v in r.timings_s.items())})")
    if answer.pair is not None:
        print(f"pair (answer): {answer.pair.message} ({answer.timings_s['answer_pair']:.2f} s)")
    print(f"pipeline: {', '.join(f'{k} {v:.2f} s' for k, v in done.timings_s.items())}")
    for arm, r in done.arms.items():
        for stage, dt in r.timings_s.items():
            print(f"{arm}: {stage}: {dt:.2f} s")
        table = ", ".join(f"{k} {v['rmse']:.2f}" for k, v in r.regressors.items())
        print(f"{arm}: held-out RMSE {table}; surrogate optimum exact {r.optimum.exact:.2f}, "
              f"refined {r.refined.exact:.2f} (from the {r.refined.start}), exact grid best "
              f"{r.grid_exact_best.exact:.2f} ({r.grid_exact_best.checked} bases scored exactly); test: optimum "
              f"{r.random['optimum_exact']:.1f} vs random {r.random['mean']:.1f} ± {r.random['sd']:.1f} "
              f"({r.random['improvement_pct']:+.1f} %)")
    extra = ", ".join(f"{arm} {r.timings_s.get('tolerance', 0.0):.2f} s" for arm, r in answer.arms.items())
    if answer.pair is not None:
        extra += f"; the pair {answer.pair.timings_s.get('tolerance', 0.0):.2f} s"
    print(f"tolerance (extra, in the answer): {extra}")
    if settings.cart_error is not None:
        both = ", ".join(f"{arm} {r.timings_s['tolerance'] + r.timings_s['robust']:.2f} s"
                         for arm, r in answer.arms.items())
        print(f"tolerance + robust (extra, in the answer, per arm): {both}")
        for arm, r in answer.arms.items():
            print(f"{arm}: {r.robust.sentence(arm)}")
        if done.pair is not None and done.pair.robust is not None:
            print(f"robust pair (after the answer): {done.timings_s['robust_pair']:.2f} s, "
                  f"{done.pair.robust.pair.pairs_checked} pairs checked")
            print(f"both arms: {done.pair.robust.sentence()}")
    # Cores used: CPU time over wall time per stage (2.0 on this 2-core machine: both busy).
    print("cores used: " + ", ".join(f"{name} {(c1 - c0) / max(t1 - t0, 1e-9):.2f} ({t1 - t0:.1f} s)"
                                     for (_, t0, c0), (name, t1, c1) in zip(marks, marks[1:])))
    print(f"answer, two arms: {answered['at']:.1f} s")
    print(f"total, two arms: {total:.1f} s")
    # Not timed: the whole exact grid, to check that the candidates held its optimum at every α.
    for arm, r in done.arms.items():
        grid = grid_bases(settings.ranges[arm], settings.grid)
        full = Scorer(patterns[arm][0], settings).parts(grid)
        alphas = (0.0, 0.25, 0.5, 0.75, 1.0)
        gaps = [scoring.combine(full, a).max() - r.grid_optimum(a).exact for a in alphas]
        first = [scoring.combine(full, a).max() - answer.arms[arm].grid_optimum(a).exact for a in alphas]
        print(f"check {arm}: whole exact grid ({len(grid)} bases) best minus the candidates' best at "
              f"α = 0, 0.25, 0.5, 0.75, 1: {', '.join(f'{g:.3f}' for g in gaps)} (the answer's: "
              f"{', '.join(f'{g:.3f}' for g in first)}); refined minus whole-grid best at α = {settings.alpha}: "
              f"{r.refined.exact - scoring.combine(full, settings.alpha).max():+.3f}")


if __name__ == "__main__":
    main()
