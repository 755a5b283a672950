"""The background worker and the dashboard state, without a browser."""

import threading
import time

import numpy as np
import pytest
from conftest import TINY_BUDGET

from app import maps
from app.dashboard import cache, export, recordings, state, views
from app.dashboard.worker import Worker
from app.errors import Cancelled
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer


class Recorder:
    def __init__(self):
        self.results, self.errors, self.cancelled, self.progress = [], [], [], []
        self.lock = threading.Lock()

    def result(self, gen, req, res):
        with self.lock:
            self.results.append((gen, req, res))

    def error(self, gen, req, exc):
        with self.lock:
            self.errors.append((gen, req, exc))


def _slow_square(request, cancel, progress):
    for k in range(20):  # "chunks"
        if cancel():
            raise Cancelled("superseded")
        progress("squaring", k / 20)
        time.sleep(0.005)
    if request == "boom":
        raise ValueError("bad request boom")
    return request * request


def test_newest_request_supersedes_and_no_backlog():
    rec = Recorder()
    calls = []

    def compute(req, cancel, progress):
        calls.append(req)
        return _slow_square(req, cancel, progress)

    w = Worker("t", compute, rec.result, rec.error)
    try:
        for i in range(50):  # a slider dragged continuously
            w.submit(i)
            time.sleep(0.001)
        assert w.wait_idle(10)
        assert rec.results[-1][1:] == (49, 49 * 49)
        gens = [g for g, _, _ in rec.results]
        assert gens == sorted(gens)  # never an older result after a newer one
        assert len(calls) < 25  # most intermediate values were skipped, not queued
        assert not rec.errors
    finally:
        w.stop()


def test_stale_result_is_not_published():
    rec = Recorder()
    release = threading.Event()

    def compute(req, cancel, progress):
        if req == "first":
            release.wait(5)  # ignores cancel: finishes after a newer request arrived
        return req

    w = Worker("t", compute, rec.result, rec.error)
    try:
        w.submit("first")
        time.sleep(0.05)
        w.submit("second")
        release.set()
        assert w.wait_idle(5)
        assert [r[1] for r in rec.results] == ["second"]
    finally:
        w.stop()


def test_cancel_stops_running_work():
    rec = Recorder()
    cancelled = []
    w = Worker("t", lambda r, c, p: _slow_square(r, c, p) if r != "long" else _long(c), rec.result, rec.error,
               on_cancelled=lambda g, r: cancelled.append(r))
    try:
        w.submit("long")
        time.sleep(0.05)
        w.cancel()
        assert w.wait_idle(5)
        assert cancelled == ["long"] and not rec.results
        w.submit(3)  # the worker still works afterwards
        assert w.wait_idle(5)
        assert rec.results[-1][2] == 9
    finally:
        w.stop()


def _long(cancel):
    for _ in range(1000):
        if cancel():
            raise Cancelled("cancelled")
        time.sleep(0.01)
    return "finished"


def test_errors_are_reported_and_the_worker_survives():
    rec = Recorder()
    w = Worker("t", _slow_square, rec.result, rec.error)
    try:
        w.submit(2)
        assert w.wait_idle(5)
        w.submit("boom")
        assert w.wait_idle(5)
        assert len(rec.errors) == 1 and "boom" in str(rec.errors[0][2])
        w.submit(4)
        assert w.wait_idle(5)
        assert [r[2] for r in rec.results] == [4, 16]
    finally:
        w.stop()


@pytest.fixture(scope="module")
def session():
    return state.Session()


@pytest.mark.slow
def test_session_lists_sample_operators_and_computes_a_view(session):
    assert session.names() == ["operator_a", "operator_b", "operator_c", "operator_d"]
    view = state.default_view(session)
    res = session.compute_view(view, lambda: False, lambda s, f: None)
    assert set(res.arms) == {"left", "right"}
    av = res.arms["left"]
    assert av.contour.shape == (maps.CONTOUR_RESOLUTION, maps.CONTOUR_RESOLUTION)
    assert np.isfinite(av.contour).all() and av.contour.max() > av.contour.min()
    assert av.parts.reachable.mean() > 0.9  # the default base is the middle of the range
    # the α slider changes the map
    res2 = session.compute_view(views.View(**{**view.__dict__, "alpha": 0.0}), lambda: False, lambda s, f: None)
    assert not np.allclose(res2.arms["left"].contour, av.contour)


def test_bad_workspace_gives_a_clear_error(session):
    view = state.default_view(session)
    bad = views.View(**{**view.__dict__, "voxel": 0.005, "workspace_size": (0.4, 0.4, 0.4)})
    with pytest.raises(ValueError, match="maximum is 100000"):
        session.compute_view(bad, lambda: False, lambda s, f: None)


def test_upload_accepts_good_and_rejects_bad_files(session):
    good = (SAMPLE_LOGS / "operator_a" / "test" / "peg_board_layout3.csv.gz").read_bytes()
    name, dropped = session.add_upload("peg.csv.gz", good)
    assert not dropped
    assert name in session.names() and session.available_arms(name) == ("left", "right")
    from app.logs import LogFormatError

    with pytest.raises(LogFormatError, match="bad.csv"):
        session.add_upload("bad.csv", b"t,arm,x,y,z,qx,qy,qz,qw\n0,left,1,2,oops,0,0,0,1\n")
    with pytest.raises(LogFormatError, match="upload limit"):
        session.add_upload("huge.csv", b"0" * (recordings.MAX_UPLOAD_BYTES + 1))


def test_each_test_recording_is_in_its_own_training_recordings_frame(tmp_path):
    """Recordings without a frame mark are centred on the origin by their own data centre; a
    test recording must take its own training recording's transform, not the first one's."""
    from app import logs

    paths = {}
    for name, shift in (("a", (0.0, 0.0, 0.0)), ("b", (0.4, -0.3, 0.2))):
        for split, src in (("train", "peg_board_layout0.csv.gz"), ("test", "peg_board_layout3.csv.gz")):
            rec = logs.load(SAMPLE_LOGS / "operator_a" / split / src)
            for traj in rec.arms.values():
                traj.positions = traj.positions + np.asarray(shift)
            paths[name, split] = logs.write_baseplace_csv(tmp_path / f"{name}_{split}.csv", rec.arms)
    session = state.Session([paths["a", "train"], paths["b", "train"]], [paths["a", "test"], paths["b", "test"]])
    for name in ("a_train.csv", "b_train.csv"):
        train, test = session.recording(name)
        np.testing.assert_allclose(test.transform, train.transform, atol=1e-12)
        # same operator, same place: the test poses sit where the training poses are
        dist = np.linalg.norm(test.arm("left").positions.mean(axis=0) - train.arm("left").positions.mean(axis=0))
        assert dist < 0.02, (name, dist)


@pytest.mark.slow
def test_quick_optimisation_and_export(session, tiny_budget):
    import io
    import json
    import zipfile

    view = state.default_view(session, "operator_d")
    view = views.View(**{**view.__dict__, "arms": ("left",)})
    opt = session.compute_optimum((view, tiny_budget), lambda: False, lambda s, f: None)
    assert set(opt.arms) == {"left"} and opt.arms["left"].random is not None
    z = zipfile.ZipFile(io.BytesIO(export.export_zip(opt)))
    assert set(z.namelist()) == {"result.json", "contour_left.png", "report.html"}
    assert json.loads(z.read("result.json"))["settings"]["samples"] == TINY_BUDGET["samples"]


def test_an_alpha_change_never_rescores_and_a_base_change_scores_only_the_base(session, monkeypatch):
    from dataclasses import replace

    from app import scoring

    view = state.default_view(session, "operator_c")
    first = session.compute_view(view, lambda: False, lambda s, f: None)
    calls = []
    for name in ("score_bases", "score_poses"):
        real = getattr(scoring, name)
        monkeypatch.setattr(scoring, name, lambda *a, real=real, name=name, **k: calls.append(name) or real(*a, **k))
    moved = session.compute_view(replace(view, alpha=0.9), lambda: False, lambda s, f: None)
    assert calls == []
    for arm, av in moved.arms.items():  # the same numbers a fresh scoring at α = 0.9 gives
        wp, fresh = av.pattern, first.arms[arm]
        np.testing.assert_allclose(av.contour, fresh.contour_parts[..., 0] + 0.9 * fresh.contour_parts[..., 1])
        assert av.score == pytest.approx(fresh.parts.final(wp.rep_visited, 0.9))
    x, y, t = view.bases["right"]
    poses = []
    real_poses = scoring.score_poses
    monkeypatch.setattr(scoring, "score_poses", lambda base, positions, *a, **k: poses.append(positions) or
                        real_poses(base, positions, *a, **k))
    session.compute_view(replace(view, alpha=0.9, bases={**view.bases, "right": (x, y + 0.01, t)}),
                         lambda: False, lambda s, f: None)
    assert "score_bases" not in calls  # no map is rescored
    # The working pattern is scored at the one new base; every other ik along the recording is the
    # two arms' clearance (app.clearance.arm_q), never the score maps.
    rep = first.arms["right"].pattern.rep_positions
    assert sum(len(p) == len(rep) and np.array_equal(p, rep) for p in poses) == 1


def test_a_workspace_change_clusters_and_scores_only_the_voxels_that_entered_or_left(session, monkeypatch):
    from dataclasses import replace

    from app import pattern, scoring

    view = state.default_view(session, "operator_b")
    first = session.compute_view(view, lambda: False, lambda s, f: None)
    clustered, scored = [], []
    real_cluster, real_score = pattern.cluster_orientations, scoring.score_bases
    monkeypatch.setattr(pattern, "cluster_orientations", lambda *a, **k: clustered.append(1) or real_cluster(*a, **k))
    monkeypatch.setattr(scoring, "score_bases", lambda bases, positions, *a, **k: scored.append(
        (len(bases), len(positions))) or real_score(bases, positions, *a, **k))
    grown = replace(view, workspace_size=(0.22, 0.1, 0.1))
    res = session.compute_view(grown, lambda: False, lambda s, f: None)
    n_new = {arm: len(av.pattern.rep_visited) for arm, av in res.arms.items()}
    # only the visited voxels that entered were clustered (none or few in the column the box grew by)
    assert len(clustered) < 5, clustered
    for arm, av in res.arms.items():
        t = session.placed("operator_b").train.arm(arm)
        fresh = pattern.analyze(t.positions, t.rotations, grown.workspace)
        assert np.array_equal(av.pattern.rep_rotations, fresh.rep_rotations)
        assert len(av.pattern.rep_visited) > len(first.arms[arm].pattern.rep_visited)
    # the maps: the entered poses over the whole map, then the map's top over every pose
    res_full = max(n_new.values())
    whole_maps = [m for m in scored if m[0] >= 100 * 100 and m[1] >= min(n_new.values())]
    assert whole_maps == [] and any(m[0] == 100 * 100 and m[1] < res_full / 2 for m in scored), scored
    for arm, av in res.arms.items():  # and the map's best at any α is the map scored whole's
        settings = grown.settings()
        _, _, bases = maps.xy_bases(settings.ranges[arm], np.radians(av.theta_deg), len(av.contour_x))
        exact = Scorer(av.pattern, settings, arm).parts(bases).reshape(av.contour_parts.shape)
        for alpha in (0.0, 0.5, 1.0):
            S = av.contour_parts[..., 0] + alpha * av.contour_parts[..., 1]
            assert S.max() == pytest.approx((exact[..., 0] + alpha * exact[..., 1]).max(), abs=1e-9)


def test_live_maps_stay_within_a_second_on_huge_patterns():
    assert maps.map_resolution(700) == maps.CONTOUR_RESOLUTION
    r = maps.map_resolution(46_000)  # 5 mm voxels
    assert 20 <= r < 30 and r * r * 46_000 <= maps.MAP_MAX_EVALUATIONS
    assert maps.map_resolution(10**9) == 20


def test_a_view_is_immutable_and_hashable_so_it_can_key_a_cache(session):
    import dataclasses

    view = state.default_view(session, "operator_a")
    twin = views.View(**{**view.__dict__, "bases": dict(view.bases)})  # a plain dict becomes an ArmMap
    assert twin == view and hash(twin) == hash(view) and {view: 1}[twin] == 1
    moved = dataclasses.replace(view, bases={**view.bases, "left": (0.01, 0.02, -20.0)})
    assert moved != view and moved.bases["left"] == (0.01, 0.02, -20.0) and moved.bases["right"] == view.bases["right"]
    with pytest.raises(TypeError):
        view.bases["left"] = (0.0, 0.0, 0.0)


def test_a_users_mistake_is_one_log_line_and_a_bug_a_traceback(caplog):
    """A ValueError our code raises on purpose (the user's input) is logged as one warning line;
    one from inside numpy, and any other exception, with its traceback."""
    import logging

    from app.errors import is_input_error
    from app.settings import Settings

    def compute(request, cancel, progress):
        if request == "user":
            Settings(alpha=-19.0)
        np.zeros(2) + np.zeros(3)  # a bug: numpy's ValueError

    rec = Recorder()
    w = Worker("test", compute, rec.result, rec.error)
    try:
        with caplog.at_level(logging.WARNING, logger="baseplace.worker"):
            for request in ("user", "bug"):
                w.submit(request)
                assert w.wait_idle(10)
    finally:
        w.stop()
    user, bug = (e for _, _, e in rec.errors)
    assert is_input_error(user) and "alpha" in str(user) and not is_input_error(bug)
    lines = [(r.levelno, r.exc_info is not None, r.getMessage()) for r in caplog.records]
    assert lines[0][:2] == (logging.WARNING, False) and "refused: alpha" in lines[0][2]
    assert lines[1][:2] == (logging.ERROR, True)


def test_caches_keep_to_their_byte_budget_and_count_each_array_once(monkeypatch):
    a = np.zeros(1000)
    assert cache.nbytes({"a": a, "view": a[10:20], "again": (a,), "n": 3, "s": "xy"}) == 8000 + 2
    monkeypatch.setattr(cache, "CACHE_BYTES", 100_000)
    held = cache.Cache("patterns", limit=8)  # 35 % of 100 kB
    for k in range(4):
        held.put(k, np.zeros(2000))  # 16 kB each: two fit
    assert list(held.entries) == [2, 3] and held.bytes == 32_000
    held.put("big", np.zeros(10_000))  # over the budget alone: kept, it is what is on screen
    assert list(held.entries) == ["big"] and held.bytes == 80_000


def test_the_session_reports_what_its_caches_hold(session):
    view = state.default_view(session, "operator_b")
    session.compute_view(view, lambda: False, lambda s, f: None)
    held = session.cache_bytes()
    assert set(held) == set(cache.CACHE_SHARES) and held["placed"] > 1_000_000 and held["patterns"] > 10_000
    assert sum(held.values()) <= cache.CACHE_BYTES
