"""The dashboard's images, made from results alone: the visit colours of the heat map and the
score-map image of an arm (no viser; tested and benchmarked on their own)."""

from __future__ import annotations

import numpy as np


def heat_colours(counts: np.ndarray) -> np.ndarray:
    """Visit counts → RGB (uint8) on a perceptual ramp (log scale: visits are heavy-tailed)."""
    import matplotlib

    c = np.log1p(counts.astype(float))
    t = c / c.max() if c.max() > 0 else c
    return (np.asarray(matplotlib.colormaps["inferno"](0.15 + 0.8 * t))[:, :3] * 255).astype(np.uint8)


def contour_image(av, optimum=None, title: str = "", coupling: dict | None = None, tolerance=()) -> np.ndarray:
    """A score map as an RGB array: exact scores with contour lines, the current base and the optimum.

    tolerance: the optimum's app.tolerance.Tolerance per level, for a map at its Θ and settings:
    each level's contour ((1 − level) · its score, white) and its disk.

    coupling (both arms on screen): ``clearance`` (xs, ys, (r, r) [m]) of this arm's bases
    against the other arm at its current base, hatched where below ``threshold`` [m]; the
    ``other_port`` (x, y) with the minimum ``separation`` [m] as a circle; this arm's port
    ``region`` (k, 2) dashed.

    Drawn with a bare matplotlib Figure (no pyplot, fixed layout, an image rather than filled
    contours): about 0.1 s, so a slider change redraws within the live-update budget.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 3.3), dpi=90)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.16, 0.14, 0.62, 0.76))
    cax = fig.add_axes((0.82, 0.14, 0.04, 0.76))
    extent = (av.contour_x[0], av.contour_x[-1], av.contour_y[0], av.contour_y[-1])
    im = ax.imshow(av.contour, origin="lower", extent=extent, aspect="auto", cmap="viridis", interpolation="bilinear")
    ax.contour(av.contour_x, av.contour_y, av.contour, levels=10, colors="k", linewidths=0.4, alpha=0.5)
    fig.colorbar(im, cax=cax)
    cax.tick_params(labelsize=7)
    if coupling is not None:
        cx, cy, grid = coupling["clearance"]
        if coupling["threshold"] is not None and (grid < coupling["threshold"]).any():
            ax.contourf(cx, cy, (grid < coupling["threshold"]).astype(float), levels=[0.5, 1.5], colors=["#808080"],
                        alpha=0.45, hatches=["///"])
            ax.plot([], [], "s", color="#808080", alpha=0.6, label="collides with the other arm")
        if coupling["separation"] > 0:
            from matplotlib.patches import Circle

            ax.add_patch(
                Circle(coupling["other_port"], coupling["separation"], fill=False, ls=":", color="white", lw=1.2)
            )
        region = np.asarray(coupling["region"])
        ax.plot(*np.vstack([region, region[:1]]).T, "--", color="white", lw=0.9)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    for t, ls in zip(tolerance, ("-", "--", ":", "-.")):
        from matplotlib.patches import Circle

        if np.nanmax(av.contour) > t.threshold:
            ax.contour(av.contour_x, av.contour_y, av.contour, levels=[t.threshold], colors="white", linewidths=0.8,
                       linestyles=ls)
        ax.add_patch(Circle(t.base[:2], t.radius_m, fill=False, ls=ls, color="#ff4d4d", lw=1.1))
        ax.plot([], [], ls=ls, color="white", lw=0.8, label=f"within {t.level:.0%}: ≤ {t.radius_m * 100:.1f} cm")
    ax.plot(av.base[0], av.base[1], "o", color="white", markeredgecolor="black", markersize=7, label="current base")
    if optimum is not None:  # optimum["stale"]: computed with other settings than this map's
        stale = optimum.get("stale", False)
        ax.plot(optimum["x"], optimum["y"], "*", color="none" if stale else "#ff4d4d",
                markeredgecolor="#ff4d4d" if stale else "white", markersize=13,
                label=f"recommended (Θ {optimum['theta_deg']:.0f}°)" + (", other settings" if stale else ""))
    # Drawn in metres, labelled in cm: the units of the placement controls and the results.
    from matplotlib.ticker import FuncFormatter

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v * 100:.0f}"))
    ax.set_xlabel("X [cm]", fontsize=8)
    ax.set_ylabel("Y [cm]", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="upper right")
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
