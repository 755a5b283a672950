"""The dashboard in-process, without a browser: what it draws is the current state.

A real Viser server runs on a free port; the scene is read off viser's own node registry
(the nodes every browser receives) and the GUI off its handles.
"""

import re
import threading
import time
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from app import capsules, clearance, live, resources
from app.dashboard import (
    export,
    frame_pacer,
    model_panel,
    recordings,
    replay_drawing,
    server,
    state,
    views,
)
from app.dashboard.viser_adapter import (
    FileTransferStartUpload,
    accept_unknown_clients,
    deliver,
    gui_props,
    gui_update,
    gui_uuid,
    node,
    scene_nodes,
    set_gui_value_silently,
    uploads_in_flight,
    urdf_of,
)
from tests.helpers import free_port

TINY = "tiny"  # conftest.tiny_budget
CART_ERROR = (1.0, 5.0)  # the default cart error [cm, °], as the Cart error control holds it


@pytest.fixture(scope="module")
def session():
    return state.Session()


@pytest.fixture(scope="module", autouse=True)
def _tiny(tiny_budget):
    assert tiny_budget == TINY


@pytest.fixture(scope="module")
def _served(session):
    """One dashboard for the module, and its controls' first values."""
    d = server.Dashboard(session, port=free_port())
    assert d.wait_idle(120)
    c, p = d.controls, d.clearance
    # The cart error off (the default is 1 cm, ±5°): the robust pair costs seconds per Optimise, and
    # only the tests of the recommendation's robust path (CART_ERROR) need it.
    c.g_robust.value = (0.0, 0.0)
    d.submit_view()  # the control is read at Optimise only: the view on screen takes it now
    assert d.wait_idle(120)
    inputs = [*c.live(), c.g_show_unvisited, c.g_show_arrows, c.g_budget, c.g_robust, c.g_robots_at, p.g_check,
              p.g_clearance,
              p.g_separation, *p.g_regions.values(), *d.models.g_type.values(), *d.models.g_tool.values()]
    yield d, [(h, h.value) for h in inputs]
    d.stop()


@pytest.fixture
def dash(_served):
    """The module's dashboard with every control back at its first value, idle: each test
    starts from the first view (an optimum of an earlier test may stay, as for a user)."""
    d, first = _served
    if d.replay.g_play.label == "Pause":
        d.replay.toggle()
    for h, value in first:
        h.value = value
    d.submit_view()  # the cart error is read at Optimise only: a test that set it leaves no trace
    assert d.wait_idle(120)
    assert d.last_result is not None and d.last_result.view == d.read_view()
    return d


def _nodes(d, prefix: str) -> set[str]:
    return {n for n in scene_nodes(d.server) if n.startswith(prefix)}


def _optimise(d, budget=TINY):
    d.controls.g_budget.value = budget
    d.submit_optimum()
    assert d.opt.wait_idle(120)
    assert d.optimum is not None, d.controls.g_status.content


def test_the_robots_links_are_sent_as_matte_colours_lit_without_an_environment_map(dash):
    import json
    import struct

    nodes = scene_nodes(dash.server)
    links = [h for n, h in nodes.items() if n.startswith("/robots/left/") and hasattr(gui_props(h), "glb_data")]
    assert len(links) >= 10  # every visual of the PSM
    colours = set()
    for h in links:
        glb = gui_props(h).glb_data
        gltf = json.loads(glb[20:20 + struct.unpack("<I", glb[12:16])[0]])  # the JSON chunk
        (material,) = gltf["materials"]
        pbr = material["pbrMetallicRoughness"]
        # glTF's default, for a mesh without a material, is fully metallic: black without the map.
        assert pbr["metallicFactor"] == 0.0 and pbr["roughnessFactor"] > 0.5
        colours.add(tuple(np.round(pbr["baseColorFactor"], 3)))
    assert len(colours) >= 2  # the URDF's own link colours, not one override
    assert "/lights/fill" in nodes


def test_the_orientation_arrows_start_at_the_representative_poses_along_their_tool_axes(dash):
    from app.dashboard import scene

    nodes = scene_nodes(dash.server)
    shafts, heads = nodes["/pattern/arrows/shafts"], nodes["/pattern/arrows/heads"]
    patterns = [av.pattern for av in dash.last_result.arms.values()]
    tails = np.concatenate([p.rep_positions[p.rep_visited] for p in patterns])
    axes = np.concatenate([p.rep_rotations[p.rep_visited][:, :, 2] for p in patterns])
    assert len(tails) > 20 and f"{len(tails)} orientation arrows" in dash.controls.g_scene.content

    def z_of(wxyz):  # the unit z axis each instance's rotation turns +z into
        w, x, y, z = np.asarray(wxyz, dtype=float).T
        return np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])

    np.testing.assert_allclose(shafts.batched_positions, tails, atol=1e-6)  # float32 on the wire
    np.testing.assert_allclose(z_of(shafts.batched_wxyzs), axes, atol=1e-5)
    np.testing.assert_allclose(z_of(heads.batched_wxyzs), axes, atol=1e-5)
    tips = heads.batched_positions + scene.ARROW_HEAD_M * z_of(heads.batched_wxyzs)
    length = np.linalg.norm(tips - tails, axis=1)
    voxel = patterns[0].workspace.voxel
    assert np.all((length > 0.35 * voxel - 1e-6) & (length < voxel + 1e-6))  # longer where more samples
    np.testing.assert_allclose(heads.batched_positions, tails + (length - scene.ARROW_HEAD_M)[:, None] * axes,
                               atol=1e-5)


@pytest.mark.slow
def test_an_empty_workspace_removes_the_heat_map_and_the_arrows(dash):
    assert {"/pattern/heat", "/pattern/arrows"} <= _nodes(dash, "/pattern")
    assert "<span>1</span>" in dash.controls.g_legend.content
    dash.controls.g_center.value = (0.3, 0.0, 0.0)  # no recorded pose inside the box
    assert dash.live.wait_idle(60)
    assert not {"/pattern/heat", "/pattern/arrows", "/pattern/arrows/shafts"} & _nodes(dash, "/pattern")
    assert "heat map 0 voxels · 0 orientation arrows" in dash.controls.g_scene.content
    assert "No recorded pose lies inside the workspace box" in dash.controls.g_legend.content
    dash.controls.g_center.value = (0.0, 0.0, 0.0)  # and back: drawn again
    assert dash.live.wait_idle(60)
    heat = node(dash.server, "/pattern/heat")
    drawn = int(re.search(r"heat map (\d+) voxels", dash.controls.g_scene.content).group(1))
    assert len(heat.batched_positions) == drawn > 20


def test_an_arm_that_is_not_shown_leaves_no_points_and_no_map(dash):
    dash.controls.g_arm.value = "left"
    assert dash.live.wait_idle(60)
    assert _nodes(dash, "/reach/") == {"/reach/left"}
    assert dash.controls.g_maps["left"].visible and not dash.controls.g_maps["right"].visible
    assert not dash.scene.robot_frames["right"].visible


def test_reading_the_controls_and_submitting_is_one_step(dash):
    """Two callbacks on two threads: the view submitted last must be the controls' last state."""
    submitted = []

    class FakeWorker:
        generation = 0

        def submit(self, view):
            submitted.append(view)
            return len(submitted)

    real_live, real_read = dash.live, dash.read_view
    dash.live = FakeWorker()
    first_read = threading.Event()

    def slow_read():
        view = real_read()
        if not first_read.is_set():  # the first reader is preempted after reading
            first_read.set()
            time.sleep(0.3)
        return view

    dash.read_view = slow_read
    try:
        set_gui_value_silently(dash.controls.g_alpha, 0.2)  # as viser sets it before running the callback
        a = threading.Thread(target=dash.submit_view)
        a.start()
        assert first_read.wait(5)
        set_gui_value_silently(dash.controls.g_alpha, 0.9)  # a second client moves the slider meanwhile
        b = threading.Thread(target=dash.submit_view)
        b.start()
        a.join()
        b.join()
    finally:
        dash.live, dash.read_view = real_live, real_read
    assert len(submitted) == 2
    assert submitted[-1].alpha == pytest.approx(0.9), [v.alpha for v in submitted]


def test_the_optimisation_owns_the_progress_bar_and_says_the_same_percentage(dash):
    class Idle:
        generation = 0
        busy = False

        def submit(self, request):
            return 1

    real = dash.opt
    dash.opt = Idle()  # an optimisation in flight, whose worker has not started yet
    try:
        dash.submit_optimum()
        dash._on_opt_progress(1, "left arm: exact grid", 0.63)
        dash._on_live_progress(7, "left: score map", 0.25)  # the live worker reports meanwhile
        dash._on_view(7, dash.last_result.view, dash.last_result)
        assert dash.controls.g_progress.value == pytest.approx(63.0)
        assert "exact grid — 63 %" in dash.controls.g_status.content
    finally:
        dash.opt = real
        dash._optimising = None


@pytest.mark.slow
def test_overall_progress_of_a_real_optimisation_is_one_rising_number(session):
    seen = []
    view = replace(state.default_view(session), arms=("left", "right"))
    session.compute_optimum((view, TINY), lambda: False, lambda label, f: seen.append((label, f)))
    fractions = [f for _, f in seen]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and fractions[-1] == pytest.approx(1.0)
    for arm in ("left", "right"):  # the arms run at the same time; each arm's stages all reported
        stages = [label for label, _ in seen if label.startswith(f"{arm} arm: ")]
        assert f"{arm} arm: exact grid" in stages and stages[-1] == f"{arm} arm: done"


@pytest.mark.slow
def test_ghosts_keep_the_optimum_settings_and_the_panel_says_when_the_view_differs(dash):
    _optimise(dash)
    opt = dash.optimum
    assert opt.recording == "operator_a" and "Optimum found for operator_a" in dash.controls.g_status.content
    assert dash.scene.ghost_frames["left"].visible
    z_opt = opt.settings.base_z
    assert dash.scene.ghost_frames["left"].position[2] == pytest.approx(z_opt)
    dash.controls.g_base_z.value = 0.2
    assert dash.live.wait_idle(60)
    assert dash.scene.robot_frames["left"].position[2] == pytest.approx(0.2)
    assert dash.scene.ghost_frames["left"].position[2] == pytest.approx(z_opt)  # not the view's height
    assert "Computed with base height 0.130 m (on screen: 0.200 m)" in dash.controls.g_optimum.content
    assert "ghosts show that optimum" in dash.controls.g_optimum.content


@pytest.mark.slow
def test_the_robust_control_gives_the_optimisation_its_cart_error(dash):
    dash.controls.g_robust.value = CART_ERROR
    _optimise(dash)
    assert (dash.optimum.settings.robust_radius, dash.optimum.settings.robust_theta_deg) == (0.01, 5.0)
    for arm, r in dash.optimum.arms.items():
        assert r.robust is not None and (r.robust.error.radius_m, r.robust.error.theta_deg) == (0.01, 5.0)
        assert r.robust.worst >= r.robust.nominal_worst
        assert r.robust.sentence(arm) in dash.controls.g_optimum.content
    robust_pair = dash.optimum.pair.robust  # both arms on screen: the pair robust to it too
    assert robust_pair is not None and robust_pair.error == dash.optimum.arms["left"].robust.error
    assert f"Both arms {robust_pair.sentence()}" in dash.controls.g_optimum.content


def test_the_weighting_control_weighs_the_live_scores_and_maps_by_time(dash):
    voxel = dash.last_result
    dash.controls.g_weighting.value = "time"
    assert dash.live.wait_idle(60)
    timed = dash.last_result
    assert timed.view.weighting == "time" and dash.read_view().settings().weighting == "time"
    for arm, av in timed.arms.items():
        w = av.pattern.weights("time")
        assert av.score == pytest.approx(float(np.where(av.pattern.rep_visited, 1.0, timed.view.alpha) * w
                                               @ av.parts.total), rel=1e-12)
        assert av.score != pytest.approx(voxel.arms[arm].score, rel=1e-6)
        assert not np.allclose(av.contour, voxel.arms[arm].contour)


@pytest.mark.slow
def test_the_arm_and_instrument_panel_rescores_and_redraws_each_arm(dash):
    from app.arm_model import ArmModel
    from app.dashboard.model_panel import instrument_label
    from app.dvrk_catalogue import find_instrument

    before = dash.last_result.arms["left"]
    m = dash.models
    m.g_type["left"].value = "Si"  # its instrument becomes the S/Si large needle driver, the Si's
    assert dash.wait_idle(120)
    res = dash.last_result
    assert res.view.model("left") == ArmModel.si() and res.view.model("right") == ArmModel.classic()
    assert res.view.settings().arm_model("left") == ArmModel.si()  # what Optimise and Export take
    assert res.arms["left"].score == pytest.approx(_exact_score(res, "left", ArmModel.si()), rel=1e-12)
    assert res.arms["left"].score != pytest.approx(before.score, rel=1e-6)  # the Si's joint ranges: other margins
    assert res.arms["right"].score == pytest.approx(_exact_score(res, "right", ArmModel.classic()), rel=1e-12)
    drawn = urdf_of(dash.scene.robots["left"])  # the robot drawn is the Si: its joint limits
    assert drawn.joint_map["outer_insertion"].limit.upper == pytest.approx(0.29)
    assert drawn.joint_map["outer_yaw"].limit.upper == pytest.approx(2.964)
    assert urdf_of(dash.scene.robots["right"]).joint_map["outer_insertion"].limit.upper == pytest.approx(0.24)
    assert "**left** Si PSM + LARGE_NEEDLE_DRIVER 420006" in m.g_status.content
    m.g_tool["left"].value = instrument_label(find_instrument("420194"))
    assert dash.wait_idle(120)
    assert dash.last_result.view.model("left") == ArmModel.si("420194")
    assert m.g_tool["left"].options == tuple(o for o in m.g_tool["left"].options if "(S/Si)" in o)  # the Si's only


@pytest.mark.slow
def test_the_labs_own_dvrk_files_uploaded_one_after_the_other_choose_the_arm(dash, monkeypatch):
    import json

    from app.arm_model import ArmModel

    said = []
    monkeypatch.setattr(dash, "notify", lambda title, body, error=False, client=None: said.append((body, error)))
    m, rows = dash.models, ArmModel.si("420194").to_dict()["rows"]
    arm_file = "// PSM_Si.json\n" + json.dumps({"DH": {"joints": rows[:3]}})
    tool_file = json.dumps({"DH": {"links": rows[3:]}, "jaw": {"qmin": -0.349066, "qmax": 1.39626}})
    m.add_file("left", "MEGA_NEEDLE_DRIVER_420194.json", tool_file.encode())
    assert said[-1] == ("left arm: MEGA_NEEDLE_DRIVER_420194.json read as the tool file; now upload the arm's "
                        "kinematic file", False)
    m.add_file("left", "PSM_Si.json", arm_file.encode())
    assert dash.wait_idle(120)
    got = dash.last_result.view.model("left")
    assert got.rows == ArmModel.si("420194").rows and got.instrument == "420194" and got.arm == "Si"
    assert got.source == "PSM_Si.json + MEGA_NEEDLE_DRIVER_420194.json"
    assert m.g_tool["left"].value == model_panel.FROM_FILES
    assert dash.last_result.arms["left"].score == pytest.approx(_exact_score(dash.last_result, "left", got), rel=1e-12)
    # A file that cannot be used is named, and nothing changes.
    for name, content, why in (("notes.txt", b"not json", "notes.txt: not JSON"),
                               ("scene.json", b'{"objects": []}', 'scene.json: no "DH" joints'),
                               ("snake.json", json.dumps({"DH": {"joints": rows[3:] + rows[4:]}}).encode(),
                                "5 wrist joints")):
        m.add_file("left", name, content)
        assert said[-1][1] and why in said[-1][0], said[-1]
    assert dash.wait_idle(60) and dash.last_result.view.model("left") == got


@pytest.mark.slow
def test_a_bag_sets_the_arm_and_instrument_it_says(dash, tmp_path, motion50):
    """A Classic arm with an S/Si large needle driver (tool_type says so): chosen, the panel shows
    it, the robots are drawn with the longer shaft and scored with it."""
    from app import bagwrite, robot
    from app.arm_model import ArmModel

    model = ArmModel.classic("420006")
    topics, _ = bagwrite.motion_topics(*motion50, suj_rate_hz=5.0, models={"left": model, "right": model},
                                       tools={"left": "LARGE_NEEDLE_DRIVER:420006[12..]",
                                              "right": "LARGE_NEEDLE_DRIVER:420006[12..]"})
    bagwrite.write_topics(tmp_path / "s_tools", topics)
    name, dropped = dash.session.add_from_disk(tmp_path / "s_tools", "s_tools")
    dash.recording_added(name, dropped)
    assert dash.wait_idle(120)
    res = dash.last_result
    assert res.view.recording == name and dict(res.view.arm_models) == {"left": model, "right": model}
    assert dash.models.g_tool["left"].value == "420006 LARGE_NEEDLE_DRIVER (S/Si)"
    assert dash.models.g_type["right"].value == "Classic"
    def shaft(urdf) -> float:
        return next(v for v in urdf.link_map["tool_main_link"].visuals if v.geometry.cylinder is not None
                    ).geometry.cylinder.length

    for arm in ("left", "right"):
        assert res.arms[arm].score == pytest.approx(_exact_score(res, arm, model), rel=1e-12)
        drawn = shaft(urdf_of(dash.scene.robots[arm]))
        assert drawn == pytest.approx(shaft(robot.load_urdf(model=model)), abs=1e-12)
        assert drawn - shaft(robot.load_urdf()) == pytest.approx(0.0508, abs=1e-9)  # the S/Si shaft is longer


def _exact_score(res, arm, model):
    """An arm's exact score at its base on screen, for a model, straight from app.scoring."""
    from app import scoring

    av = res.arms[arm]
    exact = scoring.score_poses(np.array([av.base[0], av.base[1], np.radians(av.base[2])]), av.pattern.rep_positions,
                                av.pattern.rep_rotations, res.view.base_z, model=model)
    return exact.final(av.pattern.rep_visited, res.view.alpha)


@pytest.mark.slow
def test_the_setup_view_labels_the_ghosts_ports_from_straight_above(dash):
    from types import SimpleNamespace

    from app.dashboard import setup_view

    _optimise(dash)
    ghosts = dict(dash.drawn_ghosts)
    assert set(ghosts) == {"left", "right"}
    dash.setup.toggle()
    try:
        assert {"/setup/label_left", "/setup/label_right", "/setup/heading_left", "/setup/separation"} <= \
            _nodes(dash, "/setup/")
        handles = scene_nodes(dash.server)
        for arm, g in ghosts.items():
            text = handles[f"/setup/label_{arm}"].text
            assert f"X {g.base.x * 100:.1f} cm  Y {g.base.y * 100:.1f} cm" in text
            assert f"Θ {g.base.theta_deg:.1f}°" in text
        sep = np.hypot(ghosts["left"].base.x - ghosts["right"].base.x, ghosts["left"].base.y - ghosts["right"].base.y)
        assert f"ports {sep * 100:.1f} cm apart" in handles["/setup/separation"].text
        assert "set-up view, 3 labels" in dash.controls.g_scene.content
        # No label covers another, a ghost's link (seen from above) or an arrow.

        boxes = dash.setup.boxes
        assert set(boxes) == {"/setup/label_left", "/setup/label_right", "/setup/separation"}
        names = sorted(boxes)
        for i, a in enumerate(names):
            w, h = setup_view.label_size(handles[a].text)
            x0, y0, x1, y1 = boxes[a]
            assert x1 - x0 >= w - 1e-12 and y1 - y0 >= h - 1e-12
            assert (handles[a].position[0], handles[a].position[1]) == pytest.approx(((x0 + x1) / 2, (y0 + y1) / 2))
            assert all(not setup_view.boxes_overlap(boxes[a], boxes[b]) for b in names[i + 1:])
        m = capsules.model()
        for g in ghosts.values():
            segs = m.segments(g.q[None], g.base.to_array(), g.base_z, tilt=g.tilt)[0]
            f = np.linspace(0, 1, 400)[None, :, None]
            pts = segs[:, None, 0, :2] * (1 - f) + segs[:, None, 1, :2] * f  # dense along every link's axis
            for x0, y0, x1, y1 in boxes.values():
                dx = np.maximum(np.maximum(x0 - pts[..., 0], 0), pts[..., 0] - x1)
                dy = np.maximum(np.maximum(y0 - pts[..., 1], 0), pts[..., 1] - y1)
                assert (np.hypot(dx, dy) >= m.radius[:, None] - 1e-3).all()  # within a mm of the check's sampling
        # The camera looks straight down on the ports and every label.
        page = SimpleNamespace(camera=SimpleNamespace())  # what a connected page's camera is set to
        dash.setup.point_camera(page)
        look_at = np.asarray(page.camera.look_at)
        look = look_at - np.asarray(page.camera.position)
        assert np.degrees(np.arccos(-look[2] / np.linalg.norm(look))) < 0.1  # straight down
        assert page.camera.fov == pytest.approx(setup_view.SETUP_FOV_RAD)
        # On a page of the default size, all of it in the part the GUI panel leaves free.
        w_px, h_px = setup_view.DEFAULT_PAGE_PX
        half = -look[2] * np.tan(setup_view.SETUP_FOV_RAD / 2)  # half the table's height in view
        m_per_px = 2 * half / h_px
        left, right = look_at[0] - half * w_px / h_px, look_at[0] + half * w_px / h_px - setup_view.PANEL_PX * m_per_px
        for x0, y0, x1, y1 in list(boxes.values()) + [(g.base.x, g.base.y) * 2 for g in ghosts.values()]:
            assert look_at[1] - half <= min(y0, y1) and max(y0, y1) <= look_at[1] + half
            assert left <= min(x0, x1) and max(x0, x1) <= right
    finally:
        dash.setup.toggle()
    assert not _nodes(dash, "/setup/") and "set-up view" not in dash.controls.g_scene.content


@pytest.mark.slow
def test_a_result_is_never_shown_as_another_recordings(dash):
    _optimise(dash)
    dash.controls.g_recording.value = "operator_b"
    assert dash.live.wait_idle(60)
    assert "Up to date" in dash.controls.g_status.content and "operator_b" in dash.controls.g_status.content
    assert not dash.scene.ghost_frames["left"].visible and not dash.scene.ghost_frames["right"].visible
    assert "Optimum for **operator_a**" in dash.controls.g_optimum.content
    assert "not the recording on screen" in dash.controls.g_optimum.content
    assert dash.controls.g_export.label == "Export result (operator_a)"
    assert export.export_filename(dash.optimum) == "baseplace_operator_a.zip"
    assert "Scene: operator_b" in dash.controls.g_scene.content


def test_an_oversized_upload_is_refused_when_announced(dash):
    uuid = gui_uuid(dash.controls.g_upload)
    msg = FileTransferStartUpload(source_component_uuid=uuid, transfer_uuid="t-big", filename="../../big.csv",
                                  mime_type="text/csv", part_count=25, size_bytes=25 * 2**20)
    ok = FileTransferStartUpload(source_component_uuid=uuid, transfer_uuid="t-ok", filename="fine.csv",
                                 mime_type="text/csv", part_count=1, size_bytes=1000)
    for m in (msg, ok):  # through viser's own dispatch: its handler, then ours
        deliver(dash.server, m)
    transfers = uploads_in_flight(dash.server)
    assert "t-big" not in transfers  # nothing of it will be buffered
    assert "t-ok" in transfers
    transfers.pop("t-ok")


def test_uploads_are_named_by_file_and_bounded(session):
    good = (resources.SAMPLE_LOGS / "operator_a" / "test" / "peg_board_layout3.csv.gz").read_bytes()
    other = (resources.SAMPLE_LOGS / "operator_c" / "test" / "peg_board_layout3.csv.gz").read_bytes()
    earlier = [n for n in session.names() if n.startswith(("upload:", "disk:"))]  # other tests' (the module's session)
    a, _ = session.add_upload("probe.csv.gz", good)
    b, _ = session.add_upload("probe.csv.gz", other)  # same name, different content
    assert a == "upload: probe.csv.gz" and b == "upload: probe.csv.gz (2)"
    ws = state.default_view(session).settings().workspace
    pa, pb = session.pattern(a, "left", ws), session.pattern(b, "left", ws)
    assert pa is not pb and not np.array_equal(pa.visit_counts, pb.visit_counts)
    c, _ = session.add_upload("../../etc/passwd.csv.gz", good)
    assert c == "upload: passwd.csv.gz"
    assert session.add_upload("C:\\Users\\me\\trial.csv.gz", good)[0] == "upload: trial.csv.gz"
    assert session.pattern(c, "left", ws) is pa  # the same content shares one cached pattern
    dropped = []
    for k in range(recordings.MAX_UPLOADS):
        dropped += session.add_upload(f"more{k}.csv.gz", good)[1]
    assert dropped[:len(earlier) + 2] == earlier + [a, b]
    uploads = [n for n in session.names() if n.startswith(("upload:", "disk:"))]
    assert len(uploads) == recordings.MAX_UPLOADS and a not in uploads
    with pytest.raises(ValueError, match="uploads beyond the last"):
        session.recording(a)
    # a name once used is never given to other content
    assert session.add_upload("probe.csv.gz", good)[0] == "upload: probe.csv.gz (3)"


@pytest.mark.slow
def test_the_recording_frame_control_places_the_data_and_says_how(dash):
    assert dash.controls.g_frame_note.content.startswith("Frame: world frame as marked")
    assert node(dash.server, "/frame/approach") is not None
    dash.controls.g_frame.value = "camera"  # wrong for these world-frame files: up = −z flips them over
    assert dash.live.wait_idle(60)
    assert "camera convention" in dash.controls.g_frame_note.content
    res = dash.last_result
    assert any("point upward" in w for w in res.warnings)
    assert any(key[1] == "camera" and "point upward" in key[2] for key in dash._warned)  # notified once
    tip, axis = res.approach["left"]
    assert axis[2] > 0  # the drawn mean approach arrow points up: visibly wrong
    assert dash.controls.g_up_axis.disabled
    dash.controls.g_frame.value = "custom"
    assert not dash.controls.g_up_axis.disabled
    dash.controls.g_up_axis.value = "-z"
    assert dash.live.wait_idle(60)
    assert dash.view.frame == "rotate:x=180,z=0" and "rotated by x=180,z=0" in dash.controls.g_frame_note.content
    dash.controls.g_frame.value = "auto"
    assert dash.live.wait_idle(60)
    assert "auto: estimated from the tool approach axes" in dash.controls.g_frame_note.content
    assert not dash.last_result.warnings
    _optimise(dash)
    assert dash.optimum.settings.frame == "auto"
    assert dash.optimum.provenance["frames"]["train"][0]["frame"] == "auto"
    dash.controls.g_frame.value = "as loaded"
    assert dash.live.wait_idle(60)
    assert "recording frame auto (on screen: as loaded)" in dash.controls.g_optimum.content


@pytest.mark.slow
def test_the_ghost_stays_at_the_recommendation_as_the_alpha_slider_moves(dash):
    _optimise(dash)
    dash.controls.g_arm.value = "left"  # one arm on screen: the recommendation's left port
    assert dash.live.wait_idle(60)
    opt, rec = dash.optimum.arms["left"], dash.optimum.recommendation
    assert opt.alpha == pytest.approx(0.5)
    # The ghost's tolerance is the recommendation's, in the panel.
    assert rec.tolerance["left"][0].sentence("left") in dash.controls.g_optimum.content
    placed = views.ghost_placements(dash.optimum, dash.view)
    assert views.ghost_tolerance(dash.optimum, placed) == {"left": rec.tolerance["left"]}
    with dash.draw_lock:
        dash.scene.draw_tolerance({"left": opt.tolerance})
        disk, rings = dash.scene.tolerance_nodes["left"]
        assert tuple(disk.position[:2]) == pytest.approx((opt.refined.x, opt.refined.y), abs=1e-6)
        assert np.linalg.norm(disk.vertices[1:, :2], axis=1) == pytest.approx(opt.tolerance[0].radius_m, rel=1e-6)
        assert len(rings.points) == 72 * len([t for t in opt.tolerance if t.radius_m > 0])
        dash.scene.draw_tolerance({})
        assert not dash.scene.tolerance_nodes
    b = rec.bases["left"]
    for alpha in (1.0, 0.2):
        dash.controls.g_alpha.value = alpha
        assert dash.live.wait_idle(60)
        pos, wxyz = dash.scene.ghost_frames["left"].position, dash.scene.ghost_frames["left"].wxyz
        assert pos[:2] == pytest.approx((b.x, b.y), abs=1e-9)
        assert np.degrees(2 * np.arctan2(wxyz[3], wxyz[0])) % 360 == pytest.approx(b.theta_deg % 360, abs=1e-6)
        g = opt.grid_optimum(alpha)  # each arm alone at this α: in the details only
        assert f"exact optimum at α = {alpha:.2f}: left X {g.x * 100:.1f} cm" in dash.controls.g_optimum.content
        assert f"α 0.50 (on screen: {alpha:.2f})" in dash.controls.g_recommendation.content


@pytest.mark.slow
def test_replay_plays_the_recorded_motion_on_both_arms_and_pauses(dash):
    r = dash.replay
    _optimise(dash)
    r.toggle()
    assert r.wait_idle(60)
    deadline = time.time() + 20
    while time.time() < deadline and r.time < 1.5:
        time.sleep(0.05)
    cur, opt = r.replays["left"]
    assert opt is not None  # the ghost follows the optimum's replay
    i = int(np.searchsorted(cur.t, r.time))
    before = (urdf_of(dash.scene.robots["left"]).cfg.copy(), urdf_of(dash.scene.ghosts["left"]).cfg.copy())
    time.sleep(0.5)
    after = (urdf_of(dash.scene.robots["left"]).cfg.copy(), urdf_of(dash.scene.ghosts["left"]).cfg.copy())
    assert not np.allclose(before[0], after[0]) and not np.allclose(before[1], after[1])
    assert r.fps >= 20 and r.g_time.value > 1.5
    assert i < len(cur.t)
    # Paced as for a slow page (a frame every 4 s), the clock runs on between frames (woken, as by
    # a page's answer): the pause still shows the paused moment, not the last frame's.
    r.pacer.interval_s = frame_pacer.MAX_INTERVAL_S
    deadline = time.time() + 20
    while time.time() < deadline and r.time < r.g_time.value + 0.2:
        r._wake.set()
        time.sleep(0.05)
    assert r.time >= r.g_time.value + 0.2
    r.toggle()  # pause
    assert r.wait_idle(30)
    paused_at = r.time
    time.sleep(0.4)
    assert r.time == paused_at and r.g_play.label == "Play"
    assert r.g_time.value == pytest.approx(paused_at, abs=1e-3)
    j = max(int(np.searchsorted(cur.t, paused_at, side="right")) - 1, 0)  # the last sample at or before it
    np.testing.assert_allclose(urdf_of(dash.scene.robots["left"]).cfg[:6], cur.q[j] if cur.reachable[j] else
                               urdf_of(dash.scene.robots["left"]).cfg[:6], atol=1e-12)
    assert {"/replay/path/left", "/replay/path/right"} <= _nodes(dash, "/replay/path/")
    r.jump_to_worst()
    assert r.wait_idle(30)
    worst = min((m["score"], m["t_s"]) for c, _ in r.replays.values() for m in c.worst_moments(k=1))
    assert r.time == pytest.approx(worst[1]) and "worst moment" in r.g_status.content


class _Page:
    """A connected page as the replay's pacer sees it: it answers the acknowledgement when let."""

    def __init__(self, client_id: int, fails: Exception | None = None):
        self.client_id, self.fails = client_id, fails
        self.local_storage = self
        self.asked, self.answer = threading.Event(), threading.Event()

    def get_item(self, key: str, timeout: float | None = None):
        assert key == frame_pacer.ACK_KEY
        self.asked.set()
        if self.fails is not None:
            raise self.fails
        if not self.answer.wait(timeout):
            raise TimeoutError(key)
        self.answer.clear()


class _Pages:
    def __init__(self, *pages):
        self.pages = pages

    def flush(self):
        pass

    def get_clients(self):
        return {p.client_id: p for p in self.pages}


def _frame(pacer, wake, pages, now, late_s=0.0):
    """One frame sent at now [s], every page answering late_s after it was asked; when it may go next."""
    wake.clear()
    pacer.sent(now[0])
    for p in pages:
        assert p.asked.wait(5)
        p.asked.clear()
    assert not pacer.ready(now[0] + 100.0)  # nothing goes out before every page has answered
    now[0] += late_s
    for p in pages:
        p.answer.set()
    assert wake.wait(5)  # the last answer wakes the playback thread
    return pacer.interval_s


def test_the_replay_sends_a_frame_only_once_every_page_has_taken_the_one_before():
    now = [0.0]
    wake = threading.Event()
    slow, quick = _Page(1), _Page(2)
    pacer = frame_pacer.FramePacer(_Pages(slow, quick), 10.0, wake, clock=lambda: now[0])
    assert pacer.ready(0.0) and pacer.interval_s == pytest.approx(0.1)
    # A page still busy with the last frame (it took 1 s to answer) halves the rate or so ...
    sent_at = now[0]
    assert _frame(pacer, wake, (slow, quick), now, late_s=1.0) == pytest.approx(0.1 * frame_pacer.SLOW_DOWN)
    assert pacer.last_ack_s == pytest.approx(1.0)
    assert pacer.ready(sent_at + pacer.interval_s) and not pacer.ready(sent_at + 0.1)
    for _ in range(3):
        _frame(pacer, wake, (slow, quick), now, late_s=2.0)
    assert pacer.interval_s == pytest.approx(0.1 * frame_pacer.SLOW_DOWN ** 4)
    for _ in range(4):  # ... up to a cap: a page that never keeps up still sees the motion
        _frame(pacer, wake, (slow, quick), now, late_s=5.0)
    assert pacer.interval_s == frame_pacer.MAX_INTERVAL_S
    # Prompt answers bring it back to the full rate, and no faster.
    for _ in range(40):
        _frame(pacer, wake, (slow, quick), now)
    assert pacer.interval_s == pytest.approx(0.1) and pacer.last_ack_s == pytest.approx(0.0, abs=1e-12)
    pacer.close()


def test_a_page_that_left_or_blocks_its_storage_never_holds_the_replay():
    now = [0.0]
    wake = threading.Event()
    gone = _Page(1, fails=RuntimeError("the client disconnected before returning a response"))
    pacer = frame_pacer.FramePacer(_Pages(gone), 30.0, wake, clock=lambda: now[0])
    pacer.sent(now[0])
    assert wake.wait(5) and pacer.ready(now[0] + pacer.interval_s)
    pacer = frame_pacer.FramePacer(_Pages(), 30.0, wake, clock=lambda: now[0])  # no page at all
    pacer.sent(now[0])
    assert pacer.ready(now[0] + 1 / 30) and pacer.wait_s(now[0]) == pytest.approx(1 / 30)
    pacer.close()


def _settled(d):
    """The view and then the clearance that follows it are both drawn."""
    assert d.wait_idle(60)


@pytest.mark.slow
def test_both_arms_show_their_clearance_and_overlapping_bases_turn_red(dash):
    _settled(dash)
    pv = dash.pair_view
    assert pv is not None and pv.view == dash.last_result.view and set(pv.maps) == {"left", "right"}
    said = clearance.closest_words(pv.summary)  # in words: an overlap is "overlap by", never a negative distance
    assert f"Over the training recording {said}" in dash.clearance.g_readout.content and "-" not in said.split("(")[0]
    assert {"/ports/left/region", "/ports/right/region", "/ports/left/separation"} <= _nodes(dash, "/ports/")
    for arm in ("left", "right"):  # the maps' shading: each arm's bases against the other at its base
        xs, ys, grid = pv.maps[arm]
        assert grid.shape == (len(ys), len(xs)) and np.isfinite(grid).all()
    # The left port onto the right one: the drawn arms overlap, and turn red.
    right = dash.view.bases["right"]
    dash.controls.g_base["left"][0].value, dash.controls.g_base["left"][1].value = right[0] * 100, -5.0  # [cm]
    _settled(dash)
    red = lambda: {n for n in _nodes(dash, "/clearance/robots/") if re.fullmatch(r"/clearance/robots/\w+/\d+", n)}  # noqa: E731
    assert red() and "/clearance/robots/closest" in _nodes(dash, "/clearance/")
    assert "ports 2.0 cm apart ⚠" in dash.clearance.g_readout.content
    summary = dash.pair_view.summary
    assert summary["min_clearance_m"] < 0 and summary["below_threshold_share"] > 0.5
    # Far apart again: nothing red.
    dash.controls.g_base["left"][1].value = 11.0
    dash.controls.g_base["right"][1].value = -11.0
    _settled(dash)
    assert not red() and "/clearance/robots/closest" not in _nodes(dash, "/clearance/")
    # The closest moment seeks the replay there.
    dash.clearance._show_closest()
    assert dash.replay.wait_idle(30)
    assert dash.replay.time == pytest.approx(dash.pair_view.summary["min_clearance_at_s"], abs=1e-6)


def test_a_malformed_port_region_is_named_and_a_good_one_is_used(dash):
    dash.clearance.g_regions["left"].value = "0, 0; 5, zero; 0, 5"
    assert dash.live.wait_idle(30)
    assert dash.view.port_regions == ()  # the bad text never reached a view
    assert "left port region '0, 0; 5, zero; 0, 5'" in dash.controls.g_status.content
    dash.clearance.g_regions["left"].value = "-10, -5; 6, -5; 6, 0"
    _settled(dash)
    assert dash.view.port_regions == (("left", ((-0.1, -0.05), (0.06, -0.05), (0.06, 0.0))),)
    v = dash.pair_view.settings.port_region("left").vertices
    np.testing.assert_allclose(v, [(-0.1, -0.05), (0.06, -0.05), (0.06, 0.0)])
    assert "outside its region" in dash.clearance.g_readout.content  # the centre base lies outside the triangle
    with pytest.raises(ValueError, match="each vertex is two numbers"):
        from app.dashboard.clearance_panel import parse_region
        parse_region("1, 2, 3; 4, 5; 6, 7")


@pytest.mark.slow
def test_after_alpha_changes_the_panel_the_set_up_view_and_the_export_agree_and_say_they_differ(dash):
    import io
    import json
    import zipfile

    from app import clearance

    dash.controls.g_robust.value = CART_ERROR
    _optimise(dash)
    opt = dash.optimum
    rec = opt.recommendation
    assert rec.kind == "robust pair" and rec.error is not None
    dash.controls.g_alpha.value = 0.9
    _settled(dash)
    again = dash.pair_view.optimum_pair  # the preview of placing it again, in the details only
    assert again is not None and again.feasible
    s = opt.settings.replace(alpha=0.9)
    rec_d = dash.session.placed(opt.recording, opt.view.frame).train
    rep = clearance.pair_replay(rec_d.arm("left"), rec_d.arm("right"), again.bases["left"], again.bases["right"],
                                s.base_z)
    assert rep.distance.distance.min() >= s.clearance
    # The ghosts, the box, the Set-up view and the export: one recommendation, the α = 0.5 one …
    for arm in ("left", "right"):
        b = rec.bases[arm]
        assert dash.scene.ghost_frames[arm].position[:2] == pytest.approx((b.x, b.y), abs=1e-9)
    box = dash.controls.g_recommendation.content
    assert all(f"X {b.x * 100:.1f} cm, Y {b.y * 100:.1f} cm" in box for b in rec.bases.values())
    # … and each says the controls differ.
    assert "Not for the settings on screen" in box and "α 0.50 (on screen: 0.90)" in box
    assert dash.controls.g_place_again.visible
    dash.setup.toggle()
    try:
        labels = [node(dash.server, f"/setup/label_{arm}").text for arm in ("left", "right")]
        for arm, text in zip(("left", "right"), labels):
            b = rec.bases[arm]
            assert f"X {b.x * 100:.1f} cm  Y {b.y * 100:.1f} cm" in text
        stale = node(dash.server, "/setup/stale").text
        assert "NOT FOR THE SETTINGS ON SCREEN" in stale and "α 0.50 (on screen: 0.90)" in stale
        assert not dash.scene.robot_frames["left"].visible and not dash.scene.pattern_frames[0].visible
    finally:
        dash.setup.toggle()
    assert dash.scene.robot_frames["left"].visible and dash.scene.pattern_frames[0].visible
    with zipfile.ZipFile(io.BytesIO(export.export_zip(opt, dash.read_view()))) as z:
        result, page = json.loads(z.read("result.json")), z.read("report.html").decode()
    assert "α 0.50 (on screen: 0.90)" in result["notice"] and "on screen: 0.90" in page
    for arm, b in result["recommendation"]["bases"].items():
        assert (b["x"], b["y"]) == pytest.approx((rec.bases[arm].x, rec.bases[arm].y), abs=1e-12)
    # Back at the α it was computed for: current again, nothing to say.
    dash.controls.g_alpha.value = 0.5
    _settled(dash)
    assert "Not for the settings on screen" not in dash.controls.g_recommendation.content
    assert not dash.controls.g_place_again.visible and not export.export_notice(opt, dash.read_view())


@pytest.fixture
def compile_held(monkeypatch):
    """The kernels as on a first run after install: not ready until the test releases them."""
    from app import scoring

    held = scoring._Compiler()
    held.thread = threading.current_thread()  # nothing starts a compile
    monkeypatch.setattr(scoring, "_compiler", held)

    def release():
        for ready in held.ready.values():
            ready.set()

    yield release
    release()


def test_the_first_view_draws_the_pattern_while_the_kernels_compile(session, compile_held):
    from app import scoring

    d = server.Dashboard(session, port=free_port())
    try:
        deadline = time.monotonic() + 120
        while scoring.COMPILE_NOTE not in d.controls.g_status.content and time.monotonic() < deadline:
            time.sleep(0.05)
        # The robots, the heat map and the arrows are drawn; no score has been computed.
        assert scoring.COMPILE_NOTE in d.controls.g_status.content, d.controls.g_status.content
        assert {"/pattern/heat", "/pattern/arrows"} <= _nodes(d, "/pattern")
        assert d.scene.heat is not None and len(d.scene.heat.batched_positions) > 20
        assert d.last_result is None and not _nodes(d, "/reach/")
        assert "working pattern drawn" in d.controls.g_scene.content
        compile_held()
        assert d.live.wait_idle(120)
        assert d.controls.g_status.content.startswith("Up to date"), d.controls.g_status.content
        assert d.last_result is not None and _nodes(d, "/reach/")
    finally:
        d.stop()


@pytest.mark.slow
def test_an_optimisation_shows_the_exact_answer_while_the_surrogates_run(dash, monkeypatch):
    from app import optimize

    release, started = threading.Event(), threading.Event()
    real = optimize.optimize_arms

    def held(*args, **kwargs):  # the surrogate stage waits until the answer has been checked
        started.set()
        assert release.wait(120)
        return real(*args, **kwargs)

    monkeypatch.setattr(optimize, "optimize_arms", held)
    dash.controls.g_budget.value = TINY
    dash.submit_optimum()
    try:
        assert started.wait(120), dash.controls.g_status.content
        opt = dash.optimum
        assert opt is not None and not opt.complete and not any(r.surrogates for r in opt.arms.values())
        assert "the exact answer is shown" in dash.controls.g_status.content
        assert "⏳ The exact answer" in dash.controls.g_optimum.content
        assert all(dash.scene.ghost_frames[arm].visible for arm in opt.arms)
        for arm, r in opt.arms.items():
            if opt.pair is None or not opt.pair.feasible:
                g = dash.drawn_ghosts[arm].base
                assert (g.x, g.y) == pytest.approx((r.refined.x, r.refined.y))
        assert not dash.controls.g_export.disabled  # the answer can be exported already
    finally:
        release.set()
    assert dash.opt.wait_idle(120)
    assert dash.optimum.complete and all(r.surrogates for r in dash.optimum.arms.values())
    assert "Optimum found" in dash.controls.g_status.content and "⏳" not in dash.controls.g_optimum.content


@pytest.mark.slow
def test_a_redraw_only_draws_what_the_workers_computed(dash, monkeypatch):
    """No IK, scoring, replay or clearance in a redraw: the ghosts' poses and the contacts come
    from the workers, and the ghost stands in the optimum's ranked pose scored from its base."""
    from app import clearance, maps, move, pair, pipeline, replay, scoring
    from app import kinematics as kin

    _optimise(dash)
    dash.controls.g_pose_rank.value = 2
    assert dash.wait_idle(60)
    opt, view = dash.optimum, dash.last_result.view
    assert view.pose_rank == 2
    expected = {}
    for arm, g in dash.drawn_ghosts.items():
        wp = opt.patterns[arm]
        parts = scoring.score_poses(g.base.to_array(), wp.rep_positions, wp.rep_rotations, g.base_z)
        expected[arm] = live.shown_pose(wp, parts, 2)[0]
    assert set(expected) == {"left", "right"}

    called = []  # the panels draw on viser's and the replay's threads too: record, then raise

    def computing(name):
        def computed(*args, **kwargs):
            called.append(name)
            raise AssertionError(f"{name} computed in a redraw")
        return computed

    for module, names in ((scoring, ("score_poses", "score_bases")), (kin, ("ik",)), (replay, ("replay",)),
                          (clearance, ("contacts", "pair_replay", "flagged", "align")),
                          (live, ("pose_scores", "posed", "pair_clearance", "arm_contacts", "port_checks", "pair_at",
                                  "replays", "replay_contacts")),
                          (maps, ("score_map", "contour")), (pair, ("collision_map", "optimize_pair")),
                          (pipeline, ("optimize",)), (move, ("setup_moves",)),
                          (dash.session, ("pattern", "compute_view", "compute_pair", "compute_optimum"))):
        for name in names:
            monkeypatch.setattr(module, name, computing(name))
    dash.redraw()
    for arm in ("left", "right"):
        assert dash.scene.ghost_frames[arm].visible
        np.testing.assert_allclose(urdf_of(dash.scene.ghosts[arm]).cfg[:6], expected[arm], atol=1e-12)
        np.testing.assert_allclose(urdf_of(dash.scene.robots[arm]).cfg[:6], dash.last_result.arms[arm].q, atol=1e-12)
    assert dash.pair_view is not None and dash.pair_view.view == view
    assert "Clearance as drawn" in dash.clearance.g_readout.content
    # Every panel: the Set-up view, the clearance readout, the replay stepping through its frames.
    dash.setup.toggle()
    try:
        dash.redraw()
        assert dash.setup.on and "set-up view" in dash.controls.g_scene.content
    finally:
        dash.setup.toggle()
    dash.redraw()
    r = dash.replay
    assert r.wait_idle(30)
    cur, _ = r.replays["left"]
    for t in (cur.t[0], cur.t[len(cur.t) // 2], cur.t[-1]):
        r.seek(float(t))
        assert r.wait_idle(30)
    assert called == [], called


def test_a_bad_number_typed_into_any_box_is_refused_restored_and_never_computed(dash, caplog, monkeypatch):
    """As a browser sends it (viser's own message dispatch): −1e9, 1e9, NaN, text, empty and just
    outside each bound, into every number control. None reaches a view; each control is back
    at its last good value; the log holds one-line warnings and no traceback."""
    import logging

    handles = [*dash.controls.numbers(), *dash.clearance.numbers()]
    submitted = []
    real_submit = dash.live.submit
    dash.live.submit = lambda view: submitted.append(view) or real_submit(view)
    # A page that typed it: viser runs the callbacks of a known client only.
    accept_unknown_clients(monkeypatch, dash.server)

    def send(h, value):
        deliver(dash.server, gui_update(h, value))

    def restored(h, good) -> bool:  # the callbacks run on viser's thread pool: wait for their effect
        deadline = time.monotonic() + 30
        while h.value != good and time.monotonic() < deadline:
            time.sleep(0.01)
        return h.value == good

    caplog.set_level(logging.INFO)
    reached = 0  # bad values that reached the server's callbacks
    try:
        for h in handles:
            good = h.value
            n = len(good) if isinstance(good, tuple) else 0
            lo = h.min[0] if n else h.min
            hi = h.max[0] if n else h.max
            step = getattr(h, "step", None) or 0.01
            for bad in (-1e9, 1e9, float("nan"), lo - step, hi + step, "abc", ""):
                value = (bad,) + tuple(good[1:]) if n else bad
                try:
                    send(h, value)
                    reached += 1
                except ValueError:  # viser cannot cast it to the control's type (text, NaN to int): nothing changes
                    pass
                assert restored(h, good), (h.label, bad, h.value)
                assert dash.wait_idle(60)
        assert dash.wait_idle(60)
    finally:
        dash.live.submit = real_submit
    assert submitted == [] or all(v == dash.view for v in submitted)  # only restorations, at the good values
    refused = [r for r in caplog.records if "refused" in r.getMessage()]
    assert len(refused) == reached >= 5 * len(handles) - 1  # each refused, said once
    assert not [r for r in caplog.records if r.exc_info], [r.getMessage() for r in caplog.records if r.exc_info]


@pytest.mark.slow
def test_a_bag_opens_from_the_data_folder_and_nothing_outside_it(tmp_path, motion50):
    """serve --data: the bag is listed, opens from disk with its progress, and the robots start at
    its recorded set-up; a path out of the folder is refused and nothing changes."""
    from app import bagwrite
    from app.datafolder import DataFolder

    data, secret = tmp_path / "data", tmp_path / "secret"
    data.mkdir()
    secret.mkdir()
    (secret / "s.csv").write_text("t,arm,x,y,z,qx,qy,qz,qw\n")
    bagwrite.write(data / "lab_bag", *motion50, suj_rate_hz=5.0)
    d = server.Dashboard(state.Session(), port=free_port(), data=DataFolder(data))
    try:
        assert d.wait_idle(120)
        p = d.data
        assert p.g_pick.options == ("lab_bag/",) and p.g_path.value == "lab_bag/"
        seen = []
        real = d.session.add_from_disk
        d.session.add_from_disk = lambda path, name, progress: real(
            path, name, progress=lambda f: seen.append(f) or progress(f))
        p.worker.submit((p.g_path.value, None))
        assert d.wait_idle(120)
        assert p.g_status.content == "Opened disk: lab_bag." and p.g_progress.value == 100.0
        assert seen and seen[-1] == 1.0 and seen == sorted(seen)
        assert d.controls.g_recording.value == "disk: lab_bag" and d.controls.g_robots_at.value == "recorded set-up"
        rec = d.session.recording("disk: lab_bag")[0]
        assert rec.samples == {"left": (600, 600), "right": (600, 600)} and rec.frame == "exact"
        names = d.session.names()
        for attempt in ("../secret/s.csv", str(secret / "s.csv")):
            p.worker.submit((attempt, None))
            assert d.wait_idle(60)
            assert p.g_status.content.startswith(f"⚠ {attempt}: refused") and d.session.names() == names
        assert str(data) in d.open_instead() and "Open from the data folder" in d.open_instead()
    finally:
        d.stop()


def test_the_replay_path_never_bridges_a_break_and_a_gap_holds_the_arm(dash):
    """operator_a's training folder is nine recordings laid end to end: its path is drawn in
    nine pieces, never across from one recording's end to the next's start; inside a gap of a
    recording the arm is where it last was, and the play hint says so."""
    r = dash.replay
    r.seek(1e9)  # to the end: the whole path
    assert r.wait_idle(60)
    traj = r._trajectory("left")
    assert len(traj.breaks) == 8
    segs = node(dash.server, "/replay/path/left").points  # (k, 2, 3) float32
    sample = lambda p: cKDTree(traj.positions).query(p)[1]  # noqa: E731  (each end's recorded sample)
    piece = np.searchsorted(traj.breaks, np.column_stack([sample(segs[:, 0]), sample(segs[:, 1])]), side="right")
    assert len(segs) > 100 and np.all(piece[:, 0] == piece[:, 1])  # each segment within one recording
    cur, _ = r.replays["left"]
    gapped = replace(cur, breaks=np.array([100]))
    mid = 0.5 * (cur.t[99] + cur.t[100])
    assert replay_drawing.gaps_at({"left": (gapped, None)}, mid) == {"left": (cur.t[99], cur.t[100])}
    assert replay_drawing.gaps_at({"left": (gapped, None)}, cur.t[50]) == {}
    r.seek(mid)
    assert r.wait_idle(30)
    drawn = urdf_of(dash.scene.robots["left"]).cfg[:6]
    np.testing.assert_allclose(drawn, cur.q[99] if cur.reachable[99] else drawn, atol=1e-12)


def test_the_timeline_shows_both_arms_in_seconds_with_bands_as_the_text_says_before_play(dash):
    """Before Play: the time slider spans the recording, the timeline's x axis is seconds (not
    uPlot's dates), both arms are on it, and each arm's band averages to the near-limit share
    that the status text gives."""
    r = dash.replay
    assert r.g_play.label == "Play" and dash.wait_idle(60)
    cur = r.replays["left"][0]
    assert r.g_time.min == pytest.approx(cur.t[0]) and r.g_time.max == pytest.approx(cur.t[-1])
    assert r.g_timeline.scales["x"]["time"] is False
    labels = [sr["label"] for sr in r.g_timeline.series]
    assert {"left here", "right here", "left near a limit", "right near a limit"} <= set(labels)
    t = np.asarray(r.g_timeline.data[0])
    assert t[0] >= cur.t[0] and t[-1] <= cur.t[-1] and np.all(np.diff(t) > 0)  # seconds of the recording
    for arm in ("left", "right"):
        band = np.asarray(r.g_timeline.data[labels.index(f"{arm} near a limit")])
        said = float(re.search(rf"\*\*{arm}\*\*: near a limit ([\d.]+)% of the time", r.g_status.content).group(1))
        assert said > 0 and 100 * band.mean() == pytest.approx(said, abs=0.15), arm  # the text rounds to 0.1 %
        assert 100 * band.mean() == pytest.approx(100 * r.replays[arm][0].summary()["near_limit_share"], abs=0.05)


def test_notifications_close_by_themselves_and_never_stack_up(dash):
    class Notice:
        def __init__(self, page, title, options):
            self.page, self.title, self.options = page, title, options

        def remove(self):
            self.page.open.discard(self)

    class Page:
        client_id = 10_001

        def __init__(self):
            self.open = set()

        def add_notification(self, title, body, **options):
            n = Notice(self, title, options)
            self.open.add(n)
            return n

    page = Page()
    for k in range(5):
        dash.notify(f"notice {k}", "body", error=k % 2 == 1, client=page)
    assert sorted(n.title for n in page.open) == ["notice 2", "notice 3", "notice 4"]  # the oldest closed
    assert all(n.options["auto_close_seconds"] == (server.ERROR_NOTICE_S if n.title == "notice 3" else
                                                   server.NOTICE_S) for n in page.open)
    dash.notify("notice 3", "body", error=True, client=page)  # the same again: it replaces itself
    assert sorted(n.title for n in page.open) == ["notice 2", "notice 3", "notice 4"]
    dash._on_disconnect(page)
    assert page.client_id not in dash._notices
