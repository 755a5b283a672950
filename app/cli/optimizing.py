"""optimize and compare: the whole optimisation of one operator, or of several side by side."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace

from tqdm import tqdm

from app import pipeline, report
from app.cli.loading import load_logs, trajectory_of
from app.cli.options import CliError, arms_of, settings_from_args, warn
from app.cli.progress import ProgressBars, wait_for_kernels
from app.cli.tables import answer_lines, compare_lines, print_pair, print_result, team_lines
from app.files import write_atomic


def run_optimization(train_paths, test_paths, arms, settings, args, progress=None, cancel=None, on_answer=None):
    """Patterns from the logs, then app.pipeline.optimize (the answer, passed to on_answer
    (Placement) at once, then the surrogates unless ``args.answer_only``). Returns a :class:`Run`
    of (results, provenance, replays, pair, patterns, trajectories, settings): provenance holds
    the sources, each recording's frame and the recordings' warnings; replays maps each arm to the
    training motion replayed at the middle of its range and at the recommended placement (the
    pair's when both arms were placed together, else the arm's optimum) (app.replay.Replay,
    Replay); pair is the
    app.pair_result.PairResult, or None; patterns maps each arm to its (training, test or None)
    WorkingPattern, trajectories to its training app.logs.Trajectory; settings are those used: the
    given ones, with a recorded set-up's tilted mounts (app.move.with_recorded_tilts)."""
    recs = load_logs(train_paths, args, settings.frame_options(), models=settings.arm_models)
    test_recs = (load_logs(test_paths, args, settings.frame_options(), frame_of=recs[0], models=settings.arm_models)
                 if test_paths else [])
    settings = pipeline.recorded_settings(settings, recs, test_recs)
    for arm in arms:
        trajectory_of(recs, arm)  # an arm no recording has: said with the option that picks another
    patterns, trajs = pipeline.working_patterns(recs, test_recs, arms, settings, progress)
    wait_for_kernels(args)
    placement = pipeline.optimize(patterns, trajs, settings,
                                  progress=progress, cancel=cancel, on_answer=on_answer,
                                  surrogates=not getattr(args, "answer_only", False))
    provenance = pipeline.provenance(recs, test_recs)
    moves = pipeline.recorded_moves(placement, patterns, recs[0], settings) if len(recs) == 1 else None
    if moves is not None:  # the recording says where the arms were: how to get from there
        provenance["move"] = moves
    return Run(placement.arms, provenance, pipeline.replays(placement, trajs, settings), placement.pair, patterns,
                trajs, settings)


@dataclass
class Run:
    """What :func:`run_optimization` gives."""

    results: dict
    provenance: dict
    replays: dict
    pair: object
    patterns: dict
    trajectories: dict
    settings: object


def cmd_optimize(args) -> None:
    settings = settings_from_args(args)
    bar = ProgressBars()
    try:
        run = run_optimization(
            args.logs, args.test, arms_of(args), settings, args, progress=bar,
            on_answer=lambda placement: [tqdm.write(line, file=sys.stdout)
                                         for line in answer_lines(placement, settings)])
    finally:
        bar.close()
    results, provenance, replays, both, settings = run.results, run.provenance, run.replays, run.pair, run.settings
    for arm, r in results.items():
        print_result(arm, r)
        for w in r.warnings:
            warn(args, w)
    if both is not None:
        print_pair(both)
        for w in both.warnings():
            warn(args, w)
    rec = report.recommendation(settings, results, provenance, both)
    print(f"RECOMMENDATION: {rec.headline()}")
    for line in [rec.models_line()] + [rec.arm_line(arm) for arm in rec.bases] + rec.room_lines() + list(rec.notes):
        print(f"  {line}")
    if rec.moves:
        print("  from your recorded set-up:")
        for line in rec.instructions():
            print(f"    {line}")
    paths = report.write_outputs(args.out, settings, results, title=", ".join(map(str, args.logs)),
                                 provenance=provenance, replays=replays, pair=both)
    print(f"wrote {', '.join(str(p) for p in paths.values())}")


def cmd_compare(args) -> None:
    settings = settings_from_args(args)
    rows, pairs, team_inputs = {}, {}, {}
    bar = ProgressBars()
    try:
        for d in args.operators:
            train, test = d / "train", d / "test"
            if not train.is_dir():
                raise CliError(f"{d}: expected a train/ folder (and test/) inside")
            run = run_optimization(
                [train],
                [test] if test.is_dir() else [],
                arms_of(args),
                settings,
                args,
                progress=lambda p, name=d.name: bar(replace(p, task=f"{name} {p.task}")),
            )
            results, both = run.results, run.pair
            rows[d.name] = {arm: r.to_dict() for arm, r in results.items()}
            team_inputs[d.name] = (results, run.patterns, run.trajectories, run.settings)
            if both is not None:
                pairs[d.name] = both.to_dict()
            for r in results.values():
                for w in r.warnings:
                    warn(args, f"{d.name}: {w}")
    finally:
        bar.close()
    lines = compare_lines(rows, pairs)
    team, team_pair = _team(team_inputs, args.team) if args.team else ({}, None)
    lines += team_lines(team, team_pair, args.team)
    for w in team_pair.pair.warnings() if team_pair is not None else ():
        warn(args, f"team pair: {w}")
    team_json = {arm: t.to_dict() for arm, t in team.items()}
    if team_pair is not None:
        team_json["pair"] = team_pair.to_dict()
    table = "\n".join(lines)
    print(table)
    write_atomic(args.out / "compare.txt", table + "\n")
    write_atomic(args.out / "compare.json", json.dumps({"settings": settings.to_dict(), "operators": rows,
                                                        **({"pairs": pairs} if pairs else {}),
                                                        **({"team": team_json} if team else {})}, indent=1))
    print(f"wrote {args.out / 'compare.txt'}, {args.out / 'compare.json'}")


def _team(inputs: dict, objective: str) -> tuple[dict, object]:
    """compare --team: app.pipeline.team over the operators of ``inputs`` (name → (ArmResult by
    arm, patterns by arm, trajectories by arm, the settings used)), refused (app.pipeline.team_setup)
    where their mounts or arm models differ."""
    try:
        settings = pipeline.team_setup({op: s for op, (_, _, _, s) in inputs.items()})
    except ValueError as exc:
        raise CliError(f"--team: {exc}") from None
    patterns = {op: {arm: p[0] for arm, p in pats.items()} for op, (_, pats, _, _) in inputs.items()}
    return pipeline.team({op: results for op, (results, _, _, _) in inputs.items()}, patterns,
                         {op: trajs for op, (_, _, trajs, _) in inputs.items()}, settings, objective, settings.pair)
