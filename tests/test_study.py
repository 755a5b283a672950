"""Studies on Dask: a local cluster of 2 worker processes runs the sample operators and gives
the serial optimisation's optima; re-runs skip finished jobs; a broken recording fails alone;
a worker killed mid-study does not stop it (app.study)."""

import json
import os
import signal

import numpy as np
import pandas as pd
import pytest

from app import cli, pipeline, study, study_manifest, study_report
from app.dashboard.viser_adapter import node, scene_nodes
from app.resources import SAMPLE_LOGS
from app.settings import Settings

# No cart error: the robust pair and bases cost seconds per job, and tests/test_robust.py and
# test_recommendation.py test them.
QUICK = dict(samples=300, grid=10, mlp_epochs=3, svr_max_train=200, n_random=50, contour_resolution=10,
             robust_radius=0.0, robust_theta_deg=0.0)


def _manifest(tmp_path, operators, arms=("left", "right"), alphas=(0.3, 0.7), settings=QUICK, team=None):
    lines = ['name = "test"', f"arms = {json.dumps(list(arms))}", f"alphas = {json.dumps(list(alphas))}",
             *([f"team = {json.dumps(team)}"] if team is not None else []),
             "[settings]"] + [f"{k} = {json.dumps(v)}" for k, v in settings.items()]
    for name, train, test in operators:
        lines += ["[[operators]]", f'name = "{name}"', f"train = {json.dumps([str(train)])}"]
        if test:
            lines.append(f"test = {json.dumps([str(test)])}")
    path = tmp_path / "study.toml"
    path.write_text("\n".join(lines) + "\n")
    return study_manifest.Manifest.load(path)


def _samples(names="abcd"):
    return [(f"operator_{n}", SAMPLE_LOGS / f"operator_{n}" / "train", SAMPLE_LOGS / f"operator_{n}" / "test")
            for n in names]


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    """Two sample operators × 2 α × 2 arms on a LocalCluster of 2 workers, plus an operator
    whose recording is broken."""
    tmp = tmp_path_factory.mktemp("study")
    broken = tmp / "broken.csv"
    broken.write_text("t,arm,x,y,z,qx,qy,qz,qw\n0,left,0,0,0,0,0,0,1\n0.1,left,0,0,zero,0,0,0,1\n")
    manifest = _manifest(tmp, _samples("ab") + [("broken", broken, None)])
    answered = []

    def dashboard(link):  # the Dask dashboard link printed at the start answers
        import urllib.request

        with urllib.request.urlopen(link, timeout=30) as r:
            answered.append((link, r.status))

    run = study.run_study(manifest, tmp / "out", workers=2, on_start=dashboard)
    assert answered and answered[0][1] == 200, answered
    return manifest, run, tmp / "out"


@pytest.mark.cluster
def test_the_cluster_gives_the_serial_optima_and_a_broken_recording_fails_alone(cohort):
    manifest, run, out = cohort
    table = pd.read_parquet(out / "study.parquet")
    good = table[table["operator"] != "broken"]
    assert len(good) == 8 and (good["status"] == "done").all()
    assert run.ran == 8 and run.failed == 4 and run.skipped == 0
    bad = table[table["operator"] == "broken"]
    assert len(bad) == 4 and (bad["status"] == "failed").all()
    assert bad["error"].str.contains("line 3: non-numeric value in column 'z'").all()
    # The same optimisation in this process, one after another, from the same patterns.
    for job in study.make_jobs(manifest):
        if job.payload is None:
            continue
        s = Settings.from_dict(job.payload["settings"])
        wp, wpt = job.payload["patterns"][job.unit]
        r = pipeline.optimize({job.unit: (wp, wpt)}, {}, s, workers=1).arms[job.unit]
        row = table[table["key"] == job.key].iloc[0]
        assert row["alpha"] == job.alpha == s.alpha
        for k in ("x", "y", "theta_deg", "exact"):
            assert row[k] == pytest.approx(getattr(r.refined, k), rel=1e-9, abs=1e-12), (job.operator, job.unit, k)
    html = (out / "study.html").read_text()
    assert "How far apart the operators' optima are" in html and "Failed jobs" in html
    assert "data:image/png;base64" in html


@pytest.mark.cluster
def test_a_rerun_skips_every_finished_job(cohort, monkeypatch, capsys):
    manifest, _, out = cohort

    def no_cluster(*a, **k):
        raise AssertionError("nothing is left to run: no cluster may start")

    monkeypatch.setattr(study, "_run", no_cluster)
    monkeypatch.setattr(study, "run_job", no_cluster)
    again = study.run_study(manifest, out, workers=2)
    assert again.ran == 0 and again.skipped == 8
    assert again.failed == 4  # the broken recording is tried again, and fails again
    assert len(pd.read_parquet(out / "study.parquet")) == 12
    # The command line says the same.
    assert cli.main(["study", str(out.parent / "study.toml"), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "ran 0 jobs, skipped 8 finished before, 4 failed" in captured.out
    assert "broken, left, α = 0.3: job failed" in captured.err


@pytest.mark.slow
def test_job_keys_follow_what_the_result_depends_on(tmp_path):
    manifest = _manifest(tmp_path, _samples("a"))
    keys = {(j.operator, j.unit, j.alpha): j.key for j in study.make_jobs(manifest)}
    assert len(set(keys.values())) == len(keys)  # every job its own file
    again = {(j.operator, j.unit, j.alpha): j.key for j in study.make_jobs(manifest)}
    assert again == keys  # … and the same one next time
    other = study_manifest.Manifest(manifest.name, manifest.operators, manifest.units, manifest.alphas,
                           manifest.settings.replace(samples=301))
    changed = {(j.operator, j.unit, j.alpha): j.key for j in study.make_jobs(other)}
    assert all(changed[k] != keys[k] for k in keys)
    # Another arm and instrument is another result: another key (its settings name the model).
    si = study_manifest.Manifest(manifest.name, manifest.operators, manifest.units, manifest.alphas,
                        manifest.settings.replace(arm_models={"left": {"arm": "si", "instrument": "420006"}}))
    on_si = {(j.operator, j.unit, j.alpha): j.key for j in study.make_jobs(si)}
    assert all(on_si[k] != keys[k] for k in keys if k[1] == "left")
    assert all(on_si[k] == keys[k] for k in keys if k[1] == "right")


@pytest.mark.cluster
def test_killing_a_worker_mid_study_still_completes_it(tmp_path):
    manifest = _manifest(tmp_path, _samples("ab"), alphas=(0.5,), settings={**QUICK, "samples": 1500,
                                                                             "mlp_epochs": 20})
    killed = []

    def on_event(kind, job):
        if kind == "done" and not killed:  # that worker has taken its next job by now: kill it
            pid = json.loads((tmp_path / "out" / "jobs" / f"{job.key}.json").read_text())["worker"]["pid"]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    run = study.run_study(manifest, tmp_path / "out", workers=2, on_event=on_event)
    assert killed and run.ran == 4 and run.failed == 0
    table = pd.read_parquet(tmp_path / "out" / "study.parquet")
    assert (table["status"] == "done").all() and len(table) == 4


def test_manifest_errors_name_the_problem(tmp_path):
    for text, msg in (("arms = ['middle']\n[[operators]]\nname='a'\ntrain=['x']", "arms must be some of"),
                      ("alphas = [2]\n[[operators]]\nname='a'\ntrain=['x']", r"alphas must be numbers in \[0, 1\]"),
                      ("[[operators]]\nname='a'", "has no train recordings"),
                      ("[settings]\nalhpa = 1\n[[operators]]\nname='a'\ntrain=['x']", "unknown key"),
                      ("name = 'x'", "no \\[\\[operators\\]\\]"),
                      ("not toml = = 1", "not valid TOML"),
                      ("team = 'best'\n[[operators]]\nname='a'\ntrain=['x']", "team must be true, false or one of"),
                      ("team = true\n[[operators]]\nname='team'\ntrain=['x']", "no operator may be named 'team'")):
        p = tmp_path / "m.toml"
        p.write_text(text)
        with pytest.raises(ValueError, match=msg):
            study_manifest.Manifest.load(p)
    assert cli.main(["study", str(tmp_path / "missing.toml")]) == 2
    assert cli.main(["serve", "--study", str(tmp_path)]) == 2  # not a study folder: said, no server


def test_the_bundled_manifest_names_the_sample_operators():
    m = study_manifest.Manifest.load(SAMPLE_LOGS / "study.toml")
    assert [o.name for o in m.operators] == ["operator_a", "operator_b", "operator_c", "operator_d"]
    assert all(p.is_dir() for o in m.operators for p in o.train + o.test)
    assert m.units == ("left", "right", "pair") and m.alphas == (0.25, 0.75)
    assert np.isclose(m.settings.alpha, Settings().alpha)


@pytest.mark.slow
def test_the_dashboard_opens_a_study_and_draws_every_operators_optimum(tmp_path):
    import socket

    from app.dashboard import server

    manifest = _manifest(tmp_path, _samples("ab"), arms=("pair",), alphas=(0.5,), team=True)
    run = study.run_study(manifest, tmp_path / "out", serial=True)
    assert run.ran == 3 and run.failed == 0  # two pairs, and the team's pair
    results = study_report.load_results(tmp_path / "out")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    d = server.Dashboard(server.study_session(results), port=port, study=results)
    try:
        assert d.live.wait_idle(120)
        assert d.session.names() == ["operator_a", "operator_b"]
        _, _, both = results.optimum("operator_a", 0.5)
        assert d.scene.ghost_frames["left"].visible  # the study's optimum, no optimisation run here
        assert d.scene.ghost_frames["left"].position[:2] == pytest.approx(tuple(both.bases["left"][:2]), abs=1e-9)
        assert "From the study test" in d.controls.g_optimum.content
        d.study.g_all.value = True
        assert d.wait_idle(60)
        nodes = set(scene_nodes(d.server))
        assert {f"/study/{op}: {arm}" for op in ("operator_a", "operator_b", "team") for arm in ("left", "right")} \
            <= nodes
        assert "operator_a" in d.study.g_legend.content and "operator_b" in d.study.g_legend.content
        assert "Team placement (worst)" in d.study.g_legend.content
        _, team_pair = results.team_pair(0.5)
        assert team_pair["feasible"] and set(results.team(0.5)) == {"left", "right"}
        for arm in ("left", "right"):  # the team pair's bases, which keep the clearance for both operators
            frame = node(d.server, f"/study/team: {arm}")
            b = team_pair["bases"][arm]
            assert tuple(frame.position[:2]) == pytest.approx((b["x"], b["y"]), abs=1e-9)
        d.study.g_all.value = False
        assert d.wait_idle(60)
        assert not {n for n in scene_nodes(d.server) if n.startswith("/study/")}
    finally:
        d.stop()


@pytest.mark.slow
def test_a_team_of_operators_on_other_arms_or_instruments_is_a_failed_job_that_says_so():
    from app.arm_model import ArmModel

    manifest = study_manifest.Manifest("m", (), ("left", "right"), (0.5,), Settings(), team="worst")
    pats = {"left": (None, None), "right": (None, None)}
    inputs = {"a": (pats, {}, {}, {}), "b": (pats, {}, {}, {"left": ArmModel.si()})}
    jobs = {j.unit: j for j in study._team_jobs(manifest, inputs)}
    assert jobs["left"].payload is None
    assert ("the operators' arms or instruments differ (left Si PSM + LARGE_NEEDLE_DRIVER 420006 / the default): "
            "one team placement is for one arm model") in jobs["left"].error
    assert "arms or instruments differ" not in (jobs["right"].error or "")  # the right arms are alike


@pytest.mark.slow
def test_a_team_job_gives_the_team_placement_of_the_operators_answers(tmp_path):
    from app import logs, optimize, pattern, team

    manifest = _manifest(tmp_path, _samples("ab"), arms=("left",), alphas=(0.5,), team="mean")
    run = study.run_study(manifest, tmp_path / "out", serial=True)
    assert run.ran == 3 and run.failed == 0
    row = run.table[run.table["operator"] == study_manifest.TEAM].iloc[0]
    assert row["unit"] == "left" and row["team_objective"] == "mean"
    settings = Settings(**QUICK, alpha=0.5, pair=False)
    pats, answers = {}, {}
    for op in ("operator_a", "operator_b"):
        tr = logs.load(SAMPLE_LOGS / op / "train").arm("left")
        pats[op] = pattern.analyze(tr.positions, tr.rotations, settings.workspace, durations=tr.durations())
        answers[op] = optimize.answer_arm("left", pats[op], settings)
    here = team.from_answers("left", answers, pats, settings, "mean")
    assert (row["x"], row["y"], row["theta_deg"]) == pytest.approx(
        (here.base.x, here.base.y, here.base.theta_deg), abs=1e-9)
    assert row["exact"] == pytest.approx(here.value, rel=1e-9)
    html = (tmp_path / "out" / "study.html").read_text()
    assert "mean" in html and "of the own optima" in html
    again = study.run_study(manifest, tmp_path / "out", serial=True)
    assert again.ran == 0 and again.skipped == 3
