"""ArmModel: the catalogue, the lab's own dVRK files, and one model everywhere (kinematics,
the compiled kernels, the drawn URDF) for every arm and standard-wrist instrument."""

import json
import math

import numpy as np
import pytest

from app import arm_model, dvrk_catalogue, robot, scoring
from app import kinematics as kin
from app.arm_model import ArmModel
from app.dvrk_catalogue import ModelError
from app.resources import ROBOTS

MODELS = arm_model.standard_models()
BACKENDS = ["numpy"] + (["numba"] if scoring.HAVE_NUMBA else [])


def _raw():
    return json.loads((ROBOTS / "dvrk_psm.json").read_text())


def _cisst_fk(model_json_arm: dict, tool: dict, q: np.ndarray) -> np.ndarray:
    """T_base_tool (n, 4, 4) written out from the raw catalogue numbers in the cisst convention:
    revolute θ = theta + offset + q, d = D; prismatic θ = theta, d = D + offset + q; each row
    Rx(alpha) · Tx(A) · Rz(θ) · Tz(d); then the usual tooltip_offset."""
    h = np.pi / 2
    rows = [  # alpha, A, theta, D, offset, prismatic
        (h, 0.0, 0.0, 0.0, h, False),
        (-h, 0.0, 0.0, 0.0, -h, False),
        (h, 0.0, 0.0, 0.0, model_json_arm["insertion_offset"], True),
        (0.0, 0.0, 0.0, tool["roll_d"], 0.0, False),
        (-h, 0.0, 0.0, 0.0, -h, False),
        (-h, tool["wrist_a"], 0.0, 0.0, -h, False),
    ]
    n = len(q)
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for i, (alpha, A, theta, D, offset, prismatic) in enumerate(rows):
        th = np.full(n, theta) if prismatic else theta + offset + q[:, i]
        d = D + offset + q[:, i] if prismatic else np.full(n, D)
        ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(th), np.sin(th)
        Rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1.0]])
        Tx = np.eye(4)
        Tx[0, 3] = A
        Rz = np.zeros((n, 4, 4))
        Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1] = ct, -st, st, ct
        Rz[:, 2, 2] = Rz[:, 3, 3] = 1.0
        Tz = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        Tz[:, 2, 3] = d
        T = T @ (Rx @ Tx) @ Rz @ Tz
    tip = np.eye(4)
    tip[:3, :3] = [[0, -1, 0], [0, 0, 1], [-1, 0, 0]]
    return T @ tip


def _random_q(model: ArmModel, n: int, rng) -> np.ndarray:
    """Configurations inside the model's limits, the wrist beyond the 45 mm safety distance and
    the roll in (−π, π) (where ik reports it)."""
    q = rng.uniform(model.q_min, model.q_max, size=(n, 6))
    q[:, 3] = rng.uniform(-np.pi + 1e-9, np.pi - 1e-9, size=n)
    lo = max(model.q_min[2], kin.DEFAULT_MIN_SHAFT_DISTANCE + model.shaft_offset + 1e-6)
    q[:, 2] = rng.uniform(lo, model.q_max[2], size=n)
    return q


# --------------------------------------------------------------------------- the catalogue


def test_the_catalogue_holds_every_instrument_of_the_dvrk_list():
    arms, tools = dvrk_catalogue.catalogue()
    assert set(arms) == {"classic", "si"}
    assert len(tools) == 49  # index.json's 54 entries, its versions and _GEARED variants merged
    assert sum(t.generation == "Classic" for t in tools) == 27
    standard = [t for t in tools if t.wrist == "standard"]
    assert len(standard) == 45
    assert {t.roll_d for t in standard} == {0.4162, 0.4670}
    assert {t.wrist_a for t in standard} == {0.0091, 0.0093, 0.0100, 0.0107, 0.0112}
    assert {t.model for t in tools if t.wrist == "snake-like"} == {"400117", "420117", "400143"}
    assert [t.model for t in tools if t.wrist == "stapler"] == ["410298"]
    # Every standard tool on the Classic arm, the S/Si ones on the Si: 45 + 20 models.
    assert len(MODELS) == 65
    assert len({m for m in MODELS}) == 65  # hashable and distinct


def test_catalogue_numbers_of_named_instruments():
    lnd = ArmModel.classic()
    assert (lnd.arm, lnd.instrument, lnd.name) == ("Classic", "400006", "LARGE_NEEDLE_DRIVER")
    assert lnd.shaft_offset == pytest.approx(0.4318 - 0.4162, abs=1e-15)
    assert lnd.wrist_length == 0.0091
    assert lnd.jaw == (-0.698132, 1.39626)
    s_lnd = ArmModel.classic("420006")
    assert s_lnd.shaft_offset == pytest.approx(0.4318 - 0.4670, abs=1e-15)  # 5.08 cm longer shaft
    assert s_lnd.jaw == (-0.349066, 1.39626)
    si = ArmModel.si()
    assert si.instrument == "420006"
    assert si.shaft_offset == pytest.approx(lnd.shaft_offset, abs=1e-15)  # the same net shaft term
    assert (si.q_min[0], si.q_max[0], si.q_min[1], si.q_max[1], si.q_max[2]) == (-2.964, 2.964, -1.265, 1.301, 0.29)
    bowel = ArmModel.classic("bowel_grasper")  # a name only the Classic list has
    assert (bowel.instrument, bowel.wrist_length, bowel.q_max[4], bowel.q_max[5], bowel.q_max[3]) == (
        "400127", 0.0107, 1.2217, 1.39626, 4.4506)
    assert ArmModel.classic("400172").q_max[5] == 1.5708
    assert ArmModel.si("large_needle_driver").instrument == "420006"  # the Si takes S/Si tools only
    assert ArmModel.classic("420230").q_max[5] == 1.27409
    assert ArmModel.classic("400183").q_max[5] == 1.4835


def test_what_cannot_be_modelled_is_refused_with_the_reason():
    with pytest.raises(ModelError, match="400006.*does not fit the Si"):
        ArmModel.si("400006")
    with pytest.raises(ModelError, match="NEEDLE_DRIVER 400117 is a 5 mm snake-like"):
        ArmModel.classic("400117")
    with pytest.raises(ModelError, match="stapler"):
        ArmModel.si("410298")
    with pytest.raises(ModelError, match="400006 \\(Classic\\) or 420006 \\(S/Si\\)"):
        ArmModel.classic("LARGE_NEEDLE_DRIVER")
    with pytest.raises(ModelError, match="not in the dVRK's list"):
        ArmModel.classic("999999")
    with pytest.raises(ModelError, match="arm type 'xi'"):
        ArmModel.of("xi")


def test_a_model_round_trips_through_its_dict_and_labels_itself():
    for m in (ArmModel.classic(), ArmModel.si("420172"), ArmModel.classic("420006")):
        back = ArmModel.from_dict(json.loads(json.dumps(m.to_dict())))
        assert back == m and hash(back) == hash(m)
    assert ArmModel.from_dict({"arm": "si", "instrument": "420006"}) == ArmModel.si()
    assert ArmModel.classic().label == "Classic PSM + LARGE_NEEDLE_DRIVER 400006"
    assert ArmModel.si().label == "Si PSM + LARGE_NEEDLE_DRIVER 420006"
    assert ArmModel.classic().is_default and not ArmModel.si().is_default


# --------------------------------------------------------------------------- the lab's own files

PSM_JSON = """/* -*- Mode: Javascript -*- */
{
    // see dVRK user guide
    "DH": {
        "convention": "modified",
        "joints": [
            {"name": "yaw", "alpha":  1.5708, "A":  0.0000, "theta":  0.0000, "D":  0.0000,
             "type": "revolute", "mode": "active", "offset":  1.5708, // "D" + 90
             "qmin": -2.964, "qmax":  2.964},
            {"name": "pitch", "alpha": -1.5708, "A":  0.0000, "theta":  0.0000, "D":  0.0000,
             "type": "revolute", "mode": "active", "offset": -1.5708,
             "qmin": -1.265, "qmax":  1.301},
            {"name": "insertion", "alpha":  1.5708, "A":  0.0000, "theta":  0.0000, "D":  0.0000,
             "type": "prismatic", "mode": "active", "offset": -0.4826, /* Classic + 0.0508 */
             "qmin": 0.0, "qmax": 0.29}
        ]
    }
}"""

TOOL_2019 = """{
    "DH": {
        "links": [
            {"convention": "modified", "alpha": 0.0, "A": 0.0, "theta": 0.0, "D": 0.4670,
             "type": "revolute", "offset": 0.0, "qmin": -4.53786, "qmax": 4.53786},
            {"convention": "modified", "alpha": -1.5708, "A": 0.0, "theta": 0.0, "D": 0.0,
             "type": "revolute", "offset": -1.5708, "qmin": -1.39626, "qmax": 1.39626},
            {"convention": "modified", "alpha": -1.5708, "A": 0.0091, "theta": 0.0, "D": 0.0,
             "type": "revolute", "offset": -1.5708, "qmin": -1.39626, "qmax": 1.39626}
        ]
    },
    "jaw": {"qmin": -0.349066, "qmax": 1.39626},
    "tooltip-offset": [[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
}"""


def test_the_labs_own_files_are_read_in_every_spelling(tmp_path):
    arm = tmp_path / "PSM_Si.json"
    arm.write_text(PSM_JSON)
    tool = tmp_path / "LARGE_NEEDLE_DRIVER_420006.json"
    tool.write_text(TOOL_2019)
    m = ArmModel.from_dvrk(arm, tool)
    # 1.5708 is read as π/2: the chain is exactly the catalogue's Si + 420006.
    assert m.rows == ArmModel.si().rows and m.jaw == ArmModel.si().jaw
    assert (m.arm, m.instrument, m.name) == ("Si", "420006", "LARGE_NEEDLE_DRIVER")
    assert "PSM_Si.json + LARGE_NEEDLE_DRIVER_420006.json" in m.source
    new = TOOL_2019.replace('"links"', '"joints"').replace("tooltip-offset", "tooltip_offset")
    assert ArmModel.from_dvrk(json.loads(PSM_JSON.split("\n", 1)[1].replace("// see dVRK user guide", "")
                                         .replace('// "D" + 90', "").replace("/* Classic + 0.0508 */", "")),
                              new).rows == m.rows
    np.testing.assert_allclose(kin.fk(np.full((1, 6), 0.1), m), kin.fk(np.full((1, 6), 0.1), ArmModel.si()),
                               atol=1e-15)


def test_files_that_cannot_be_modelled_say_what_and_where(tmp_path):
    arm = tmp_path / "PSM.json"
    arm.write_text(PSM_JSON)
    snake = json.loads(TOOL_2019.replace("links", "joints"))
    snake["snake-like"] = True
    snake["DH"]["joints"] += snake["DH"]["joints"][1:]
    with pytest.raises(ModelError, match="5 wrist joints \\(a snake-like instrument\\)"):
        ArmModel.from_dvrk(arm, snake)
    stapler = json.loads(TOOL_2019)
    stapler["DH"]["links"][0]["theta"] = 0.7854
    with pytest.raises(ModelError, match="joint 4: theta \\+ offset 0.7854.*stapler"):
        ArmModel.from_dvrk(arm, stapler)
    moved = json.loads(TOOL_2019)
    moved["tooltip-offset"][1][3] = -0.0171
    with pytest.raises(ModelError, match="translates the tool point"):
        ArmModel.from_dvrk(arm, moved)
    (tmp_path / "bad.json").write_text('{"DH": {"joints": [1, 2')
    with pytest.raises(ModelError, match="bad.json: not JSON .*line 1"):
        ArmModel.from_dvrk(arm, tmp_path / "bad.json")
    with pytest.raises(ModelError, match="missing.json: cannot be read"):
        ArmModel.from_dvrk(tmp_path / "missing.json", tmp_path / "bad.json")
    no_limits = json.loads(TOOL_2019)
    del no_limits["DH"]["links"][2]["qmax"]
    with pytest.raises(ModelError, match="DH joint 3: a missing or non-numeric value"):
        ArmModel.from_dvrk(arm, no_limits)


# --------------------------------------------------------------------------- one model everywhere


def test_fk_of_every_instrument_on_both_arms_is_the_cisst_dh_product():
    raw = _raw()
    tools = {t["model"]: t for t in raw["instruments"]}
    rng = np.random.default_rng(0)
    for m in MODELS:
        q = rng.uniform(m.q_min - 0.2, m.q_max + 0.2, size=(200, 6))
        ref = _cisst_fk(raw["arms"][m.arm.lower()], tools[m.instrument], q)
        assert np.abs(kin.fk(q, m) - ref).max() < 1e-12, m.label


@pytest.mark.slow
def test_ik_round_trips_20000_configurations_of_every_model():
    rng = np.random.default_rng(1)
    for m in MODELS:
        q = _random_q(m, 20_000, rng)
        q_ik, ok = kin.ik(kin.fk(q, m), model=m)
        assert ok.all(), m.label
        assert np.abs(q_ik - q).max() < 1e-9, m.label


def test_each_models_limits_decide_reachability():
    """A motion beyond the Classic limits (yaw 2.5 rad, insertion 0.27 m) is reachable on the Si
    only; the same tool-point pose is scored on each arm's own limits."""
    q = np.array([[2.5, 1.1, 0.27, 0.3, 0.2, -0.1]])
    si, classic = ArmModel.si(), ArmModel.classic()
    T = kin.fk(q, si)  # the same geometry as Classic + 400006
    np.testing.assert_allclose(T, kin.fk(q, classic), atol=1e-15)
    assert kin.ik(T, model=si)[1][0] and not kin.ik(T, model=classic)[1][0]
    mid = si.q_mid.copy()
    assert kin.joint_margin(mid, model=si)[0] == pytest.approx(1.0)
    assert kin.joint_margin(mid, model=classic)[0] < 1.0  # Si's pitch middle is not the Classic's


def test_jacobian_of_other_models_matches_central_differences():
    rng = np.random.default_rng(5)
    for m in (ArmModel.si("420194"), ArmModel.classic("420309"), ArmModel.classic("400183")):
        q = _random_q(m, 200, rng)
        J = kin.jacobian(q, m)
        h = 1e-6
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            Tp, Tm = kin.fk(q + dq, m), kin.fk(q - dq, m)
            v = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
            assert np.abs(J[:, :3, j] - v).max() < 1e-8, m.label


@pytest.mark.skipif(not scoring.HAVE_NUMBA, reason="numba is not installed")
def test_the_compiled_kernel_equals_numpy_for_every_model():
    """One compile serves every model (the model is an argument): each model's scores from the
    kernel equal numpy's, and differ between models where their limits or lengths do."""
    rng = np.random.default_rng(2)
    base_model = ArmModel.classic()
    q = _random_q(base_model, 150, rng)
    T = kin.fk(q, base_model)
    p, R = T[:, :3, 3], T[:, :3, :3]
    visited = rng.random(150) < 0.6
    bases = np.column_stack([rng.normal(0, 0.02, 40), rng.normal(0, 0.02, 40), rng.normal(0, 0.2, 40)])
    seen = {}
    for m in MODELS:
        numba_parts = scoring.score_bases(bases, p, R, visited, 0.5, 0.0, parts=True, backend="numba", model=m)
        numpy_parts = scoring.score_bases(bases, p, R, visited, 0.5, 0.0, parts=True, backend="numpy", model=m)
        assert np.abs(numba_parts - numpy_parts).max() < 1e-9, m.label
        seen[m] = numba_parts
        one_n = scoring.score_poses(bases[3], p, R, 0.0, backend="numba", model=m)
        one_p = scoring.score_poses(bases[3], p, R, 0.0, backend="numpy", model=m)
        assert (one_n.reachable == one_p.reachable).all()
        np.testing.assert_allclose(one_n.total, one_p.total, atol=1e-9)
    assert not np.allclose(seen[ArmModel.classic()], seen[ArmModel.si()])
    assert not np.allclose(seen[ArmModel.classic()], seen[ArmModel.classic("420006")])


@pytest.mark.parametrize("backend", BACKENDS)
def test_score_refuses_what_is_not_a_model(backend):
    with pytest.raises(ValueError, match="model must be an app.arm_model.ArmModel"):
        scoring.score_bases(np.zeros((1, 3)), np.zeros((1, 3)), np.eye(3)[None], np.ones(1, bool), 0.5, 0.0,
                            backend=backend, model="si")


def test_the_drawn_urdf_follows_the_model():
    """Every DH frame of the drawn arm is the model's, on both arms, and the shaft is drawn to the
    wrist of the model's instrument (5.08 cm longer for an S/Si tool on the Classic arm)."""
    import yourdfpy  # noqa: F401 - the dashboard's reader

    rng = np.random.default_rng(3)
    lengths = {}
    for m in (ArmModel.classic(), ArmModel.classic("420006"), ArmModel.si("420194")):
        urdf = robot.load_urdf(model=m)
        assert urdf.joint_map["outer_yaw"].limit.upper == pytest.approx(m.q_max[0], abs=1e-12)
        assert urdf.joint_map["outer_insertion"].limit.upper == pytest.approx(m.q_max[2], abs=1e-12)
        assert urdf.joint_map["jaw"].limit.lower == pytest.approx(m.jaw[0], abs=1e-12)
        for qi in _random_q(m, 20, rng):
            urdf.update_cfg(np.r_[qi, 0.0])
            T_fk = kin.fk_frames(qi[None], m)[0]
            for i, (_, link) in enumerate(robot.CHAIN):
                assert np.abs(urdf.get_transform(link, "psm_base_link") - T_fk[i]).max() < 1e-9, (m.label, link)
            assert np.abs(urdf.get_transform("tool_point_link", "psm_base_link") - T_fk[6]).max() < 1e-9
        shaft = next(v for v in urdf.link_map["tool_main_link"].visuals if v.geometry.cylinder is not None)
        lengths[m.instrument + m.arm] = shaft.geometry.cylinder.length
    assert lengths["420006Classic"] - lengths["400006Classic"] == pytest.approx(0.0508, abs=1e-9)
    assert robot.urdf_source(ArmModel.classic()) == robot.URDF_PATH


def test_candidates_are_the_distinct_tool_point_geometries():
    geoms = [m.geometry() for m in arm_model.candidates()]
    assert len(geoms) == len(set(geoms))
    # Classic arm: 2 shafts × 5 wrists; the Si adds none (its S/Si net shaft is the Classic + Classic one).
    assert len(geoms) == 10
    assert arm_model.candidates()[0] == ArmModel.classic()
    assert {m.instrument for m in arm_model.candidates("si")} >= {"420006"}
    assert all(math.isfinite(g[0]) for g in geoms)
