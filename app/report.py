"""Writing an optimisation's results: result.json, contour PNGs and report.html."""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import json
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from string import Template

import numpy as np

from app import clearance, move, replay
from app import recommendation as recommend_
from app.base_pose import BasePose, body_direction
from app.files import json_default, write_atomic
from app.optimize import ArmResult
from app.resources import STATIC
from app.settings import Settings


def all_warnings(results: dict[str, ArmResult], provenance: dict | None = None, pair=None) -> list[str]:
    """The recordings' warnings, then each arm's, then the pair's: what report.html and
    result.json list first."""
    return (list((provenance or {}).get("warnings", [])) + [w for r in results.values() for w in r.warnings]
            + (pair.warnings() if pair is not None else []))


REPLAY_NAMES = ("range centre", "optimum")
#: What a score is, in a line, for anyone who reads one.
SCORE_MEANING = ("A score sums, over the surgeon's habitual poses, how far each stays from its joint limits and "
                 "from losing dexterity; higher is better, and it only compares placements of the same recording.")


def recommendation(settings: Settings, results: dict[str, ArmResult], provenance: dict | None = None, pair=None):
    """The app.recommendation.Recommendation of a result, with the move from the recorded set-up
    (provenance's ``move``) where there is one."""
    return recommend_.recommend(results, pair, settings).with_moves((provenance or {}).get("move") or {})


def result_dict(settings: Settings, results: dict[str, ArmResult], provenance: dict | None = None,
                replays: dict | None = None, pair=None) -> dict:
    """result.json: settings, per-arm results, warnings, timings, and where the data came from.

    provenance: ``sources`` (the recordings), ``frames`` (each one's frame_info) and
    ``warnings`` (the recordings' own), as :func:`app.cli.run_optimization` gives them;
    replays: arm → (Replay at the middle of the range, Replay at the optimum); pair: the
    app.pair.PairResult of both arms together, if computed. ``recommendation``: the one placement
    to set up (:func:`recommendation`); ``notice`` (provenance's, e.g. a dashboard export's): what
    the file is for, where it may differ from what was on screen.
    """
    timings = {f"{arm}.{k}": round(v, 3) for arm, r in results.items() for k, v in r.timings_s.items()}
    timings["total"] = round(sum(timings.values()), 3)
    provenance = provenance or {}
    return {
        "settings": settings.to_dict(),
        **({"notice": provenance["notice"]} if provenance.get("notice") else {}),
        "recommendation": recommendation(settings, results, provenance, pair).to_dict(),
        "warnings": all_warnings(results, provenance, pair),
        "arms": {arm: {**r.to_dict(), "model": settings.arm_model(arm).to_dict()} for arm, r in results.items()},
        "timings_s": timings,
        **{k: provenance[k] for k in ("sources", "frames", "move") if k in provenance},
        **({"replay": {arm: replay.compare_replays(*both, names=REPLAY_NAMES) for arm, both in replays.items()}}
           if replays else {}),
        **({"pair": pair.to_dict()} if pair is not None else {}),
    }


def contour_png(result: ArmResult, rec=None) -> bytes:
    """The score map of :func:`contour_figure` as PNG bytes."""
    return _png(contour_figure(result, rec))


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def replay_figure(arm: str, replays):
    """The recorded motion's score over time at each placement, stretches near a joint limit
    shaded: a matplotlib Figure, one row per placement (``replays``: Replays in REPLAY_NAMES order)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 1.2 + 1.4 * len(replays)), dpi=100)
    axes = fig.subplots(len(replays), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name, r in zip(axes, REPLAY_NAMES, replays):
        # At most ~1,500 points: a 10-minute recording drawn sample by sample is just ink.
        step = max(1, len(r.t) // 1500)
        n = len(r.t) // step * step
        t = r.t[:n].reshape(-1, step).mean(axis=1)
        ax.plot(t, r.total[:n].reshape(-1, step).mean(axis=1), lw=0.8, color="#336bbf", label="JM + LM + AM")
        near = r.near_limit.any(axis=1)[:n].reshape(-1, step).any(axis=1)
        ax.fill_between(t, 0, 3, where=near, step="mid", color="#d9822b", alpha=0.35, lw=0,
                        label="a joint within 10 % of a limit")
        ax.set_ylim(0, 3)
        ax.set_ylabel(name, fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_title(f"{arm} arm: the recorded motion replayed", fontsize=9)
    axes[0].legend(fontsize=7, loc="lower right")
    axes[-1].set_xlabel("time [s]", fontsize=8)
    fig.tight_layout()
    return fig


def _replay_html(replays: dict | None, pngs: dict[str, bytes]) -> str:
    if not replays:
        return "<p class='note'>Not computed for this result.</p>"
    parts = []
    for arm, pair in replays.items():
        rows = replay.comparison_rows(replay.compare_replays(*pair, names=REPLAY_NAMES))
        parts.append(f"<h3>{arm.capitalize()} arm</h3>" + table_html([list(r) for r in rows[1:]], list(rows[0]))
                     + f"<img class='wide' alt='{arm} replay' src='data:image/png;base64,"
                       f"{base64.b64encode(pngs[arm]).decode()}'>")
    return (
        "<p class='note'>The recorded motion (training recording) replayed on the arm, sample by sample, at "
        "the middle of the arm's base range and at the recommended placement (both arms together when both were "
        "placed). LM / AM thresholds: the 10th percentile at "
        "the optimum. Velocity limits: the dVRK's own PSM trajectory limits.</p>" + "".join(parts)
    )


ARM_COLOURS = {"left": "#336bbf", "right": "#d9822b"}


def placement_figure(settings: Settings, pair):
    """Top-down view of the two-arm placement (app.pair.PairResult): on the left the whole
    arms (their footprint over the recording, faint, and at its first moment, solid), on the
    right a close-up of the ports with the workspace box, the port regions, the minimum
    separation around each port, the separation and the clearance."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Polygon, Rectangle

    fig = Figure(figsize=(10.0, 4.8), dpi=100)
    wide, close = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.15, 1.0]})
    ws_c, ws_s = np.array(settings.workspace_center), np.array(settings.workspace_size)
    d = pair.to_dict()
    for ax in (wide, close):
        ax.add_patch(Rectangle(ws_c[:2] - ws_s[:2] / 2, ws_s[0], ws_s[1], fill=False, lw=1.2, ls="-", color="#555",
                               label="workspace box"))
    for arm, seg in pair.footprints.items():
        colour = ARM_COLOURS[arm]
        for k in range(len(seg)):
            wide.plot(seg[k, :, :, 0].T, seg[k, :, :, 1].T, color=colour, alpha=0.06, lw=3, solid_capstyle="round")
        wide.plot(seg[0, :, :, 0].T, seg[0, :, :, 1].T, color=colour, lw=2, solid_capstyle="round")
        b = d["bases"][arm]
        for ax in (wide, close):
            ax.plot(b["x"], b["y"], "o", color=colour, markersize=7, markeredgecolor="black", zorder=5,
                    label=f"{arm} port")
        body = BasePose.from_dict(b).body_direction()
        close.annotate("", xy=(b["x"] + 0.035 * body[0], b["y"] + 0.035 * body[1]), xytext=(b["x"], b["y"]),
                       arrowprops=dict(arrowstyle="->", color=colour, lw=1.5))
        close.text(b["x"] + 0.04 * body[0], b["y"] + 0.04 * body[1],
                   f"{arm}: X {b['x'] * 100:.1f}, Y {b['y'] * 100:.1f} cm\nΘ {b['theta_deg']:.1f}°",
                   fontsize=7, color=colour, ha="center", va="center")
        region = np.array(d["constraints"]["port_regions"][arm])
        close.add_patch(Polygon(region, closed=True, fill=False, ls="--", lw=1, color=colour))
        if settings.port_separation > 0:
            close.add_patch(Circle((b["x"], b["y"]), settings.port_separation, fill=False, ls=":", lw=1, color=colour))
        _draw_tolerance(close, pair.tolerance.get(arm, []), colour)
    bl, br = d["bases"]["left"], d["bases"]["right"]
    close.plot([bl["x"], br["x"]], [bl["y"], br["y"]], color="black", lw=0.8)
    close.text((bl["x"] + br["x"]) / 2, (bl["y"] + br["y"]) / 2, f" {d['port_separation_m'] * 100:.1f} cm",
               fontsize=8, va="center")
    c = d["clearance"]
    clear = (f"outside the patient, {clearance.closest_words(c)}" if c else "clearance not checked")
    fig.suptitle(f"Ports {d['port_separation_m'] * 100:.1f} cm apart; {clear}"
                 + ("" if d["feasible"] else " (NO FEASIBLE PAIR: the single-arm optima)"), fontsize=10)
    wide.set_title("Both arms from above (faint: over the recording)", fontsize=9)
    close.set_title("Ports (dashed: allowed regions, dotted: minimum separation)", fontsize=9)
    wide.set_aspect("equal")
    close.set_aspect("equal")
    pts = np.array([[bl["x"], bl["y"]], [br["x"], br["y"]]])
    regions = np.vstack([np.array(v) for v in d["constraints"]["port_regions"].values()])
    lo = np.minimum(np.minimum(pts.min(axis=0), regions.min(axis=0)), ws_c[:2] - ws_s[:2] / 2) - 0.04
    hi = np.maximum(np.maximum(pts.max(axis=0), regions.max(axis=0)), ws_c[:2] + ws_s[:2] / 2) + 0.04
    close.set_xlim(lo[0], hi[0])
    close.set_ylim(lo[1], hi[1])
    for ax in (wide, close):
        ax.set_xlabel("X [m]", fontsize=8)
        ax.set_ylabel("Y [m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.2)
    handles, labels = close.get_legend_handles_labels()
    close.legend(handles[:3], labels[:3], fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def _pair_html(pair, png: bytes | None) -> str:
    """The opening section of the report when both arms were placed together."""
    d = pair.to_dict()
    c = d["clearance"]
    rows = [["summed score", f"{d['total']:.1f}", f"{d['unconstrained']['total']:.1f}"]]
    for arm in ("left", "right"):
        b, u = d["bases"][arm], d["unconstrained"]["bases"][arm]
        rows.append([f"{arm} port X, Y [cm], Θ [°]", f"{b['x'] * 100:.1f}, {b['y'] * 100:.1f}, {b['theta_deg']:.1f}",
                     f"{u['x'] * 100:.1f}, {u['y'] * 100:.1f}, {u['theta_deg']:.1f}"])
    rows.append(["port separation", f"{d['port_separation_m'] * 100:.1f} cm", ""])
    if c:
        rows.append(["closest approach (outside the patient)", clearance.closest_words(c), ""])
        rows.append(
            [f"time closer than {c['threshold_m'] * 100:.1f} cm", f"{100 * c['below_threshold_share']:.1f} %", ""]
        )
    cons = d["constraints"]
    note = (f"Constraints: clearance ≥ {cons['clearance_m'] * 100:.1f} cm between the arms' capsules over the whole "
            "training recording" if cons["clearance_m"] is not None else "Constraints: clearance not checked")
    note += (f"; ports ≥ {cons['port_separation_m'] * 100:.1f} cm apart" if cons["port_separation_m"] > 0 else "")
    note += "; each port inside its region (dashed). Score given up to the constraints: "
    note += f"{d['score_lost']:.1f} ({d['score_lost_pct']:.1f} %)."
    img = (f"<img class='wide' alt='placement from above' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"
           if png else "")
    status = "" if d["feasible"] else "<p class='warn'><b>⚠ No placement of both arms meets the constraints.</b></p>"
    robust = f"<p>Both arms {html.escape(pair.robust.sentence())}.</p>" if pair.robust is not None else ""
    if pair.robust is not None and pair.robust.pair.feasible:
        rp = pair.robust
        robust += table_html([[arm, f"{b['x'] * 100:.1f}, {b['y'] * 100:.1f}, {b['theta_deg']:.1f}",
                               f"{rp.exact[arm]:.1f}", f"{rp.worst[arm]:.1f}", f"{rp.nominal_exact[arm]:.1f}",
                               f"{rp.nominal_worst[arm]:.1f}"] for arm, b in rp.to_dict()["bases"].items()],
                             ["robust pair", "X, Y [cm], Θ [°]", "exact", "worst", "nominal pair: exact", "worst"])
    return (
        img
        + status
        + f"<p>{html.escape(d['message'])}</p>"
        + table_html(rows, ["", "both arms together", "each arm alone"])
        + f"<p class='note'>{html.escape(note)}</p>"
        + robust
    )


def contour_figure(result: ArmResult, rec=None):
    """Score contours over X–Y at fixed Θ with the optimum marked (paper Fig. 6); with ``rec``
    (app.recommendation.Recommendation) the recommended base and its room are what is marked, the
    arm's own optimum a small cross.

    Drawn on a bare :class:`~matplotlib.figure.Figure`, never pyplot: pyplot keeps global
    state and is not safe from the dashboard's worker threads.
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import FormatStrFormatter, MaxNLocator

    c = result.contour
    fig = Figure(figsize=(5.2, 4.4), dpi=110)
    ax = fig.subplots()
    cs = ax.contourf(c["x"], c["y"], c["exact"], levels=20, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="exact score")
    mine = rec is not None and result.arm in rec.bases and not np.allclose(
        rec.bases[result.arm].to_array(), result.refined.to_array())
    if mine:
        b = rec.bases[result.arm]
        ax.plot(result.refined.x, result.refined.y, marker="x", color="white", markersize=8, linestyle="none",
                label="this arm alone")
        ax.plot(b.x, b.y, marker="*", color="#ff4d4d", markersize=14, markeredgecolor="white", linestyle="none",
                label=f"recommended (Θ {b.theta_deg:.1f}°)")
        tolerances = rec.tolerance.get(result.arm, [])
    else:
        ax.plot(result.refined.x, result.refined.y, marker="*", color="#ff4d4d", markersize=14,
                markeredgecolor="white", linestyle="none", label="recommended" if rec is not None else "optimum")
        tolerances = result.tolerance
        thresholds = sorted(t.threshold for t in tolerances if np.isclose(np.radians(c["theta_deg"]), t.base[2]))
        if thresholds and np.nanmax(c["exact"]) > thresholds[0]:  # the level contours, where the region is drawn
            ax.contour(c["x"], c["y"], c["exact"], levels=thresholds, colors="white", linewidths=0.6)
    _draw_tolerance(ax, tolerances, "white")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    # At most 5 ticks, short labels: on narrow ranges matplotlib's defaults run together.
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(MaxNLocator(nbins=5))
        axis.set_major_formatter(FormatStrFormatter("%.3g"))
    ax.set_title(f"{result.arm} arm, Θ = {c['theta_deg']:.1f}°")
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


TOLERANCE_STYLES = ("-", "--", ":", "-.")


def _draw_tolerance(ax, tolerances, colour: str) -> None:
    """Each level's tolerance around its base on a top-down axes in metres: the disk (solid) and,
    where the score alone set it, the fitted region's ellipse (thin), labelled in cm."""
    from matplotlib.patches import Circle

    for t, ls in zip(tolerances, TOLERANCE_STYLES):
        if t.radius_m > 0:
            ax.add_patch(Circle(t.base[:2], t.radius_m, fill=False, lw=1.4, ls=ls, color=colour,
                                label=f"within {t.level:.0%}: {t.radius_m * 100:.1f} cm"))
        if t.limited_by == "score":  # the score's region; where a constraint binds, it is not where to stay
            e = t.ellipse.points(t.base[:2])
            ax.plot(e[:, 0], e[:, 1], lw=0.7, ls=ls, color=colour)


def table_html(rows: list[list[str]], header: list[str], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table class='{cls}'><tr>{head}</tr>{body}</table>" if cls else f"<table><tr>{head}</tr>{body}</table>"


def _placement(r: ArmResult, rec) -> str:
    """An arm's recommended placement in words, against its own best (rec: the recommendation)."""
    ref, b = r.refined, rec.bases[r.arm]
    alone = np.allclose(b.to_array(), ref.to_array())
    return (
        f"<div class='placement'><b>{r.arm.capitalize()} arm</b> ({html.escape(rec.models.get(r.arm, ''))}): "
        f"put the remote centre (port) at "
        f"X = {b.x * 100:.1f} cm, Y = {b.y * 100:.1f} cm and turn the arm to Θ = {b.theta_deg:.1f}°. "
        f"Exact score {rec.scores[r.arm]:.1f}"
        + (f"; {r.reachability:.0%} of the working-pattern poses are reachable there." if alone else
           f" (alone, this arm's best is {ref.exact:.1f} at X = {ref.x * 100:.1f} cm, Y = {ref.y * 100:.1f} cm, "
           f"Θ = {ref.theta_deg:.1f}°).")
        + _tolerance_html(rec.tolerance.get(r.arm, []), r.arm, r.robust if rec.kind == recommend_.EACH_ARM else None)
        + (" <b>⚠ Not trustworthy as it stands: see the warnings above.</b>" if r.warnings else "") + "</div>"
    )


def _tolerance_html(tolerances, arm: str, robust=None) -> str:
    """How far off the placement may be, in words, one line per level; and the robust base."""
    return "".join(f"<br>Tolerance: {html.escape(t.sentence(arm))}." for t in tolerances) + (
        f"<br>Robust placement: {html.escape(robust.sentence(arm))}." if robust is not None else "")


def move_figure(settings: Settings, moves: dict):
    """Top-down view of the recorded set-up (grey) and the recommendation (each arm's colour),
    an arrow from each recorded port to its recommended one, the arms' headings, and the
    workspace box: a matplotlib Figure (moves: app.move.setup_moves)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    fig = Figure(figsize=(6.4, 4.8), dpi=100)
    ax = fig.subplots()
    ws_c, ws_s = np.array(settings.workspace_center), np.array(settings.workspace_size)
    ax.add_patch(Rectangle((ws_c[:2] - ws_s[:2] / 2) * 100, ws_s[0] * 100, ws_s[1] * 100, fill=False, lw=1.0,
                           color="#555", label="workspace box"))
    for arm, m in moves.items():
        for where, colour, label in ((m["from"], "#8a8a8a", "recorded"), (m["to"], ARM_COLOURS[arm], "recommended")):
            x, y, t = where["x"] * 100, where["y"] * 100, np.radians(where["theta_deg"])
            body = body_direction(t) * 3.0  # 3 cm
            ax.plot(x, y, "o", color=colour, markersize=8, markeredgecolor="black", zorder=5,
                    label=f"{arm}: {label}")
            ax.annotate("", xy=(x + body[0], y + body[1]), xytext=(x, y),
                        arrowprops=dict(arrowstyle="->", color=colour, lw=1.5))
            ax.plot(x + body[0], y + body[1], alpha=0.0)  # annotations do not widen the axes: the tip does
        start, end = (m["from"]["x"] * 100, m["from"]["y"] * 100), (m["to"]["x"] * 100, m["to"]["y"] * 100)
        ax.annotate("", xy=end, xytext=start,
                    arrowprops=dict(arrowstyle="-|>", color=ARM_COLOURS[arm], lw=2.0, ls="--"))
        ax.text(m["to"]["x"] * 100, m["to"]["y"] * 100 - 1.2,
                f"{m['distance_cm']:.1f} cm, {m['dtheta_deg']:+.1f}°", fontsize=8, ha="center", color=ARM_COLOURS[arm])
    ax.set_aspect("equal")
    ax.set_xlabel("X [cm]")
    ax.set_ylabel("Y [cm] (+y: the left arm's side)")
    ax.set_title("Your set-up (grey) and the recommendation: each port's move and turn", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.margins(0.15)
    return fig


def setup_figure(settings: Settings, placements: dict, moves: dict | None = None):
    """The set-up sheet's top-down figure in cm, readable from across a room: each port with its
    arm's heading, its tolerance disk (the first level) and coordinates, the ports' separation,
    the workspace box, and the move from the recorded set-up where there is one. placements:
    arm → (base (3,), exact score, tolerances), the recommendation's."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Rectangle

    fig = Figure(figsize=(7.0, 5.6), dpi=110)
    ax = fig.subplots()
    ws_c, ws_s = np.array(settings.workspace_center) * 100, np.array(settings.workspace_size) * 100
    ax.add_patch(Rectangle(ws_c[:2] - ws_s[:2] / 2, ws_s[0], ws_s[1], fill=False, lw=1.2, color="#555"))
    ax.text(ws_c[0] - ws_s[0] / 2 + 0.5, ws_c[1] + ws_s[1] / 2 - 0.5, "workspace", ha="left", va="top", fontsize=10,
            color="#555")
    for arm, (b, _, tols) in placements.items():
        colour = ARM_COLOURS[arm]
        x, y, t = b[0] * 100, b[1] * 100, b[2]
        body = body_direction(t) * 5.0  # 5 cm
        if tols and tols[0].radius_m > 0:
            ax.add_patch(Circle((x, y), tols[0].radius_m * 100, color=colour, alpha=0.2, lw=0))
        ax.plot(x, y, "o", color=colour, markersize=12, markeredgecolor="black", zorder=5)
        ax.annotate("", xy=(x + body[0], y + body[1]), xytext=(x, y),
                    arrowprops=dict(arrowstyle="-|>", color=colour, lw=3))
        ax.plot(x + body[0], y + body[1], alpha=0.0)  # annotations do not widen the axes: the tip does
        tol = f"\n{recommend_.room_cell(tols[0])} ({tols[0].level:.0%})" if tols else ""
        # The label beyond the arrow's tip: the arms point away from the table, so it stays clear of both.
        ax.text(x + 2.0 * body[0], y + 2.0 * body[1], f"{arm.upper()}\nX {x:.1f}  Y {y:.1f} cm\nΘ {np.degrees(t):.1f}°"
                + tol, ha="center", va="center", fontsize=12, fontweight="bold", color=colour)
        ax.plot(x + 3.2 * body[0], y + 3.2 * body[1], alpha=0.0)
        m = (moves or {}).get(arm)
        if m is not None:
            ax.annotate("", xy=(x, y), xytext=(m["from"]["x"] * 100, m["from"]["y"] * 100),
                        arrowprops=dict(arrowstyle="-|>", color="#8a8a8a", lw=2, ls="--"))
            ax.plot(m["from"]["x"] * 100, m["from"]["y"] * 100, "o", color="#8a8a8a", markersize=9)
    if {"left", "right"} <= set(placements):
        (bl, _, _), (br, _, _) = placements["left"], placements["right"]
        ax.plot([bl[0] * 100, br[0] * 100], [bl[1] * 100, br[1] * 100], color="black", lw=1, ls=":")
        sep = np.hypot(*(bl[:2] - br[:2])) * 100
        ax.text((bl[0] + br[0]) * 50, (bl[1] + br[1]) * 50, f"  ports {sep:.1f} cm apart",
                fontsize=11, va="center", ha="left")
    ax.set_aspect("equal")
    ax.margins(0.25)
    ax.set_xlabel("X [cm] (along the table)", fontsize=11)
    ax.set_ylabel("Y [cm] (+y: the patient's left)", fontsize=11)
    ax.tick_params(labelsize=10)
    ax.grid(alpha=0.25)
    fig.tight_layout()
    return fig


def _sheet_html(settings: Settings, rec, title: str, generated: str, notice: str = "") -> str:
    """The one-page set-up sheet of the recommendation (app.recommendation.Recommendation): what to
    place where, how precisely, how to get there from the recorded set-up, and a line to sign.
    With print CSS it is all that prints, on one A4 page."""
    placements = {arm: (b.to_array(), rec.scores[arm], rec.tolerance.get(arm, [])) for arm, b in rec.bases.items()}
    png = _png(setup_figure(settings, placements, rec.moves))
    levels = settings.tolerance_levels
    rows = []
    for arm, (b, score, tols) in placements.items():
        by = {t.level: t for t in tols}
        rows.append([f"{arm} arm", f"{b[0] * 100:.1f}", f"{b[1] * 100:.1f}", f"{np.degrees(b[2]):.1f}",
                     f"{settings.base_z:.3f}"]
                    + [recommend_.room_cell(by[lv]) if lv in by else "—" for lv in levels] + [f"{score:.1f}"])
    header = ["", "port X [cm]", "port Y [cm]", "Θ [°]", "base height [m]"] + \
        [f"room ({lv:.0%})" for lv in levels] + ["score"]
    words = "".join(f"<li>{html.escape(line)}</li>" for line in [rec.models_line()] + rec.instructions()
                    + rec.room_lines() + list(rec.notes))
    for arm in [a for a in placements if settings.tilt(a) is not None]:  # the mount the scores assume
        tilt = float(np.degrees(np.arccos(np.clip(settings.tilt(arm)[2, 2], -1.0, 1.0))))
        words += f"<li>{arm} arm: on its recorded mount, tilted {tilt:.1f}° from vertical (scored so).</li>"
    return (
        "<section class='setup-sheet'>"
        "<h2>Set-up sheet</h2>"
        + (f"<p class='warn'><b>⚠ {html.escape(notice)}</b></p>" if notice else "")
        + f"<p class='headline'>{html.escape(rec.headline())} {html.escape(SCORE_MEANING)}</p>"
        f"<p class='sheet-head'><b>Operator:</b> {html.escape(title)} · <b>Date:</b> {html.escape(generated)} · "
        f"<b>Settings:</b> <code>{settings.digest()}</code></p>"
        f"<img class='setup' alt='set-up from above' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"
        + table_html(rows, header)
        + (f"<ul class='sheet-words'>{words}</ul>" if words else "")
        + "<p class='sign'>Placed by ______________________ &nbsp; Checked by ______________________ &nbsp; "
          "Signature ______________________</p>"
        "</section>"
    )


def _move_html(moves: dict | None, settings: Settings) -> str:
    """'Your set-up and the recommendation': the top-down figure, each arm's move in words, and
    on the recorded motion the time near a joint limit and unreachable at both placements."""
    if not moves:
        return ""

    rows = []
    for arm, m in moves.items():
        here, there = (m["replay"][name] for name in move.REPLAY_NAMES)
        rows.append([f"{arm} arm", f"{here['near_limit_share']:.1%} / {there['near_limit_share']:.1%}",
                     f"{here['unreachable_share']:.1%} / {there['unreachable_share']:.1%}"])
    items = "".join(f"<li>{html.escape(line)}</li>" for line in move.move_lines(moves))
    png = base64.b64encode(_png(move_figure(settings, moves))).decode()
    return ("<h2>Your set-up and the recommendation</h2><p>The recording says where the arms were; this is how to "
            f"get from there to the recommended placement.</p><img alt='your set-up and the recommendation' "
            f"src='data:image/png;base64,{png}'><ul>{items}</ul>"
            + table_html(rows, ["arm", "near a joint limit (recorded / recommended)",
                                "unreachable (recorded / recommended)"]))


def _warnings_box(warnings: list[str]) -> str:
    if not warnings:
        return ""
    items = "".join(f"<li>{html.escape(w)}</li>" for w in warnings)
    return (f"<div class='warnings'><h2>Warnings: read these before the placement</h2><ul>{items}</ul></div>")


def _frames_html(provenance: dict | None) -> str:
    rows = [
        [split, f["source"], f["frame"], f["note"]]
        for split, fs in ((provenance or {}).get("frames") or {}).items()
        for f in fs
    ]
    if not rows:
        return "<p class='note'>Not recorded.</p>"
    return table_html(rows, ["recording", "file", "frame", "how the poses were put into the world frame"], cls="text")


def report_html(settings: Settings, results: dict[str, ArmResult], pngs: dict[str, bytes], title: str,
                provenance: dict | None = None, replays: dict | None = None,
                replay_pngs: dict[str, bytes] | None = None, pair=None, pair_png: bytes | None = None) -> str:
    rec = recommendation(settings, results, provenance, pair)
    t1 = [[f"{arm} arm", name, f"{v['rmse']:.2f}", f"{v['sd']:.2f}"]
          for arm, r in results.items() for name, v in r.regressors.items()]
    t2 = []
    for arm, r in results.items():
        o = r.optimum  # the answer alone has no surrogate optimum
        t2.append([f"{arm} arm", f"{o.predicted:.1f}" if o else "—", f"{o.exact:.1f}" if o else "—",
                   f"{r.refined.exact:.1f}",
                   f"{r.grid_exact_best.exact:.1f}",
                   f"{r.random['optimum_exact']:.1f}" if r.random else "—",
                   f"{r.random['mean']:.1f} ± {r.random['sd']:.1f}" if r.random else "—",
                   f"{r.random['improvement_pct']:+.1f} %" if r.random else "—"])
    figures = "".join(
        f"<img alt='{arm} contour' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"
        for arm, png in pngs.items()
    )
    try:
        ver = version("baseplace")
    except PackageNotFoundError:
        ver = "dev"
    generated = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    return Template((STATIC / "report_template.html").read_text()).substitute(
        title=html.escape(title),
        sheet=_sheet_html(settings, rec, title, generated, (provenance or {}).get("notice", "")),
        warnings=_warnings_box(all_warnings(results, provenance, pair)),
        frames=_frames_html(provenance),
        css=(STATIC / "report.css").read_text(),
        generated=generated,
        version=ver,
        pair=(_move_html(provenance.get("move"), settings) if provenance else "")
        + (_pair_html(pair, pair_png) if pair is not None else ""),
        placements="".join(_placement(r, rec) for r in results.values()),
        table1=table_html(t1, ["arm", "model", "RMSE", "SD of residuals"]) if t1 else (
            "<p class='note'>The surrogates were not run (answer only): the placement is the exact answer, an "
            "exact grid refined exactly.</p>"),
        table2=table_html(t2, ["arm", "surrogate prediction", "exact at surrogate optimum", "refined exact",
                           "best exact on grid", "test score at optimum", "random placement (mean ± SD)",
                           "improvement"]),
        figures=figures,
        replay=_replay_html(replays, replay_pngs or {}),
        settings=html.escape(json.dumps(settings.to_dict(), indent=1)),
    )


def write_outputs(out_dir, settings: Settings, results: dict[str, ArmResult], title: str = "",
                  provenance: dict | None = None, replays: dict | None = None, pair=None) -> dict:
    """Write contour_<arm>.png, report.html and result.json into out_dir; returns the paths.

    Each file is written atomically, and result.json last: a result.json on disk always
    comes with the figures and the report of the same run.
    """
    out = Path(out_dir)
    data = json.dumps(result_dict(settings, results, provenance, replays, pair), indent=1, default=json_default)
    rec = recommendation(settings, results, provenance, pair)
    pngs = {arm: contour_png(r, rec) for arm, r in results.items()}
    replay_pngs = {arm: _png(replay_figure(arm, both)) for arm, both in (replays or {}).items()}
    pair_png = _png(placement_figure(settings, pair)) if pair is not None else None
    page = report_html(settings, results, pngs, title or str(out), provenance, replays, replay_pngs, pair, pair_png)
    paths = {f"contour_{arm}": write_atomic(out / f"contour_{arm}.png", png) for arm, png in pngs.items()}
    if pair_png is not None:
        paths["placement"] = write_atomic(out / "placement.png", pair_png)
    paths["report"] = write_atomic(out / "report.html", page)
    paths["result"] = write_atomic(out / "result.json", data)
    return paths

