"""The optimisation's results as the command line prints them."""

from __future__ import annotations

import numpy as np

from app import clearance, recommendation
from app.base_pose import BasePose


def print_result(arm, r) -> None:
    f, g = r.refined, r.grid_exact_best
    if r.surrogates:
        o = r.optimum
        print(f"[{arm} arm] best model: {r.best_model}; " + ", ".join(
            f"{k} RMSE {v['rmse']:.2f}" for k, v in r.regressors.items()))
        print(f"  surrogate optimum X {o.x * 100:.1f} cm, Y {o.y * 100:.1f} cm, Θ {o.theta_deg:.1f}°: "
              f"predicted {o.predicted:.2f}, exact {o.exact:.2f}")
    else:
        print(f"[{arm} arm] exact answer (surrogates not run)")
    print(
        f"  refined           X {f.x * 100:.1f} cm, Y {f.y * 100:.1f} cm, Θ {f.theta_deg:.1f}°: "
        f"exact {f.exact:.2f} (from the {f.start}; reachability {r.reachability:.0%})"
    )
    print(
        f"  best exact on grid X {g.x * 100:.1f} cm, Y {g.y * 100:.1f} cm, Θ {g.theta_deg:.1f}°: "
        f"exact {g.exact:.2f}"
    )
    for t in r.tolerance:
        print(f"  tolerance {t.level:.0%}: {t.sentence(arm)}")
    if r.robust is not None:
        print(f"  {r.robust.sentence(arm)}")
    if r.random:
        q = r.random
        print(f"  test tasks: optimum {q['optimum_exact']:.2f} vs random {q['mean']:.2f} ± {q['sd']:.2f} "
              f"(n = {q['n']}), percentile {q['optimum_percentile']:.1f}, improvement {q['improvement_pct']:+.1f} %; "
              f"reachability at the optimum {q['reachability']:.0%}")


def answer_lines(placement, settings) -> list[str]:
    """The answer, as soon as it is known (before the surrogates); then the recommendation once
    the pair robust to the cart error is placed."""
    if placement.pair is not None and placement.pair.robust is not None:
        rec = recommendation.recommend(placement.arms, placement.pair, settings)
        t = placement.timings_s["answer"] + placement.timings_s.get("robust_pair", 0.0)
        return [f"recommendation ({t:.1f} s; the surrogates follow): {rec.headline()}"] + [
            f"  {rec.arm_line(arm)}" for arm in rec.bases]
    t = placement.timings_s["answer"]
    lines = [f"answer (exact, {t:.1f} s{'' if placement.complete else '; the surrogates follow'}):"]
    for arm, r in placement.arms.items():
        f = r.refined
        lines.append(f"  {arm:<5} X {f.x * 100:.1f} cm, Y {f.y * 100:.1f} cm, Θ {f.theta_deg:.1f}°: "
                     f"exact {f.exact:.2f}")
    if placement.pair is not None:
        lines.append(f"  both arms: {placement.pair.message}")
        for arm, b in placement.pair.bases.items():
            lines.append(f"  {arm:<5} X {b[0] * 100:.1f} cm, Y {b[1] * 100:.1f} cm, Θ {np.degrees(b[2]):.1f}°: "
                         f"exact {placement.pair.scores[arm]:.2f}")
    return lines


def print_pair(both) -> None:
    d = both.to_dict()
    print(f"[both arms] {d['message']}")
    for arm, b in d["bases"].items():
        print(
            f"  {arm:<5} X {b['x'] * 100:.1f} cm, Y {b['y'] * 100:.1f} cm, Θ {b['theta_deg']:.1f}°: "
            f"exact {b['exact']:.2f}"
        )
    c = d["clearance"]
    print(f"  summed {d['total']:.2f} (alone {d['unconstrained']['total']:.2f}, given up {d['score_lost']:.2f}, "
          f"{d['score_lost_pct']:.2f} %); ports {d['port_separation_m'] * 100:.1f} cm apart; "
          f"minimum clearance: {clearance.closest_words(c)}; closer than {c['threshold_m'] * 100:.1f} cm "
          f"{100 * c['below_threshold_share']:.1f} % of the time")
    for arm, ts in both.tolerance.items():
        for t in ts:
            print(f"  tolerance {t.level:.0%}: {t.sentence(arm)}")
    r = both.robust
    if r is not None:
        print(f"  {r.sentence()}")
        for arm, b in (r.pair.bases.items() if r.pair.feasible else ()):
            pose = BasePose.from_array(b)
            print(f"    {arm:<5} X {pose.x * 100:.1f} cm, Y {pose.y * 100:.1f} cm, Θ {pose.theta_deg:.1f}°: exact "
                  f"{r.exact[arm]:.2f}, worst {r.worst[arm]:.2f} (the nominal pair: {r.nominal_exact[arm]:.2f}, worst "
                  f"{r.nominal_worst[arm]:.2f})")


def compare_lines(rows: dict, pairs: dict) -> list[str]:
    """compare's table: each operator's arms (rows: operator → arm → ArmResult JSON), then the
    pairs (operator → PairResult JSON) where both arms were placed together."""
    header = (f"{'operator':<14}{'arm':<7}{'X [cm]':>8}{'Y [cm]':>8}{'Θ [°]':>8}{'exact':>10}{'test opt':>10}"
              f"{'random':>18}{'improv.':>9}")
    lines = [header, "-" * len(header)]
    for op, arms in rows.items():
        for arm, r in arms.items():
            f, q = r["refined"], r.get("random")
            rand = f"{q['mean']:.1f} ± {q['sd']:.1f}" if q else "—"
            test_opt = f"{q['optimum_exact']:.1f}" if q else "—"  # no test recordings, or the answer alone
            improvement = f"{q['improvement_pct']:+.1f}%" if q else "—"
            lines.append(
                f"{op:<14}{arm:<7}{f['x'] * 100:>8.1f}{f['y'] * 100:>8.1f}{f['theta_deg']:>8.1f}{f['exact']:>10.1f}"
                f"{test_opt:>10}{rand:>18}{improvement:>9}"
            )
    if pairs:
        head = (f"{'operator':<14}{'left X, Y, Θ':>20}{'right X, Y, Θ':>22}{'sep [cm]':>10}{'clear [cm]':>12}"
                f"{'given up':>10}")
        lines += ["", "Both arms together (clearance, port separation, regions):", head, "-" * len(head)]
        for op, p in pairs.items():
            b = p["bases"]
            fmt = lambda x: f"{x['x'] * 100:.1f}, {x['y'] * 100:.1f}, {x['theta_deg']:.1f}"
            lines.append(f"{op:<14}{fmt(b['left']):>20}{fmt(b['right']):>22}{p['port_separation_m'] * 100:>10.1f}"
                         f"{p['clearance']['min_clearance_m'] * 100:>12.2f}{p['score_lost_pct']:>9.2f}%"
                         + ("" if p["feasible"] else "  infeasible"))
    return lines


def team_lines(team: dict, team_pair, objective: str | None) -> list[str]:
    """compare --team's lines: the team's base per arm (app.team.TeamResult), then the team pair
    (app.team.TeamPair) or None."""
    lines = []
    if team:
        lines += ["", f"One placement for the team ({objective} of each operator's score over their own optimum):"]
        for arm, t in team.items():
            b = t.base
            lines.append(f"  {arm:<5} X {b.x * 100:.1f} cm, Y {b.y * 100:.1f} cm, Θ {b.theta_deg:.1f}°: "
                         f"{objective} {t.value:.1%} of the own optima")
            for op, loss in t.losses().items():
                lines.append(f"    {op:<14} exact {t.scores[op]:.1f} (own optimum {t.own[op]:.1f}): loss {loss:.2%}")
            if t.robust is not None:
                r, e = t.robust, t.robust.error
                lines.append(f"  {arm:<5} robust to {e.radius_m * 100:g} cm and ±{e.theta_deg:g}°: "
                             f"X {r.base.x * 100:.1f} cm, Y {r.base.y * 100:.1f} cm, Θ {r.base.theta_deg:.1f}°: "
                             f"{objective} {r.worst:.1%} of the own optima in the worst case (the team base: "
                             f"{r.nominal_worst:.1%})")
                for op, loss in t.losses(t.robust_scores).items():
                    lines.append(f"    {op:<14} exact {t.robust_scores[op]:.1f}: loss {loss:.2%}")
    if team_pair is not None:
        p = team_pair.pair
        lines += ["", f"Both arms together for the team (clearance over every operator's recording): {p.message}"]
        losses = team_pair.losses()
        for arm, b in p.bases.items():
            pose = BasePose.from_array(b)
            lines.append(f"  {arm:<5} X {pose.x * 100:.1f} cm, Y {pose.y * 100:.1f} cm, Θ {pose.theta_deg:.1f}°: "
                         f"{objective} {p.scores[arm]:.1%} of the own optima")
            for op, loss in losses[arm].items():
                lines.append(f"    {op:<14} exact {team_pair.scores[arm][op]:.1f} (own optimum "
                             f"{team_pair.own[arm][op]:.1f}): loss {loss:.2%}")
        for op, c in team_pair.clearance.items():
            lines.append(f"  {op:<14} closest {c['min_clearance_m'] * 100:.2f} cm at {c['min_clearance_at_s']:.1f} s")
    return lines
