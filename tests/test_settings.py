"""Settings in five frozen parts (problem, surrogates, frames, two arms, tolerance): each part
validates its own fields, the flat fields read and build as before, and the JSON that today's and
every earlier version wrote loads unchanged."""

import dataclasses
import json

import pytest

from app.arm_model import ArmModel
from app.settings import Frames, Problem, Settings, Surrogates, Tolerances, TwoArms

#: Settings.to_dict() as main at 6d6ad3a (2026-12-20, before the parts) wrote it: non-default
#: values in every part (an Si arm model, a port region, a rotation, the cart error, the levels).
WRITTEN_BEFORE = json.loads(
    '{"ranges": {"left": {"x": [-0.1, 0.06], "y": [-0.05, 0.11], "theta_deg": [-60.0, 0.0]}, "right": '
    '{"x": [-0.1, 0.06], "y": [-0.11, 0.05], "theta_deg": [180.0, 240.0]}}, "base_z": 0.13, "alpha": '
    '0.25, "workspace_center": [0.0, 0.0, 0.0], "workspace_size": [0.2, 0.1, 0.1], "voxel": 0.02, '
    '"min_shaft_distance": 0.045, "samples": 3000, "holdout_fraction": 0.2, "grid": 30, "lasso_alpha": '
    '0.5, "svr_c": 100.0, "svr_epsilon": 0.01, "svr_max_train": 2000, "mlp_hidden": [48, 96, 192], '
    '"mlp_lr": 0.01, "mlp_epochs": 250, "mlp_batch": 256, "n_random": 1000, "contour_resolution": 100, '
    '"seed": 0, "frame": null, "rotate": "x=-90", "transform": null, "tool_point": "dvrk", "pair": true, '
    '"clearance": 0.015, "clearance_inside": false, "port_separation": 0.08, "port_regions": {"left": '
    '[[-0.1, -0.05], [0.06, -0.05], [0.0, 0.11]]}, "tolerance_levels": [0.03], "robust_radius": 0.02, '
    '"robust_theta_deg": 5.0, "weighting": "time", "base_tilt": {}, "arm_models": {"left": {"arm": "Si", '
    '"instrument": "420006", "name": "LARGE_NEEDLE_DRIVER", "generation": "S", "label": "Si PSM + '
    'LARGE_NEEDLE_DRIVER 420006", "source": "catalogue", "rows": [{"alpha": 1.5707963267948966, "A": 0.0,'
    ' "theta": 0.0, "D": 0.0, "offset": 1.5707963267948966, "type": "revolute", "qmin": -2.964, "qmax": '
    '2.964}, {"alpha": -1.5707963267948966, "A": 0.0, "theta": 0.0, "D": 0.0, "offset": '
    '-1.5707963267948966, "type": "revolute", "qmin": -1.265, "qmax": 1.301}, {"alpha": '
    '1.5707963267948966, "A": 0.0, "theta": 0.0, "D": 0.0, "offset": -0.4826, "type": "prismatic", '
    '"qmin": 0.0, "qmax": 0.29}, {"alpha": 0.0, "A": 0.0, "theta": 0.0, "D": 0.467, "offset": 0.0, '
    '"type": "revolute", "qmin": -4.53786, "qmax": 4.53786}, {"alpha": -1.5707963267948966, "A": 0.0, '
    '"theta": 0.0, "D": 0.0, "offset": -1.5707963267948966, "type": "revolute", "qmin": -1.39626, "qmax":'
    ' 1.39626}, {"alpha": -1.5707963267948966, "A": 0.0091, "theta": 0.0, "D": 0.0, "offset": '
    '-1.5707963267948966, "type": "revolute", "qmin": -1.39626, "qmax": 1.39626}], "jaw": [-0.349066, '
    '1.39626], "R_6_tool": [[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]]}}}'
)


def test_json_written_before_the_parts_loads_to_the_same_settings_and_writes_back_the_same():
    s = Settings.from_dict(WRITTEN_BEFORE)
    assert s.to_dict() == WRITTEN_BEFORE
    assert list(s.to_dict()) == list(WRITTEN_BEFORE)  # the same keys in the same order: result.json unchanged
    assert (s.alpha, s.grid, s.clearance, s.rotate, s.robust_radius, s.tolerance_levels, s.weighting) == (
        0.25, 30, 0.015, "x=-90", 0.02, (0.03,), "time")
    assert s.arm_model("left") == ArmModel.si("420006") and s.port_region("left").vertices.shape == (3, 2)


def test_each_field_lives_in_one_frozen_part_and_reads_flat():
    s = Settings(alpha=0.3, samples=3000, port_separation=0.09, frame="world", robust_theta_deg=2.0)
    assert isinstance(s.problem, Problem) and s.problem.alpha == s.alpha == 0.3
    assert isinstance(s.surrogates, Surrogates) and s.surrogates.samples == 3000
    assert isinstance(s.frames, Frames) and s.frames.frame == "world"
    assert isinstance(s.two_arms, TwoArms) and s.two_arms.port_separation == 0.09
    assert isinstance(s.tolerance, Tolerances) and s.tolerance.robust_theta_deg == 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.problem.alpha = 0.9  # type: ignore[misc]
    with pytest.raises(AttributeError):
        s.alhpa  # noqa: B018
    assert Settings(surrogates=Surrogates(grid=12)).grid == 12
    assert Settings.from_dict({"problem": {"alpha": 0.2}, "surrogates": {"grid": 10}}) == Settings(alpha=0.2, grid=10)


@pytest.mark.parametrize("part, bad, match", [
    (Problem, {"alpha": 1.5}, r"alpha must be in \[0, 1\]"),
    (Surrogates, {"grid": 1}, "grid must be an integer ≥ 2"),
    (Frames, {"frame": "world", "rotate": "x=90"}, "give one of frame, rotate, transform"),
    (TwoArms, {"port_separation": 2.0}, r"port_separation must be a number of metres in \[0, 1\]"),
    (Tolerances, {"robust_radius": -1}, "robust_radius must be a number ≥ 0"),
])
def test_each_part_refuses_its_bad_values_alone_and_through_settings(part, bad, match):
    with pytest.raises(ValueError, match=match):
        part(**bad)
    with pytest.raises(ValueError, match=match):
        Settings.from_dict(bad)
