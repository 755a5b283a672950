"""dVRK ROS bags: every container and message variant read exactly, the frame and the recorded
set-up recovered from what the bag holds, bad bags refused with a message."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app import bagwrite, logs, replay
from app import kinematics as kin
from app.arm_model import ArmModel
from app.base_pose import base_transform
from app.dashboard.viser_adapter import node
from app.logs import rosbag
from app.logs.recording import Trajectory
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer

#: The synthetic set-up: each arm's RCM at (X, Y, Θ, height), the ports 6 cm apart along world y.
PLACEMENTS = {"left": (-0.02, 0.03, np.radians(-30.0), 0.13), "right": (-0.02, -0.03, np.radians(210.0), 0.13)}
#: A camera tilted and turned as an endoscope is, and a cart frame that is the world turned and shifted.
T_CAMERA_WORLD = np.eye(4)
T_CAMERA_WORLD[:3, :3] = Rotation.from_euler("xyz", [150.0, 12.0, 35.0], degrees=True).as_matrix()
T_CAMERA_WORLD[:3, 3] = [0.01, -0.02, 0.16]
T_CART_WORLD = np.eye(4)
T_CART_WORLD[:3, :3] = Rotation.from_euler("z", 75.0, degrees=True).as_matrix()
T_CART_WORLD[:3, 3] = [0.6, -0.3, 0.9]


@pytest.fixture(scope="module")
def operator():
    """A short two-arm motion in the world frame, reachable from PLACEMENTS, data centre at the origin."""
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    arms = {}
    for arm, t in rec.arms.items():
        sl = slice(0, 4000, 8)
        T = np.tile(np.eye(4), (len(t.t[sl]), 1, 1))
        T[:, :3, :3], T[:, :3, 3] = t.rotations[sl], t.positions[sl]
        x, y, theta, z = PLACEMENTS[arm]
        _, ok = kin.ik(np.linalg.inv(base_transform(np.array([x, y, theta]), z)) @ T)
        arms[arm] = Trajectory(t.t[sl][ok], t.positions[sl][ok], t.rotations[sl][ok])
    centre = np.concatenate([a.positions for a in arms.values()]).mean(axis=0)
    centre[2] = 0.0  # keep the heights: the known placement is then the one a reader must find
    for a in arms.values():
        a.positions = a.positions - centre
    known = {arm: (x - centre[0], y - centre[1], theta, z) for arm, (x, y, theta, z) in PLACEMENTS.items()}
    return arms, known


def _write(tmp_path, operator, name="bag", **kwargs):
    arms, known = operator
    path = tmp_path / (name + (".bag" if kwargs.get("ros1") else ""))
    written = bagwrite.write(path, arms, known, T_camera_world=T_CAMERA_WORLD, T_cart_world=T_CART_WORLD, **kwargs)
    return path, written


def _assert_exact(rec, operator, written):
    """The recorded set-up, world up and the tool poses are the synthetic ones."""
    arms, known = operator
    z_rel = np.concatenate([a.positions for a in arms.values()]).mean(axis=0)[2]  # the centre lands on z = 0
    for arm, p in rec.placements.items():
        x, y, theta, height = known[arm]
        assert (p["x"], p["y"], p["height_m"] + z_rel) == pytest.approx((x, y, height), abs=1e-6), arm
        d = (np.radians(p["theta_deg"]) - theta + np.pi) % (2 * np.pi) - np.pi
        assert abs(d) < 1e-6 and p["tilt_deg"] < 1e-6, arm
        np.testing.assert_allclose(rec.arms[arm].positions + [0, 0, z_rel], arms[arm].positions, atol=1e-6)
        np.testing.assert_allclose(rec.arms[arm].rotations, arms[arm].rotations, atol=1e-6)
        # Replaying the motion at the recorded placement gives back the bag's joint values.
        q_bag, _ = written[arm]
        r = replay.replay(rec.arms[arm], (p["x"], p["y"], np.radians(p["theta_deg"])), p["height_m"])
        assert r.reachable.all()
        np.testing.assert_allclose(r.q, q_bag, atol=1e-6)


def test_a_ros2_mcap_bag_gives_the_recorded_set_up_exactly(tmp_path, operator):
    path, written = _write(tmp_path, operator)
    assert (path / "metadata.yaml").is_file() and rosbag.is_bag(path)
    rec = logs.load(path)
    assert rec.format == "rosbag" and rec.frame == "exact" and rec.frame_source == "setup joints"
    assert rec.transform_note.startswith("exact (setup joints)")
    up_world = rec.transform[:3, :3] @ T_CART_WORLD[:3, 2]  # the cart's up, which is world up
    assert np.degrees(np.arccos(np.clip(up_world[2], -1, 1))) < 0.01
    _assert_exact(rec, operator, written)
    assert any("scored as Classic PSM + LARGE_NEEDLE_DRIVER 400006 (the recorded motion (no tool_type))" in n
               and "0.00 mm / 0.00° 99th" in n for n in rec.notes), rec.notes
    assert any("left arm: remote centre within 0.00 mm and 0.00°" in n for n in rec.notes)
    assert not rec.warnings
    single = logs.load(next(path.glob("*.mcap")))  # the .mcap file alone, as uploaded
    for arm, p in rec.placements.items():
        got = dict(single.placements[arm])
        np.testing.assert_allclose(got.pop("R_tilt"), p["R_tilt"], atol=1e-12)
        assert got == pytest.approx({k: v for k, v in p.items() if k != "R_tilt"}, abs=1e-12)


@pytest.mark.parametrize("variant", [
    dict(ros1=True),
    dict(storage="sqlite3"),
    dict(pose_type="TransformStamped"),
    dict(joint_names="2.2", prefix="/dvrk"),
    dict(zero_stamps=True),
], ids=["ros1", "db3", "transform-stamped", "pre-2.3-names-prefixed", "zero-stamps"])
def test_every_bag_variant_reads_the_same(tmp_path, operator, variant):
    path, written = _write(tmp_path, operator, **variant)
    rec = logs.load(path)
    assert rec.frame_source == "setup joints"
    _assert_exact(rec, operator, written)


def test_without_set_up_joints_the_frame_comes_from_the_next_source_down(tmp_path, operator):
    """Local poses, then joint values: each still exact, in the camera frame; measured_cp alone
    gives what auto gives for the same poses in a file."""
    for topics, source in ((("measured_cp", "local/measured_cp", "measured_js"), "local poses"),
                           (("measured_cp", "measured_js"), "joint values")):
        path, written = _write(tmp_path, operator, name=source.replace(" ", "_"), topics=topics)
        rec = logs.load(path)
        assert rec.frame == "exact" and rec.frame_source == source, source
        assert rec.transform_note.startswith(f"exact ({source})")
        up_world = rec.transform[:3, :3] @ T_CAMERA_WORLD[:3, 2]
        assert np.degrees(np.arccos(np.clip(up_world[2], -1, 1))) < 0.01
        _assert_exact(rec, operator, written)
    path, _ = _write(tmp_path, operator, name="cp_only", topics=("measured_cp",))
    rec = logs.load(path)
    assert rec.frame == "auto" and rec.frame_source == "" and rec.placements == {}
    raw = logs.read(path)
    csv = tmp_path / "same.csv"
    logs.write_baseplace_csv(csv, raw.arms, decimals=10)
    auto = logs.load(csv, frame="auto")
    np.testing.assert_allclose(rec.transform, auto.transform, atol=1e-8)


def test_arm_map_names_the_namespaces(tmp_path, operator):
    path, written = _write(tmp_path, operator, namespaces={"left": "PSM3", "right": "PSM1"})
    with pytest.raises(logs.LogFormatError, match="the bag holds"):
        logs.load(path, arm_map={"PSM7": "left"})
    rec = logs.load(path, arm_map={"PSM3": "left", "PSM1": "right"})
    _assert_exact(rec, operator, written)
    assert set(logs.load(path).arms) == {"right"}  # the default map knows PSM1 only


def test_a_bag_without_the_topics_or_corrupt_is_refused_by_name(tmp_path, operator):
    arms, known = operator
    path = tmp_path / "ecm"
    bagwrite.write(path, arms, known, topics=("measured_cp",), namespaces={"left": "ECM", "right": "MTML"})
    with pytest.raises(logs.LogFormatError, match=r"ecm: none of the topics .* the bag holds /ECM/measured_cp, "
                                                   r"/MTML/measured_cp"):
        logs.load(path)
    good, _ = _write(tmp_path, operator, name="garbage")
    mcap = next(good.glob("*.mcap"))
    mcap.write_bytes(b"PK\x03\x04" + bytes(200))  # a zip renamed: not a bag at all
    with pytest.raises(logs.LogFormatError, match=rf"{mcap.name}: not an MCAP file \(its first bytes are not MCAP's"):
        logs.load(good)
    with pytest.raises(logs.LogFormatError, match="ROS bags are in metres"):
        logs.load(path, units="mm")


def test_set_up_joints_moved_mid_recording_are_detected(tmp_path, operator):
    arms, known = operator
    moved = {}
    for arm, (x, y, theta, z) in known.items():
        n = len(arms[arm])
        where = np.tile([x, y, theta, z], (n, 1))
        where[n // 2:, 0] += 0.012  # the cart's arm pushed 12 mm halfway through
        moved[arm] = where
    path = tmp_path / "moved"
    bagwrite.write(path, arms, moved, T_cart_world=T_CART_WORLD)
    rec = logs.load(path)
    assert any("remote centre moves" in w and "set-up joints were moved" in w for w in rec.warnings), rec.warnings


def test_our_model_disagreeing_with_the_robots_is_warned(tmp_path, operator, monkeypatch):
    path, _ = _write(tmp_path, operator, topics=("measured_cp", "local/measured_cp", "measured_js"))
    real = kin.fk

    def other_tool(q, model=None):  # a tool 3 mm longer than any of the dVRK's list
        T = real(q, model)
        T[:, :3, 3] += 0.003 * T[:, :3, 2]
        return T

    monkeypatch.setattr(kin, "fk", other_tool)
    rec = logs.load(path)
    assert any("3.00 mm" in w and "more than 1 mm" in w and "no instrument of the dVRK's list fits it either" in w
               for w in rec.warnings), rec.warnings


@pytest.mark.slow
def test_the_cli_reads_a_bag_and_records_its_exact_frame_and_set_up(tmp_path, operator, capsys, monkeypatch):
    import json

    from app import cli, replay

    path, _ = _write(tmp_path, operator)
    assert cli.main(["analyze", str(path), "--arm", "left"]) == 0
    assert "exact (setup joints)" in capsys.readouterr().out
    assert cli.main(["optimize", str(path), "--answer-only", "--samples", "300", "--grid", "10", "--epochs", "3",
                     "--out", str(tmp_path / "out")]) == 0
    result = json.loads((tmp_path / "out" / "result.json").read_text())
    frame = result["frames"]["train"][0]
    assert frame["frame"] == "exact" and frame["note"].startswith("exact (setup joints)")
    placements = logs.load(path).placements
    assert set(frame["recorded_placement"]) == {"left", "right"}
    for arm, p in placements.items():
        got = dict(frame["recorded_placement"][arm])
        np.testing.assert_allclose(got.pop("R_tilt"), p["R_tilt"], atol=1e-9)
        assert got == pytest.approx({k: v for k, v in p.items() if k != "R_tilt"}, abs=1e-9)
    assert result["settings"]["frame"] is None  # the default for a bag: exact, redone from the bag itself
    out = capsys.readouterr().out
    assert "RECOMMENDATION:" in out and "from your recorded set-up:" in out
    assert result["recommendation"]["move"] == result["move"]
    for arm in ("left", "right"):
        m = result["move"][arm]
        to = result["recommendation"]["bases"][arm]
        assert m["dx_cm"] == pytest.approx((to["x"] - placements[arm]["x"]) * 100, abs=1e-9)
        assert m["score_recommended"] == pytest.approx(to["exact"], rel=1e-12)
        assert set(m["replay"]) >= {"recorded set-up", "recommendation"}
        assert f"{arm} arm: the port moves" in out
    page = (tmp_path / "out" / "report.html").read_text()
    assert "Your set-up and the recommendation" in page and "alt='your set-up and the recommendation'" in page
    # score without a base scores the recorded set-up: the same number as the move's
    import re

    assert cli.main(["score", str(path)]) == 0
    out = capsys.readouterr().out
    got = [float(v) for v in re.findall(r"score \(α = 0.5\): ([\d.]+)", out)]
    assert out.count("the recorded set-up") == 2
    assert got == pytest.approx([result["move"][arm]["score_recorded"] for arm in ("left", "right")], abs=1e-3)
    # replay with the result replays the recorded set-up beside the recommendation: optimize's figures
    compared = []
    real = replay.compare_replays
    monkeypatch.setattr(replay, "compare_replays", lambda *a, **k: compared.append(real(*a, **k)) or compared[-1])
    assert cli.main(["replay", str(path), "--result", str(tmp_path / "out" / "result.json")]) == 0
    out = capsys.readouterr().out
    assert "worst moments at the recorded set-up" in out and "worst moments at the recommendation" in out
    assert "your recorded set-up → the recommendation:" in out and "left arm: the port moves" in out
    for arm, got in zip(("left", "right"), compared):
        want = result["move"][arm]["replay"]
        assert list(got) == ["recorded set-up", "recommendation"]
        for name in got:
            for key in ("unreachable_share", "near_limit_share", "low_lm_share", "duration_s"):
                assert got[name][key] == pytest.approx(want[name][key], abs=1e-9), (arm, name, key)
            g, w = got[name]["base"], want[name]["base"]
            assert (g["x"], g["y"], g["z"]) == pytest.approx((w["x"], w["y"], w["z"]), abs=1e-9)
            assert (g["theta_deg"] - w["theta_deg"] + 180) % 360 - 180 == pytest.approx(0, abs=1e-9)  # Θ ± 360°


def test_the_bundled_bag_gives_its_known_set_up():
    """sample_logs/rosbag: the set-up it was recorded at, world up, and the joint values back."""
    from rosbags.highlevel import AnyReader

    from app import simulate

    path = SAMPLE_LOGS / "rosbag" / "pick_place_setup"
    assert sum(f.stat().st_size for f in path.iterdir()) <= 2 * 2**20
    rec = logs.load(path)
    assert rec.frame == "exact" and rec.frame_source == "setup joints" and not rec.warnings
    for arm, (x, y, theta_deg, z) in simulate.BAG_EXAMPLE_SETUP.items():
        p = rec.placements[arm]
        assert (p["x"], p["y"], p["height_m"]) == pytest.approx((x, y, z), abs=1e-6)
        assert abs((p["theta_deg"] - theta_deg + 180) % 360 - 180) < np.degrees(1e-6) and p["tilt_deg"] < 1e-6
    motion = simulate.bag_example_motion()
    with AnyReader([path]) as reader:
        for arm, ns in (("left", "PSM2"), ("right", "PSM1")):
            np.testing.assert_allclose(rec.arms[arm].positions, motion[arm].positions, atol=1e-6)
            con = [c for c in reader.connections if c.topic == f"/{ns}/measured_js"]
            q_bag = np.array([reader.deserialize(raw, c.msgtype).position for c, _, raw in reader.messages(con)])
            p = rec.placements[arm]
            r = replay.replay(rec.arms[arm], (p["x"], p["y"], np.radians(p["theta_deg"])), p["height_m"])
            np.testing.assert_allclose(r.q, q_bag, atol=1e-6)


def test_a_move_is_said_in_cm_and_degrees_from_the_recorded_set_up():
    from app import move
    from app.base_pose import BasePose

    recorded = {"left": {"x": 0.01, "y": 0.03, "theta_deg": -25.0, "height_m": 0.12, "tilt_deg": 7.0}}
    to = {"left": BasePose(-0.013, 0.04, np.radians(170.0))}  # across the ±180° seam: a 165° clockwise turn
    m = move.setup_moves(recorded, to, 0.13, {"left": (700.0, 735.0)})["left"]
    assert (m["dx_cm"], m["dy_cm"], m["dz_cm"]) == pytest.approx((-2.3, 1.0, 1.0))
    assert m["distance_cm"] == pytest.approx(np.hypot(2.3, 1.0)) and m["dtheta_deg"] == pytest.approx(-165.0)
    line, warning = move.move_lines({"left": m})
    assert line == ("left arm: the port moves 2.3 cm along the table towards −x and 1.0 cm towards the left arm's side "
                    "(+y) (2.5 cm in all); turn the arm 165.0° clockwise seen from above; raise the port 1.0 cm. "
                    "Score 700.0 → 735.0 (+5.0 %).")
    assert "tilted 7.0° from vertical" in warning


@pytest.mark.slow
def test_the_dashboard_starts_at_the_recorded_set_up_and_shows_the_move(tiny_budget):
    import socket

    from app.dashboard import export, server, state, views

    path = SAMPLE_LOGS / "rosbag" / "pick_place_setup"
    session = state.Session([path])
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    d = server.Dashboard(session, port=port)
    try:
        assert d.wait_idle(120)
        c = d.controls
        bases, height = session.recorded_setup(d.view.recording)
        assert c.g_robots_at.value == "recorded set-up" and d.view.base_z == pytest.approx(height)
        for arm in ("left", "right"):
            assert d.view.bases[arm] == pytest.approx(bases[arm], abs=1e-9)
            assert d.scene.robot_frames[arm].position[:2] == pytest.approx(bases[arm][:2], abs=1e-9)
        assert d.controls.g_frame_note.content.startswith("Frame: exact (setup joints)")
        c.g_budget.value = tiny_budget
        d.submit_optimum()
        assert d.wait_idle(300) and d.optimum is not None
        segs = node(d.server, "/moves").points  # (arms, 2, 3): recorded port → ghost port
        for k, arm in enumerate(("left", "right")):
            g = d.drawn_ghosts[arm].base
            np.testing.assert_allclose(segs[k, 0, :2], bases[arm][:2], atol=1e-6)
            np.testing.assert_allclose(segs[k, 1, :2], (g.x, g.y), atol=1e-6)
        box = c.g_recommendation.content
        assert "From your recorded set-up" in box and "the port moves" in box
        # The export carries the same move, in result.json and on the sheet.
        import io
        import json
        import zipfile

        with zipfile.ZipFile(io.BytesIO(export.export_zip(d.optimum, d.read_view()))) as z:
            result, page = json.loads(z.read("result.json")), z.read("report.html").decode()
        rec = result["recommendation"]
        assert set(rec["move"]) == {"left", "right"} and "notice" not in result
        for arm, b in rec["bases"].items():
            g = d.drawn_ghosts[arm].base
            assert (b["x"], b["y"]) == pytest.approx((g.x, g.y), abs=1e-9)
            assert rec["move"][arm]["to"]["x"] == pytest.approx(g.x, abs=1e-9)
        assert rec["instructions"][0].split(".")[0] in page.replace("&#x27;", "'")
        c.g_robots_at.value = "range centre"
        assert d.wait_idle(60)
        for arm, centre in views.range_centres().items():
            assert d.view.bases[arm] == pytest.approx(centre, abs=1e-9)
    finally:
        d.stop()


def _topics_csv(bag, path, monkeypatch, transform=False, skip_every=0):
    """The bag exported as PlotJuggler does: a column per field, a row per stamp, empty cells
    where a topic has no message then (every ``skip_every``-th measured_js message left out)."""
    import csv

    captured = {}
    real = rosbag.assemble
    monkeypatch.setattr(rosbag, "assemble",
                        lambda p, series, models=None: captured.update(series) or real(p, series, models))
    logs.read(bag)
    monkeypatch.setattr(rosbag, "assemble", real)
    namespace = {arm: ns for ns, arm in rosbag.DEFAULT_ARM_MAP.items()}
    p_fields = ("transform/translation/{}", "transform/rotation/{}") if transform else \
        ("pose/position/{}", "pose/orientation/{}")
    header, cells = ["__time"], {}
    for (arm, kind), s in captured.items():
        topic = f"/SUJ/{namespace[arm]}/local/measured_cp" if kind.startswith("SUJ/") else f"/{namespace[arm]}/{kind}"
        names = [f"{topic}/{j}/position" for j in s.names] if s.names else \
            [f"{topic}/{p_fields[0].format(a)}" for a in "xyz"] + [f"{topic}/{p_fields[1].format(a)}" for a in "xyzw"]
        col = len(header)
        header += names
        for k, (t, row) in enumerate(zip((s.t_ns * 1e-9).tolist(), s.values)):
            if skip_every and s.names and k % skip_every == skip_every - 1:  # the first stays: it sets t = 0
                continue
            cells.setdefault(round(t, 9), {}).update({col + j: repr(float(v)) for j, v in enumerate(row)})
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for t in sorted(cells):
            w.writerow([repr(t)] + [cells[t].get(j, "") for j in range(1, len(header))])
    return path


@pytest.mark.parametrize("transform", [False, True], ids=["PoseStamped", "TransformStamped"])
def test_a_topics_csv_export_reads_as_its_bag(tmp_path, operator, monkeypatch, transform):
    bag, written = _write(tmp_path, operator)
    csv_path = _topics_csv(bag, tmp_path / "export.csv", monkeypatch, transform=transform)
    rec = logs.load(csv_path)
    assert rec.format == "topics" and rec.frame == "exact" and rec.frame_source == "setup joints"
    _assert_exact(rec, operator, written)
    # A seventh of the joint messages missing: those samples are dropped, the rest are the bag's.
    holes = logs.read(_topics_csv(bag, tmp_path / "holes.csv", monkeypatch, transform=transform, skip_every=7))
    from_bag = logs.read(bag)
    for arm, traj in holes.arms.items():
        near = np.abs(from_bag.arms[arm].t[:, None] - traj.t[None]).min(axis=1)
        keep = near < 1e-4  # the export's times hold the stamps to a microsecond
        assert 0.8 < keep.mean() < 0.9
        np.testing.assert_allclose(traj.positions, from_bag.arms[arm].positions[keep], atol=1e-9)
    assert holes.rows_dropped > 0 and any("measured_js message within 20 ms" in r for r in holes.drop_reasons)
    assert any("samples (" in w and "were dropped" in w for w in holes.warnings)  # a seventh: over 1 %


def test_a_topics_csv_without_the_topics_or_with_holes_is_refused_by_line(tmp_path, operator, monkeypatch):
    bag, _ = _write(tmp_path, operator)
    good = _topics_csv(bag, tmp_path / "export.csv", monkeypatch).read_text().splitlines()
    other = tmp_path / "psm3.csv"
    other.write_text("__time,/PSM3/measured_js/yaw/position,/PSM3/measured_js/pitch/position\n0.0,0.1,0.2\n")
    with pytest.raises(logs.LogFormatError, match=r"none of the topics baseplace reads.*PSM3/measured_js"):
        logs.load(other)
    row = good[3].split(",")
    row[1] = ""  # one cell of a pose left empty, its other columns filled
    holes = tmp_path / "holes.csv"
    holes.write_text("\n".join([good[0], good[1], good[2], ",".join(row), *good[4:]]) + "\n")
    with pytest.raises(logs.LogFormatError, match=r"holes.csv: line 4: .*some of its columns empty"):
        logs.load(holes)
    assert len(logs.load(holes, on_bad_row="drop").arms) == 2


@pytest.mark.slow
def test_a_tilted_set_up_is_scored_replayed_and_drawn_on_its_tilted_mount(tmp_path, operator, capsys):
    """The left arm's RCM tilted 12° (about its y axis, then 8° about x): the recorded tilt comes
    back, the motion replayed on that mount gives back the bag's joint values, the CLI scores
    it there, and the dashboard draws the robot where those joint values put the tool."""
    from app import cli, move, pattern
    from app.dashboard import state, views
    from app.settings import Settings

    tilt = Rotation.from_euler("YX", [12.0, 8.0], degrees=True).as_matrix()  # intrinsic: heading 0
    path, written = _write(tmp_path, operator, tilts={"left": tilt})
    rec = logs.load(path)
    p = rec.placements
    assert p["left"]["tilt_deg"] == pytest.approx(np.degrees(np.arccos(tilt[2, 2])), abs=1e-6)
    np.testing.assert_allclose(p["left"]["R_tilt"], tilt, atol=1e-6)
    assert p["right"]["tilt_deg"] < 1e-6
    tilts = move.recorded_tilts(p)
    assert set(tilts) == {"left"}
    base = (p["left"]["x"], p["left"]["y"], np.radians(p["left"]["theta_deg"]))
    r = replay.replay(rec.arms["left"], base, p["left"]["height_m"], tilt=tilts["left"])
    assert r.reachable.all()
    np.testing.assert_allclose(r.q, written["left"][0], atol=1e-6)
    upright = replay.replay(rec.arms["left"], base, p["left"]["height_m"])
    assert np.nanmax(np.abs(np.where(upright.reachable[:, None], upright.q - written["left"][0], 1.0))) > 0.01
    # The CLI scores the recorded set-up on its mount, as Scorer does with the recorded tilt.
    assert cli.main(["score", str(path), "--arm", "left"]) == 0
    out = capsys.readouterr().out
    assert "tilt 14.4° from vertical: scored on that tilted mount" in out
    s = move.with_recorded_tilts(Settings(), p).replace(base_z=p["left"]["height_m"])
    wp = pattern.analyze(rec.arm("left").positions, rec.arm("left").rotations, s.workspace,
                         durations=rec.arm("left").durations())
    score = float(Scorer(wp, s, "left")(np.array(base)[None])[0])
    assert f"score (α = 0.5): {score:.3f}" in out
    # The dashboard: the robot's frame, as the server set it, composed with fk of the joint values
    # the scores give, puts the tool on the representative poses.
    import socket

    from app.dashboard import server

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    d = server.Dashboard(state.Session([path], names=["bag"]), port=port)
    try:
        assert d.wait_idle(120)
        view, av = d.view, d.last_result.arms["left"]
        assert set(dict(view.base_tilt)) == {"left"}
        frame = d.scene.robot_frames["left"]
        w, x, y, z = frame.wxyz
        T_world_frame = np.eye(4)
        T_world_frame[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
        T_world_frame[:3, 3] = frame.position
        reps = np.flatnonzero(av.parts.reachable)[:5]
        tool = T_world_frame @ kin.fk(av.parts.q[reps])
        np.testing.assert_allclose(tool[:, :3, 3], av.pattern.rep_positions[reps], atol=1e-9)
        np.testing.assert_allclose(tool[:, :3, :3], av.pattern.rep_rotations[reps], atol=1e-9)
        # The optimisation scores on the same mount, and its ghost stands on it.
        d.controls.g_budget.value = views.ANSWER_ONLY
        d.controls.g_robust.value = (0.0, 0.0)  # the mount is the subject: no cart error (seconds less)
        d.submit_optimum()
        assert d.opt.wait_idle(120) and d.optimum is not None
        np.testing.assert_allclose(d.optimum.settings.tilt("left"), tilts["left"], atol=1e-12)
        assert d.optimum.settings.tilt("right") is None
        assert d.wait_idle(60)
        ghost = d.scene.ghost_frames["left"]
        b = d.optimum.recommendation.bases["left"].to_array()  # the ghosts show the recommendation
        w, x, y, z = ghost.wxyz
        expected = base_transform(b, d.optimum.settings.base_z, tilts["left"])
        np.testing.assert_allclose(Rotation.from_quat([x, y, z, w]).as_matrix(), expected[:3, :3], atol=1e-9)
    finally:
        d.stop()


# ---------------------------------------------------------------------------------------- issue 33: no sample lost


def _exact_replay(rec, written, atol=1e-9):
    """Each arm's samples are written ones, and the motion replayed at the recorded set-up
    gives back their joint values."""
    for arm, traj in rec.arms.items():
        q, t = written[arm]
        idx = np.searchsorted(t, traj.t - 1e-9)
        np.testing.assert_allclose(t[idx], traj.t, atol=1e-9)
        p = rec.placements[arm]
        r = replay.replay(traj, (p["x"], p["y"], np.radians(p["theta_deg"])), p["height_m"])
        assert r.reachable.all(), arm
        np.testing.assert_allclose(r.q, q[idx], atol=atol)


@pytest.mark.parametrize("suj_rate_hz", [1.0, 5.0, 50.0, None], ids=["suj-1Hz", "suj-5Hz", "suj-50Hz", "no-suj"])
def test_slower_set_up_joints_keep_every_sample(tmp_path, motion50, suj_rate_hz):
    """Arm topics at 50 Hz, the set-up joints at 1 Hz to the arm's own rate (or none): every
    one of the 600 samples per arm is kept, and replays to the bag's joint values."""
    arms, placements = motion50
    topics = ("measured_cp", "local/measured_cp", "measured_js") + (() if suj_rate_hz is None else (rosbag.SUJ,))
    written = bagwrite.write(tmp_path / "bag", arms, placements, T_camera_world=T_CAMERA_WORLD,
                             T_cart_world=T_CART_WORLD, topics=topics, suj_rate_hz=suj_rate_hz)
    rec = logs.load(tmp_path / "bag")
    assert rec.samples == {"left": (600, 600), "right": (600, 600)}
    assert rec.rows_dropped == 0 and not rec.warnings, (rec.drop_reasons, rec.warnings)
    assert rec.frame_source == ("local poses" if suj_rate_hz is None else "setup joints")
    if suj_rate_hz is not None:
        assert any("set-up joints (/SUJ/PSM2/local/measured_cp" in n and "interpolated onto the arm's samples at "
                   "50 Hz" in n for n in rec.notes), rec.notes
    _exact_replay(rec, written)


@pytest.mark.slow
def test_five_minutes_at_100_hz_with_the_suj_at_10_hz_keep_all_30000_samples(tmp_path, motion50):
    arms, placements = motion50
    n = 30_000
    long = {arm: Trajectory(np.arange(n) / 100.0, t.positions[np.arange(n) % 600],
                            t.rotations[np.arange(n) % 600]) for arm, t in arms.items()}
    written = bagwrite.write(tmp_path / "bag", long, placements, suj_rate_hz=10.0)
    rec = logs.load(tmp_path / "bag")
    assert rec.samples == {"left": (n, n), "right": (n, n)} and not rec.warnings
    _exact_replay(rec, written)


def _topics(motion50, **kwargs):
    arms, placements = motion50
    return bagwrite.motion_topics(arms, placements, suj_rate_hz=5.0, **kwargs)


def _topic(topics, name):
    return next(t for t in topics if t.name == name)


def test_recorder_faults_are_mended_or_counted_never_silent(tmp_path, motion50, capsys):
    """Out of order, duplicated, a stamp clock that jumps, a clock that jumps back for every
    topic, NaN and a quaternion that is no rotation, in one bag: every sample not broken is
    kept and exact; the broken ones are counted by topic and reason."""
    topics, written = _topics(motion50)
    cp, js = _topic(topics, "/PSM1/measured_cp"), _topic(topics, "/PSM1/measured_js")
    local = _topic(topics, "/PSM2/local/measured_cp")
    cp.order = cp.recv_ns.astype(float)
    cp.order[[100, 101]] = cp.order[[101, 100]]  # arrived in the other order
    js.stamp_ns = js.stamp_ns.copy()
    js.stamp_ns[300:] += 3600 * 10**9  # the robot PC's clock stepped an hour
    dup = np.sort(np.r_[np.arange(len(local.recv_ns)), [7, 200, 201]])
    local.stamp_ns, local.recv_ns, local.values = local.stamp_ns[dup], local.recv_ns[dup] + 1000, local.values[dup]
    left_cp = _topic(topics, "/PSM2/measured_cp")
    left_cp.values = left_cp.values.copy()
    left_cp.values[50, 0] = np.nan
    left_cp.values[51, 3:] *= 3.0
    for t in topics:  # the recorder's own clock goes back 5 s after 8 s, for every topic alike
        late = t.recv_ns > t.recv_ns[0] + 8 * 10**9
        t.order = (t.recv_ns if t.order is None else t.order).astype(float)
        t.stamp_ns = np.where(late & (t.stamp_ns > 0), t.stamp_ns - 5 * 10**9, t.stamp_ns)
        t.recv_ns = np.where(late, t.recv_ns - 5 * 10**9, t.recv_ns)
    bagwrite.write_topics(tmp_path / "bag", topics)
    rec = logs.load(tmp_path / "bag")
    assert rec.samples == {"left": (598, 600), "right": (600, 600)}
    assert rec.drop_reasons == {
        "/PSM2/local/measured_cp: a duplicate (the same stamp and values as the one before)": 3,
        "/PSM2/measured_cp: a NaN or infinite value": 1,
        "/PSM2/measured_cp: a quaternion of norm far from 1 (up to 3): not a rotation": 1}
    notes = "\n".join(rec.notes)
    assert "/PSM1/measured_cp: 2 messages out of stamp order, sorted into place" in notes
    assert "/PSM1/measured_js: its stamps jump by +3600.000 s" in notes
    assert "jump back 5.000 s" in notes and not rec.warnings  # 2 of 600 lost: under 1 %
    _exact_replay(rec, written)
    info = rec.frame_info()  # result.json's record of the recording
    assert info["samples"]["left"] == {"kept": 598, "of": 600} and info["dropped"] == rec.drop_reasons
    from app import cli

    assert cli.main(["analyze", str(tmp_path / "bag"), "--arm", "left"]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"{tmp_path / 'bag'}: dropped 1 /PSM2/measured_cp: a NaN")  # said, however few
    assert "; 3 /PSM2/local/measured_cp: a duplicate" in err


def test_losing_more_than_one_percent_of_an_arm_is_warned(tmp_path, motion50):
    topics, _ = _topics(motion50)
    js = _topic(topics, "/PSM1/measured_js")
    keep = np.ones(len(js.recv_ns), bool)
    keep[::25] = False  # 4 % of the joint messages never reached the recorder
    js.stamp_ns, js.recv_ns, js.values = js.stamp_ns[keep], js.recv_ns[keep], js.values[keep]
    bagwrite.write_topics(tmp_path / "bag", topics)
    rec = logs.load(tmp_path / "bag")
    assert rec.samples["right"] == (576, 600)
    assert rec.drop_reasons["right arm samples: no /PSM1/measured_js message within 10 ms"] == 24
    assert any(w.startswith("right arm: 24 of its 600 samples (4.0%) were dropped (24 right arm samples: no "
                            "/PSM1/measured_js message within 10 ms)") for w in rec.warnings), rec.warnings


def test_a_gap_is_noted_and_breaks_the_motion(tmp_path, motion50):
    topics, written = _topics(motion50, topics=("measured_cp", "local/measured_cp", "measured_js"))
    for t in topics:  # 0.6 s (30 samples) of nothing, on every topic
        keep = ~((t.recv_ns >= t.recv_ns[0] + 4 * 10**9) & (t.recv_ns < t.recv_ns[0] + int(4.6e9)))
        t.stamp_ns, t.recv_ns, t.values = t.stamp_ns[keep], t.recv_ns[keep], t.values[keep]
    bagwrite.write_topics(tmp_path / "bag", topics)
    rec = logs.load(tmp_path / "bag")
    assert any("left arm: 1 gap longer than 10 samples (3.98–4.60 s)" in n for n in rec.notes), rec.notes
    for arm, traj in rec.arms.items():
        assert traj.breaks.tolist() == [200] and len(traj) == 570
        assert traj.durations().sum() == pytest.approx(569 * 0.02)  # the gap's 0.62 s is no sample's
        p = rec.placements[arm]
        r = replay.replay(traj, (p["x"], p["y"], np.radians(p["theta_deg"])), p["height_m"])
        assert np.isnan(r.velocity[199]).all() and not np.isnan(r.velocity[198]).any()  # no rate across it
        assert r.summary()["duration_s"] == pytest.approx(569 * 0.02)


def test_the_instrument_is_read_and_an_empty_one_drops_its_samples(tmp_path, motion50):
    lnd, prograsp = "LARGE_NEEDLE_DRIVER:400006[..]", "PROGRASP_FORCEPS:420093[..]"
    topics, written = _topics(motion50, tools={"left": [(0.0, lnd), (4.0, ""), (5.0, prograsp)], "right": lnd})
    bagwrite.write_topics(tmp_path / "bag", topics)
    rec = logs.load(tmp_path / "bag")
    assert rec.samples["left"] == (550, 600) and rec.samples["right"] == (600, 600)
    assert rec.drop_reasons == {"left arm samples: no instrument mounted (/PSM2/tool_type empty or ERROR)": 50}
    assert [name for _, name in rec.instruments["left"]] == [lnd, prograsp]
    assert rec.instruments["right"] == [(0.0, lnd)]
    assert rec.models["left"] == ArmModel.classic("400006") and rec.models["right"] == ArmModel.classic()
    assert any("left arm: the instrument changes mid-recording (at 5.0 s to PROGRASP" in w for w in rec.warnings)
    parts = logs.split(rec)
    assert [p.instruments["left"][0][1] for p in parts] == [lnd, prograsp]
    assert [len(p.arms["left"]) for p in parts] == [200, 350] and [len(p.arms["right"]) for p in parts] == [250, 350]
    # Each segment is scored with its own instrument, on the recording's arm.
    assert [p.models["left"] for p in parts] == [ArmModel.classic(), ArmModel.classic("420093")]
    assert any("left arm: this segment scored as Classic PSM + PROGRASP_FORCEPS 420093" in n for n in parts[1].notes)


def test_two_set_ups_split_into_segments_each_at_its_own_set_up(tmp_path, motion50, capsys):
    """The cart's arms pushed 3 cm and turned 10° after 6 s: two segments, each with its own
    set-up exactly, the half second the set-up joints (at 2 Hz) took to move in neither."""
    from app import cli

    arms, placements = motion50
    moved = {}
    for arm, (x, y, theta, z) in placements.items():
        where = np.tile([x, y, theta, z], (600, 1))
        where[300:, 0] += 0.03
        where[300:, 2] += np.radians(10.0)
        moved[arm] = where
    path = tmp_path / "bag"
    written = bagwrite.write(path, arms, moved, suj_rate_hz=2.0)
    rec = logs.load(path)
    assert any("2 set-ups; moved at" in w for w in rec.warnings)
    parts = logs.split(rec)
    assert len(parts) == 2 and [p.source for p in parts] == [f"{path} [set-up 1]", f"{path} [set-up 2]"]
    for arm in ("left", "right"):
        a, b = (p.placements[arm] for p in parts)
        assert (b["x"] - a["x"], b["y"] - a["y"]) == pytest.approx((0.03, 0.0), abs=1e-6)  # each set-up exact
        assert b["theta_deg"] - a["theta_deg"] == pytest.approx(10.0, abs=1e-6)
        t_in = np.concatenate([p.arms[arm].t for p in parts])
        left_out = np.setdiff1d(np.round(written[arm][1], 6), np.round(t_in, 6))
        assert 0 < len(left_out) <= 25 and np.all((left_out > 5.5) & (left_out < 6.0))  # the ramp, no more
        for p in parts:  # every sample where the set-up joints stood still replays exactly at its set-up
            q, t = written[arm]
            idx = np.searchsorted(t, p.arms[arm].t - 1e-9)
            still = np.abs(moved[arm][idx, 0] - moved[arm][idx[0], 0]) < 1e-12
            still &= (t[idx] < 5.5) | (t[idx] >= 6.0)
            pl = p.placements[arm]
            r = replay.replay(p.arms[arm], (pl["x"], pl["y"], np.radians(pl["theta_deg"])), pl["height_m"])
            assert still.mean() > 0.95
            np.testing.assert_allclose(r.q[still], q[idx][still], atol=1e-9)
    assert not any("remote centre moves" in w for p in parts for w in p.warnings)
    assert cli.main(["score", str(path), "--split-at-setup-change"]) == 0
    out = capsys.readouterr().out
    assert out.count("== ") == 2 and out.count("the recorded set-up") == 4


def test_the_dashboard_offers_each_set_up_as_a_recording_in_one_frame(tmp_path, motion50):
    """serve --split-at-setup-change: each set-up is a recording of its own, placed with the
    whole recording's transform, so their recorded set-ups compare."""
    from app.dashboard import state

    arms, placements = motion50
    moved = {arm: np.tile([x, y, theta, z], (600, 1)) for arm, (x, y, theta, z) in placements.items()}
    for where in moved.values():
        where[300:, 1] += 0.02
    bagwrite.write(tmp_path / "bag", arms, moved)
    session = state.Session([tmp_path / "bag"], split=True)
    assert session.names() == ["bag [set-up 1]", "bag [set-up 2]"]
    (a, height_a), (b, height_b) = (session.recorded_setup(n) for n in session.names())
    for arm in ("left", "right"):
        assert (b[arm][0] - a[arm][0], b[arm][1] - a[arm][1]) == pytest.approx((0.0, 0.02), abs=1e-6)
    whole = logs.load(tmp_path / "bag")
    for name in session.names():
        np.testing.assert_allclose(session.recording(name)[0].transform, whole.transform, atol=1e-12)


# --------------------------------------------------------------------------- arms and instruments


def _model_bag(tmp_path, arms, placements, model, tool=None, name="bag"):
    """A bag of the motion as an arm of ``model`` records it (joint values, local poses and the
    set-up joints), with ``tool_type`` where given."""
    topics, written = bagwrite.motion_topics(arms, placements, suj_rate_hz=5.0, models={a: model for a in arms},
                                             tools={a: tool for a in arms} if tool else None)
    bagwrite.write_topics(tmp_path / name, topics)
    return tmp_path / name, written


def _replayed(rec, arm, model):
    p = rec.placements[arm]
    return replay.replay(rec.arms[arm], (p["x"], p["y"], np.radians(p["theta_deg"])), p["height_m"], model=model)


def test_an_s_instrument_on_a_classic_arm_is_told_by_tool_type_and_by_its_motion(tmp_path, motion50):
    model = ArmModel.classic("420006")  # 5.08 cm more shaft than the 400006 the default models
    path, written = _model_bag(tmp_path, *motion50, model, tool="LARGE_NEEDLE_DRIVER:420006[12..]")
    rec = logs.load(path)
    assert rec.models == {"left": model, "right": model}
    assert any("left arm: scored as Classic PSM + LARGE_NEEDLE_DRIVER 420006 (tool_type" in n
               and "0.00 mm / 0.00° 99th percentile" in n for n in rec.notes), rec.notes
    assert not any("more than 1 mm" in w for w in rec.warnings), rec.warnings
    for arm, (q, _) in written.items():
        r = _replayed(rec, arm, rec.models[arm])
        assert r.reachable.all() and np.abs(r.q - q).max() < 1e-9
    # Without tool_type the geometry that fits the motion tells the instrument.
    untyped = logs.load(_model_bag(tmp_path, *motion50, model, name="untyped")[0])
    assert untyped.models["left"] == model
    assert any("the recorded motion fits an S/Si instrument (0.4670 m roll D, 9.1 mm wrist) on the Classic arm" in n
               for n in untyped.notes), untyped.notes
    # The user's 400006 wins, and the warning says what fits instead.
    forced = logs.load(path, arm_models={"left": ArmModel.classic(), "right": ArmModel.classic()})
    assert forced.models["left"] == ArmModel.classic()
    assert any("left arm: scored as Classic PSM + LARGE_NEEDLE_DRIVER 400006 (as given)" in w and "50.80 mm" in w
               and "fits an S/Si instrument (0.4670 m roll D, 9.1 mm wrist) on the Classic arm to 0.00 mm" in w
               and "--instrument 420006" in w for w in forced.warnings), forced.warnings


def test_an_si_arm_beyond_the_classic_limits_is_scored_and_replayed_as_an_si(tmp_path):
    from app import pattern
    from app.settings import Settings

    si = ArmModel.si()
    s = np.linspace(0.0, 1.0, 500)
    q = np.column_stack([2.2 * np.sin(2 * np.pi * s), 1.1 * np.sin(np.pi * s), 0.12 + 0.15 * np.sin(np.pi * s) ** 2,
                         0.3 * np.sin(6 * s), 0.4 * np.cos(5 * s), 0.3 * np.sin(4 * s)])
    placement = (-0.02, 0.03, np.radians(-30.0), 0.13)
    T = base_transform(np.array(placement[:3]), placement[3]) @ kin.fk(q, si)
    arms = {"left": Trajectory(s * 10.0, T[:, :3, 3], T[:, :3, :3])}
    path, written = _model_bag(tmp_path, arms, {"left": placement}, si, tool="LARGE_NEEDLE_DRIVER:420006[12..]")
    assert len(written["left"][0]) == 500
    rec = logs.load(path)
    assert rec.models == {"left": si}
    assert any("left arm: joint values beyond the Classic PSM's limits (yaw up to 2.200 rad" in n
               and "an Si arm" in n for n in rec.notes), rec.notes
    on_si = _replayed(rec, "left", si)
    assert on_si.reachable.all() and (on_si.total > 0).all() and np.abs(on_si.q - q).max() < 1e-9
    assert _replayed(rec, "left", ArmModel.classic()).reachable.mean() < 0.5  # the Classic cannot follow it
    # Scored on the Si model: the settings take it from the recording.
    settings = Settings(arm_models=rec.models)
    traj = rec.arms["left"]
    wp = pattern.analyze(traj.positions, traj.rotations, settings.workspace, durations=traj.durations())
    p = rec.placements["left"]
    at = np.array([[p["x"], p["y"], np.radians(p["theta_deg"])]])
    on_model = Scorer(wp, settings.replace(base_z=p["height_m"]), "left").reachability(at[0])
    on_classic = Scorer(wp, Settings(base_z=p["height_m"]), "left").reachability(at[0])
    assert on_model > on_classic
    # Read as a Classic arm, the motion is said not to be reachable on it.
    classic = logs.load(path, arm_models={"left": ArmModel.classic("420006")})
    assert any("beyond the Classic PSM's limits" in w and "not reachable on the Classic model" in w
               for w in classic.warnings), classic.warnings
