"""The report's figures (matplotlib, PNG): the score contours, the replay, the two arms' placement from
above, the move from the recorded set-up and the set-up sheet's plan."""

from __future__ import annotations

import io

import numpy as np

from app import clearance
from app import recommendation as recommend_
from app.arm_result import ArmResult
from app.base_pose import BasePose, body_direction
from app.settings import Settings

REPLAY_NAMES = ("range centre", "optimum")  # the replay figure's two placements, in order


def contour_png(result: ArmResult, rec=None) -> bytes:
    """The score map of :func:`contour_figure` as PNG bytes."""
    return png_bytes(contour_figure(result, rec))


def png_bytes(fig) -> bytes:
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


ARM_COLOURS = {"left": "#336bbf", "right": "#d9822b"}


def placement_figure(settings: Settings, pair):
    """Top-down view of the two-arm placement (app.pair_result.PairResult): on the left the whole
    arms (their footprint over the recording, faint, and at its first moment, solid), on the
    right a close-up of the ports with the workspace box, the port regions, the minimum
    separation around each port, the separation and the clearance."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Polygon, Rectangle

    fig = Figure(figsize=(10.0, 4.8), dpi=100)
    wide, close = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.15, 1.0]})
    ws_c, ws_s = settings.workspace.box_center, settings.workspace.box_size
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


def move_figure(settings: Settings, moves: dict):
    """Top-down view of the recorded set-up (grey) and the recommendation (each arm's colour),
    an arrow from each recorded port to its recommended one, the arms' headings, and the
    workspace box: a matplotlib Figure (moves: app.move.setup_moves)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    fig = Figure(figsize=(6.4, 4.8), dpi=100)
    ax = fig.subplots()
    ws_c, ws_s = settings.workspace.box_center, settings.workspace.box_size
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
    ws_c, ws_s = settings.workspace.box_center * 100, settings.workspace.box_size * 100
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
