"""Writing an optimisation's results: result.json, contour PNGs and report.html."""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from string import Template

import numpy as np

from app import clearance, move, replay
from app import recommendation as recommend_
from app.arm_result import ArmResult
from app.files import json_default, write_atomic
from app.report_figures import (
    REPLAY_NAMES,
    contour_png,
    move_figure,
    placement_figure,
    png_bytes,
    replay_figure,
    setup_figure,
)
from app.resources import STATIC
from app.settings import Settings


def all_warnings(results: dict[str, ArmResult], provenance: dict | None = None, pair=None) -> list[str]:
    """The recordings' warnings, then each arm's, then the pair's: what report.html and
    result.json list first."""
    return (list((provenance or {}).get("warnings", [])) + [w for r in results.values() for w in r.warnings]
            + (pair.warnings() if pair is not None else []))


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
    app.pair_result.PairResult of both arms together, if computed. ``recommendation``: the one placement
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


def _sheet_html(settings: Settings, rec, title: str, generated: str, notice: str = "") -> str:
    """The one-page set-up sheet of the recommendation (app.recommendation.Recommendation): what to
    place where, how precisely, how to get there from the recorded set-up, and a line to sign.
    With print CSS it is all that prints, on one A4 page."""
    placements = {arm: (b.to_array(), rec.scores[arm], rec.tolerance.get(arm, [])) for arm, b in rec.bases.items()}
    png = png_bytes(setup_figure(settings, placements, rec.moves))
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
    png = base64.b64encode(png_bytes(move_figure(settings, moves))).decode()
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
    replay_pngs = {arm: png_bytes(replay_figure(arm, both)) for arm, both in (replays or {}).items()}
    pair_png = png_bytes(placement_figure(settings, pair)) if pair is not None else None
    page = report_html(settings, results, pngs, title or str(out), provenance, replays, replay_pngs, pair, pair_png)
    paths = {f"contour_{arm}": write_atomic(out / f"contour_{arm}.png", png) for arm, png in pngs.items()}
    if pair_png is not None:
        paths["placement"] = write_atomic(out / "placement.png", pair_png)
    paths["report"] = write_atomic(out / "report.html", page)
    paths["result"] = write_atomic(out / "result.json", data)
    return paths
