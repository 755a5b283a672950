"""The dashboard's texts, made from results alone (no viser): what a panel says is a pure
function of what was computed and what is on screen, tested without a server."""

from __future__ import annotations

import numpy as np

from app import report
from app.dashboard.views import OptimumResult, View


def recommendation_text(opt: OptimumResult, view: View, running: bool) -> str:
    """The Optimise panel's box: the one placement to set up (OptimumResult.recommendation), its
    room, its move from the recorded set-up, what a score means, and, where the controls on screen
    differ from what it was computed for, that they do. running: the optimisation goes on."""
    rec = opt.recommendation
    lines = [f"**Recommendation** for **{opt.recording}**: {rec.headline()}"]
    s = opt.settings
    if running and s.cart_error is not None and opt.pair is not None and opt.pair.robust is None:
        lines.append(f"⏳ Placing the pair robust to {s.robust_radius * 100:g} cm and ±{s.robust_theta_deg:g}° of "
                     "cart error; until then this is the nominal pair, with no room for it.")
    lines += [f"> {rec.arm_line(arm)}" for arm in rec.bases]
    lines.append(rec.models_line())
    lines += [f"⚠ {line}" for line in rec.room_lines()]
    if rec.moves:
        lines.append("From your recorded set-up (grey rings, arrows at the ports):")
        lines += [f"- {line}" for line in rec.instructions()]
    diff = opt.stale(view)
    if diff:
        lines.append("⚠ **Not for the settings on screen**: computed for " + "; ".join(diff) + ". The ghosts, the "
                     "Set-up view and Export show this recommendation. Press **Place again** for the settings on "
                     "screen.")
    lines.append(f"<small>{report.SCORE_MEANING}</small>")
    return "\n\n".join(lines)


def optimum_text(opt: OptimumResult, view: View, running: bool, pair_here) -> str:
    """The Optimise panel's text for an optimisation ``opt`` while ``view`` is on screen:
    each arm's placement and figures, what the ghosts show at the view's α, the pair, the
    warnings, and how the optimum's settings differ from the view's. running: the
    surrogates are still running; pair_here: :func:`~app.dashboard.state.pair_at_view_alpha`."""
    head = f"Optimum for **{opt.recording}** (α = {opt.view.alpha:.2f}, base height {opt.view.base_z:.3f} m):"
    if not opt.complete:
        head += ("  \n⏳ The exact answer. The paper's surrogates (Table I, the surrogate optimum, the test-task "
                 "comparison) are still running." if running else
                 "  \nThe exact answer alone: the surrogates did not finish.")
    study = next(iter(opt.arms.values())).candidates is None
    if opt.complete and not study and not any(r.surrogates for r in opt.arms.values()):
        head += ("  \nThe exact answer (budget “answer only”): the paper's surrogates (Table I, the surrogate "
                 "optimum, the test-task comparison) were not run.")
    if study:
        head += (f"  \nFrom the study {opt.provenance.get('sources', {}).get('study', '')} (its α = "
                 f"{opt.view.alpha:g}; pick another in the Study panel). The ghosts stay at this result.")
    elif view.recording == opt.recording and not np.isclose(view.alpha, opt.view.alpha):
        shown = "; ".join(f"{arm} X {g.x * 100:.1f} cm, Y {g.y * 100:.1f} cm, Θ {g.theta_deg:.1f}°, "
                          f"exact {g.exact:.1f}"
                          for arm, g in ((a, r.optimum_at(view.alpha)) for a, r in opt.arms.items()))
        head += f"  \nEach arm alone, the exact optimum at α = {view.alpha:.2f}: {shown}."
        head += (f" The exact grid's two score parts serve every α; the refined optimum below (and Table I) "
                 f"are at α = {opt.view.alpha:.2f}.")
    if opt.pair is not None:
        p = opt.pair.to_dict()
        c = p["clearance"]
        head += (f"  \n**Both arms together**: {p['message']} Ports {p['port_separation_m'] * 100:.1f} cm apart, "
                 f"minimum clearance {c['min_clearance_m'] * 100:.1f} cm, given up {p['score_lost']:.1f} "
                 f"({p['score_lost_pct']:.1f} %).")
        if p["feasible"]:
            head += "  \n" + "; ".join(f"{arm} X {b['x'] * 100:.1f} cm, Y {b['y'] * 100:.1f} cm, "
                                       f"Θ {b['theta_deg']:.1f}°" for arm, b in p["bases"].items())
            if not np.isclose(view.alpha, opt.settings.alpha):
                again = pair_here
                if again is None:
                    head += f"  \n⏳ Placing the pair at α = {view.alpha:.2f} for a preview…"
                else:
                    a = again.to_dict()
                    head += (f"  \nAt α = {view.alpha:.2f} the pair would be (placed again from the exact grid "
                             "candidates, a preview: Place again makes a recommendation of it): " + "; ".join(
                                 f"{arm} X {b['x'] * 100:.1f} cm, Y {b['y'] * 100:.1f} cm, Θ {b['theta_deg']:.1f}°"
                                 for arm, b in a["bases"].items())
                             + f" (given up {a['score_lost_pct']:.1f} %)." + ("" if a["feasible"] else
                                                                              f" ⚠ {a['message']}"))
        if opt.pair.robust is not None:
            rp = opt.pair.robust
            head += f"  \nBoth arms {rp.sentence()}" + ("" if not rp.pair.feasible else ": " + "; ".join(
                f"{arm} X {b['x'] * 100:.1f} cm, Y {b['y'] * 100:.1f} cm, Θ {b['theta_deg']:.1f}°"
                for arm, b in rp.to_dict()["bases"].items())) + "."
    warnings = [w for r in opt.arms.values() for w in r.warnings] + (opt.pair.warnings() if opt.pair else [])
    if warnings:
        head += "  \n" + "  \n".join(f"⚠ {w}" for w in warnings)
    diff = opt.differences(view)
    if diff:
        where = ("not the recording on screen: no ghosts drawn" if view.recording != opt.recording
                 else "the ghosts show that optimum, not one for the settings on screen")
        head += "  \n⚠ Computed with " + "; ".join(diff) + f" — {where}. Optimise again for the current view."
    return head + "\n\n" + "\n\n".join(_arm_lines(opt))


def _arm_lines(opt: OptimumResult) -> list[str]:
    """Each arm's placement and figures: the exact answer's, or the paper's (Table I, test tasks)."""
    lines = []
    for arm, r in opt.arms.items():
        f, o = r.refined, r.optimum
        where = f"**{arm} arm**: X {f.x * 100:.1f} cm, Y {f.y * 100:.1f} cm, Θ {f.theta_deg:.1f}°  \n"
        if r.robust is not None:
            where += f"{r.robust.sentence(arm)}  \n"
        if not r.surrogates:
            lines.append(where + f"exact {f.exact:.1f} (from the {f.start}, refined) · "
                                 f"reachable {r.reachability:.0%}")
            continue
        lines.append(
            where + f"predicted {o.predicted:.1f} · exact {o.exact:.1f} · refined {f.exact:.1f} · "
            f"grid best {r.grid_exact_best.exact:.1f}  \n"
            + (
                f"test: {r.random['optimum_exact']:.1f} vs random {r.random['mean']:.1f} ± {r.random['sd']:.1f}"
                f" ({r.random['improvement_pct']:+.1f} %)  \n"
                if r.random
                else ""
            )
            + "RMSE "
            + ", ".join(f"{k} {v['rmse']:.2f}" for k, v in r.regressors.items())
        )
    return lines


def tolerance_text(tolerances: dict) -> str:
    """How far off the ghosts' placements may be (the disks under them), one line per arm and level."""
    return "**Tolerance** (disks under the ghosts):  \n" + "  \n".join(
        f"{t.sentence(arm)}" for arm, ts in tolerances.items() for t in ts)
