"""BasePose: the one base type, its JSON and its world transform, against the kinematics' frames."""

import numpy as np
import pytest

from app import kinematics as kin
from app.base_pose import BasePose, ScoredBase, base_transform


def test_round_trips_through_arrays_and_json():
    b = BasePose(-0.012, 0.034, np.radians(-18.5))
    assert BasePose.from_array(b.to_array()) == b
    d = b.to_dict(exact=712.5)
    assert d["theta_deg"] == pytest.approx(-18.5, abs=1e-12) and d["exact"] == 712.5
    back = BasePose.from_dict(d)
    assert (back.x, back.y) == (b.x, b.y) and back.theta == pytest.approx(b.theta, abs=1e-15)


def test_a_scored_base_keeps_its_json_flat_and_only_what_it_knows():
    s = ScoredBase(BasePose(0.01, -0.02, np.radians(40.0)), 701.25, start="exact 32³ grid")
    d = s.to_dict()
    assert set(d) == {"x", "y", "theta_deg", "exact", "start"} and d["theta_deg"] == pytest.approx(40.0)
    back = ScoredBase.from_dict(d)
    assert back.exact == 701.25 and back.start == "exact 32³ grid" and back.predicted is None
    assert back.to_array() == pytest.approx(s.to_array(), abs=1e-15) and (back.x, back.y) == (0.01, -0.02)


def test_the_world_transform_puts_the_rcm_at_the_base_turned_about_z():
    b = BasePose(0.02, -0.05, np.radians(30.0))
    T = b.T_world_base(0.13)
    np.testing.assert_allclose(T[:3, 3], [0.02, -0.05, 0.13], atol=1e-15)  # the RCM (base origin) is the port
    np.testing.assert_allclose(T[:3, 2], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(T[:3, 0], [np.cos(np.radians(30)), np.sin(np.radians(30)), 0], atol=1e-15)
    # A tool pose in the base frame lands in the world where the batched transform puts it.
    q = np.array([[0.3, -0.2, 0.12, 0.4, 0.1, -0.2]])
    T_base_tool = kin.fk(q)[0]
    world = T @ T_base_tool
    batched = base_transform(np.stack([b.to_array(), b.to_array()]), 0.13)
    np.testing.assert_allclose(batched[1] @ T_base_tool, world, rtol=0, atol=1e-12)
