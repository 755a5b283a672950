"""The arms on both cores (app.side_by_side): the serial results, in order, and a failure in one
arm stopping the other."""

import threading

import numpy as np
import pytest

from app import logs, pipeline
from app.errors import Cancelled
from app.resources import SAMPLE_LOGS
from app.settings import Settings
from app.side_by_side import per_arm

SMALL = dict(samples=300, grid=10, n_random=20, contour_resolution=10, robust_radius=0.0, robust_theta_deg=0.0)


def test_each_arm_in_a_thread_of_its_own_in_the_order_given():
    names, together = {}, threading.Barrier(2, timeout=30)  # passed only while both arms run at once

    def fn(arm, stop):
        names[arm] = threading.current_thread().name
        if threading.current_thread() is not threading.main_thread():
            together.wait()
        return arm.upper()

    assert list(per_arm(fn, ["right", "left"]).items()) == [("right", "RIGHT"), ("left", "LEFT")]
    assert names["left"] != names["right"] and all(n.startswith("baseplace-arm") for n in names.values())
    assert per_arm(fn, ["left"], workers=2) == {"left": "LEFT"}
    assert names["left"] == threading.current_thread().name  # one arm: no thread


def test_a_failure_in_one_arm_stops_the_other_and_is_what_is_raised():
    started, stopped = threading.Event(), threading.Event()

    def fn(arm, stop):
        if arm == "left":
            started.wait(30)
            raise ValueError("left arm: no representative poses")
        started.set()
        while not stop():  # as a long stage polls its cancel
            threading.Event().wait(0.005)
        stopped.set()
        raise Cancelled("stopped")

    with pytest.raises(ValueError, match="left arm: no representative poses"):
        per_arm(fn, ["left", "right"])
    assert stopped.is_set()
    with pytest.raises(Cancelled):
        per_arm(lambda arm, stop: (_ for _ in ()).throw(Cancelled("x")) if stop() else arm, ["left", "right"],
                cancel=lambda: True)


@pytest.mark.slow
def test_the_two_arms_side_by_side_give_the_answer_one_after_the_other_gives():
    train = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    s = Settings(**SMALL)
    out = {}
    for workers in (1, 2):
        patterns, trajectories = pipeline.working_patterns([train], [], ("left", "right"), s, workers=workers)
        out[workers] = (patterns, pipeline.optimize(patterns, trajectories, s, surrogates=False, workers=workers))
    (p1, one), (p2, two) = out[1], out[2]
    for arm in ("left", "right"):
        np.testing.assert_allclose(p2[arm][0].rep_rotations, p1[arm][0].rep_rotations, rtol=0, atol=1e-12)
        a, b = one.arms[arm].refined, two.arms[arm].refined
        assert (b.x, b.y, b.theta_deg, b.exact) == pytest.approx((a.x, a.y, a.theta_deg, a.exact), rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(two.pair.bases[arm], one.pair.bases[arm], rtol=0, atol=1e-12)
    assert two.pair.message == one.pair.message
