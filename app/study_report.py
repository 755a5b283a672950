"""A study's outputs: study.parquet (one row per job), study.html (tables, every operator's optimum
in the base plane, the distances between optima), and the results read back (baseplace serve --study)."""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.arm_result import ArmResult
from app.base_pose import body_direction
from app.files import read_json, write_atomic
from app.pair_result import PairResult
from app.report import table_html
from app.resources import STATIC
from app.settings import Settings
from app.study_manifest import TEAM, Job, Manifest, baseplace_version


def rows(jobs: list[Job], out: Path) -> list[dict]:
    """One row per job, from its file (jobs not run yet are left out)."""
    out_rows = []
    for j in jobs:
        path = out / "jobs" / f"{j.key}.json"
        if not path.exists():
            continue
        r = read_json(path, "job")
        row = {"operator": j.operator, "unit": j.unit, "alpha": j.alpha, "status": r["status"],
               "error": r.get("error", ""), "key": j.key, "seconds": r.get("seconds", float("nan"))}
        if r["status"] == "done" and "team" in r and j.unit == "pair":
            p = r["team"]["pair"]
            for arm in ("left", "right"):
                b = p["bases"][arm]
                row.update({f"{arm}_x": b["x"], f"{arm}_y": b["y"], f"{arm}_theta_deg": b["theta_deg"],
                            f"{arm}_exact": b["exact"]})
            values = np.array([p["bases"][arm]["exact"] for arm in ("left", "right")])
            row.update(exact=float(values.min() if p["objective"] == "worst" else values.mean()),
                       team_objective=p["objective"], feasible=p["feasible"], separation_m=p["port_separation_m"],
                       clearance_m=p["clearance"]["min_clearance_m"], score_lost_pct=p["score_lost_pct"],
                       worst_loss_pct=max(o["loss_pct"] for ops in p["operators"].values() for o in ops.values()),
                       warnings="\n".join(p.get("warnings", [])))
        elif r["status"] == "done" and "team" in r:
            t = r["team"]
            row.update(x=t["base"]["x"], y=t["base"]["y"], theta_deg=t["base"]["theta_deg"], exact=t["value"],
                       team_objective=t["objective"],
                       worst_loss_pct=max(o["loss_pct"] for o in t["operators"].values()), warnings="")
        elif r["status"] == "done":
            warnings = [w for a in r["arms"].values() for w in a.get("warnings", [])]
            if j.unit == "pair":
                p = r["pair"]
                warnings += p.get("warnings", [])
                for arm in ("left", "right"):
                    b = p["bases"][arm]
                    row.update({f"{arm}_x": b["x"], f"{arm}_y": b["y"], f"{arm}_theta_deg": b["theta_deg"],
                                f"{arm}_exact": b["exact"]})
                row.update(exact=p["total"], feasible=p["feasible"], separation_m=p["port_separation_m"],
                           clearance_m=p["clearance"]["min_clearance_m"], score_lost_pct=p["score_lost_pct"])
            else:
                a = r["arms"][j.unit]
                f = a["refined"]
                row.update(x=f["x"], y=f["y"], theta_deg=f["theta_deg"], exact=f["exact"],
                           reachability=a["reachability"], best_model=a["best_model"])
                if "random" in a:
                    q = a["random"]
                    row.update(test_exact=q["optimum_exact"], random_mean=q["mean"], random_sd=q["sd"],
                               improvement_pct=q["improvement_pct"], test_reachability=q["reachability"])
            row["warnings"] = "\n".join(warnings)
        out_rows.append(row)
    return out_rows


def write_outputs(manifest: Manifest, jobs: list[Job], out: Path) -> dict:
    """study.parquet and study.html from the job files; returns {"table", "paths"}."""
    import io

    import pandas as pd

    table = pd.DataFrame(rows(jobs, out))
    buf = io.BytesIO()
    table.to_parquet(buf, index=False)
    paths = {"parquet": write_atomic(out / "study.parquet", buf.getvalue())}
    paths["html"] = write_atomic(out / "study.html", study_html(manifest, table))
    return {"table": table, "paths": paths}


OPERATOR_COLOURS = ("#336bbf", "#d9822b", "#3a9a5b", "#8b5bb8", "#c23b3b", "#2a9d9d", "#a6761d", "#666666")


def optima_figure(table, settings: Settings | None = None):
    """Every operator's optimum in the base plane: one panel per arm, a colour per operator,
    a marker per α; the study's base ranges dashed."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    done = table[table["status"] == "done"] if len(table) else table
    fig = Figure(figsize=(9.0, 4.2), dpi=100)
    axes = fig.subplots(1, 2)
    markers = "os^Dv<>p"
    alphas = sorted(done["alpha"].unique()) if len(done) else []
    operators = list(dict.fromkeys(table["operator"])) if len(table) else []
    s = settings or Settings()
    for ax, arm in zip(axes, ("left", "right")):
        r = s.ranges[arm]
        ax.add_patch(Rectangle((r.x[0], r.y[0]), r.x[1] - r.x[0], r.y[1] - r.y[0], fill=False, ls="--", color="#999"))
        for k, op in enumerate(operators):
            for m, a in enumerate(alphas):
                sel = done[(done["operator"] == op) & (done["alpha"] == a)]
                for _, row in sel.iterrows():
                    x, y, t = ((row.get("x"), row.get("y"), row.get("theta_deg")) if row["unit"] == arm else
                               (row.get(f"{arm}_x"), row.get(f"{arm}_y"), row.get(f"{arm}_theta_deg")))
                    if x is None or not np.isfinite(x):
                        continue
                    c = OPERATOR_COLOURS[k % len(OPERATOR_COLOURS)]
                    ax.plot(x, y, markers[m % len(markers)], color=c, markersize=8, markeredgecolor="black",
                            label=f"{op}, α = {a:g}")
                    tip = np.array([x, y]) + 0.012 * body_direction(np.radians(t))
                    ax.annotate("", xy=tuple(tip), xytext=(x, y), arrowprops=dict(arrowstyle="->", color=c, lw=1))
        ax.set_title(f"{arm} arm: optimum port and body direction", fontsize=9)
        ax.set_xlabel("X [m]", fontsize=8)
        ax.set_ylabel("Y [m]", fontsize=8)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    handles, labels = axes[0].get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    if uniq:
        fig.legend(uniq.values(), uniq.keys(), fontsize=7, loc="lower center", ncol=min(4, len(uniq)))
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return fig


def distances(table) -> list[list[str]]:
    """Per arm and α, the distance between every two operators' optima: ΔXY [cm] and ΔΘ [°]."""
    out = []
    done = table[table["status"] == "done"] if len(table) else table
    for arm in ("left", "right"):
        for a in sorted(done["alpha"].unique()) if len(done) else []:
            pts = {}
            for _, row in done[done["alpha"] == a].iterrows():
                if row["unit"] == arm:
                    pts[row["operator"]] = (row["x"], row["y"], row["theta_deg"])
                elif row["unit"] == "pair":
                    pts[f"{row['operator']} (pair)"] = (row[f"{arm}_x"], row[f"{arm}_y"], row[f"{arm}_theta_deg"])
            names = sorted(pts)
            for i, p in enumerate(names):
                for q in names[i + 1:]:
                    (x1, y1, t1), (x2, y2, t2) = pts[p], pts[q]
                    out.append([arm, f"{a:g}", p, q, f"{np.hypot(x1 - x2, y1 - y2) * 100:.1f}",
                                f"{abs((t1 - t2 + 180) % 360 - 180):.1f}"])
    return out


def study_html(manifest: Manifest, table) -> str:
    import base64
    import io


    parts = [f"<h1>Study: {html.escape(manifest.name)}</h1>",
             (f"<p class='note'>{len(manifest.operators)} operators × {len(manifest.units)} arm(s) × "
              f"{len(manifest.alphas)} α = {len(table)} jobs recorded; generated by baseplace "
              f"{baseplace_version()}.</p>")]
    failed = table[table["status"] == "failed"] if len(table) else table
    if len(failed):
        parts.append("<div class='warnings'><h2>Failed jobs</h2><ul>" + "".join(
            f"<li>{html.escape(r['operator'])}, {r['unit']}, α = {r['alpha']:g}: {html.escape(r['error'])}</li>"
            for _, r in failed.iterrows()) + "</ul></div>")
    fig = optima_figure(table, manifest.settings)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    parts.append("<h2>Every operator's optimum</h2><img class='wide' alt='optima' src='data:image/png;base64,"
                 f"{base64.b64encode(buf.getvalue()).decode()}'>")
    for op in dict.fromkeys(table["operator"]) if len(table) else []:
        sub = table[(table["operator"] == op) & (table["status"] == "done")]
        rows_ = []
        for _, r in sub.sort_values(["alpha", "unit"]).iterrows():
            if r["unit"] == "pair":
                where = (f"L {r['left_x'] * 100:.1f}, {r['left_y'] * 100:.1f}, {r['left_theta_deg']:.1f}; "
                         f"R {r['right_x'] * 100:.1f}, {r['right_y'] * 100:.1f}, {r['right_theta_deg']:.1f}")
                extra = (f"separation {r['separation_m'] * 100:.1f} cm, clearance {r['clearance_m'] * 100:.2f} cm, "
                         f"given up {r['score_lost_pct']:.2f} %" + ("" if r["feasible"] else ", NO FEASIBLE PAIR"))
            else:
                where = f"{r['x'] * 100:.1f}, {r['y'] * 100:.1f}, {r['theta_deg']:.1f}"
                extra = (f"test {r['test_exact']:.1f} vs random {r['random_mean']:.1f} ({r['improvement_pct']:+.1f} %)"
                         if "test_exact" in r and np.isfinite(r.get("test_exact", np.nan)) else "")
            exact = f"{r['exact']:.1f}"
            if op == TEAM:  # the objective: a share of each operator's own optimum
                exact = f"{r['team_objective']} {100 * r['exact']:.1f} % of the own optima"
                extra = f"the largest loss {r['worst_loss_pct']:.2f} %" + (f"; {extra}" if r["unit"] == "pair" else "")
            rows_.append([r["unit"], f"{r['alpha']:g}", where, exact, extra,
                          f"{r['seconds']:.1f}", "⚠" if r.get("warnings") else ""])
        parts.append(f"<h2>{html.escape(op)}</h2>" + table_html(rows_, ["arm", "α", "X, Y [cm], Θ [°]", "exact score",
                                                                      "", "seconds", "warnings"]))
    dist = distances(table)
    if dist:
        parts.append("<h2>How far apart the operators' optima are</h2><p class='note'>The paper's point: "
                     "placements are operator-specific.</p>"
                     + table_html(dist, ["arm", "α", "operator", "operator", "ΔXY [cm]", "ΔΘ [°]"]))

    css = (STATIC / "report.css").read_text()
    return (
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>baseplace study: "
        f"{html.escape(manifest.name)}</title><style>{css}</style></head><body>" + "".join(parts) + "</body></html>"
    )


@dataclass
class StudyResults:
    """A study folder read back: its manifest and each finished job's record, keyed by
    (operator, unit, α)."""

    manifest: Manifest
    records: dict

    def alphas(self) -> list[float]:
        return sorted({a for (_, _, a) in self.records})

    def team(self, alpha: float) -> dict:
        """arm → (its Settings, the team's placement of the arm at α: app.team.TeamResult.to_dict()),
        from the arm's team job or the team pair job; empty without a team job."""
        out = {}
        for (op, unit, a), r in sorted(self.records.items(), key=lambda kv: kv[0][1] == "pair"):
            if op == TEAM and a == alpha:
                by_arm = {arm: r["team"][arm] for arm in ("left", "right")} if unit == "pair" else {unit: r["team"]}
                for arm, t in by_arm.items():
                    out.setdefault(arm, (Settings.from_dict(r["settings"]), t))
        return out

    def team_pair(self, alpha: float):
        """(its Settings, the team pair at α: app.team.TeamPair.to_dict()), or None without a team pair job."""
        r = self.records.get((TEAM, "pair", alpha))
        return None if r is None else (Settings.from_dict(r["settings"]), r["team"]["pair"])

    def optimum(self, operator: str, alpha: float):
        """(settings, {arm: ArmResult}, PairResult or None) of an operator at α: the pair job's
        arms and pair if there is one, else the single-arm jobs; None if nothing finished."""

        pair = self.records.get((operator, "pair", alpha))
        if pair is not None:
            arms = {arm: ArmResult.from_dict(arm, a, alpha) for arm, a in pair["arms"].items()}
            return Settings.from_dict(pair["settings"]), arms, PairResult.from_dict(pair["pair"])
        single = {unit: r for (op, unit, a), r in self.records.items() if op == operator and a == alpha}
        if not single:
            return None
        arms = {arm: ArmResult.from_dict(arm, r["arms"][arm], alpha) for arm, r in sorted(single.items())}
        return Settings.from_dict(next(iter(single.values()))["settings"]).replace(pair=False), arms, None


def load_results(out_dir) -> StudyResults:
    """Read a study folder written by run_study (manifest.json, jobs/*.json)."""
    out = Path(out_dir)
    if not (out / "manifest.json").is_file():
        raise ValueError(f"{out}: not a study folder (no manifest.json; run baseplace study first)")
    data = read_json(out / "manifest.json", "study manifest")
    manifest = Manifest.from_dict(data, out, str(out / "manifest.json"))
    records = {}
    for path in sorted((out / "jobs").glob("*.json")):
        r = read_json(path, "job")
        if r.get("status") == "done":
            records[(r["operator"], r["unit"], float(r["alpha"]))] = r
    return StudyResults(manifest, records)
