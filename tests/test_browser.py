"""Real-browser tests: `baseplace serve` on a free port, driven by Playwright in Debian's Chromium.

Screenshots go to test-artifacts/. Without /usr/bin/chromium the tests skip, except in CI
(CI=true), where .ci/run installs it and a missing browser is a failure.
"""

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.grid import grid_bases
from app.resources import SAMPLE_LOGS
from tests.helpers import free_port

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parent.parent

ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = Path("/usr/bin/chromium")
PAGE_TIMEOUT_MS = 120_000  # Playwright's default is 30 s: clicks and screenshots beside a heavy job took longer

if not CHROMIUM.exists():
    if os.environ.get("CI") == "true":
        raise RuntimeError("CI needs Debian's chromium at /usr/bin/chromium (apt-get install -y chromium)")
    pytest.skip("Debian's chromium is not installed", allow_module_level=True)

playwright = pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, motion50):
    """serve --data DIR: a bag (its set-up joints at 5 Hz) and a log in DIR; beside DIR a secret,
    which a link in DIR points to."""
    import os

    from app import bagwrite

    root = tmp_path_factory.mktemp("lab")
    data, secret = root / "data", root / "secret"
    (data / "lab").mkdir(parents=True)
    secret.mkdir()
    (secret / "notes.csv").write_text("t,arm,x,y,z,qx,qy,qz,qw\n0,left,0,0,0,0,0,0,1\n")
    bagwrite.write(data / "lab" / "run", *motion50, suj_rate_hz=5.0)
    (data / "probe.csv.gz").write_bytes((SAMPLE_LOGS / "operator_a" / "test" / "peg_board_layout3.csv.gz").read_bytes())
    os.symlink(secret, data / "shared")
    return data


@pytest.fixture(scope="module")
def server_url(tmp_path_factory, data_dir):
    port = free_port()
    ARTIFACTS.mkdir(exist_ok=True)
    log_path = ARTIFACTS / "server.log"
    log_file = open(log_path, "w")  # a file, not a pipe: a full pipe would block the server
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--data", str(data_dir)],
                            cwd=tmp_path_factory.mktemp("elsewhere"),  # data comes from the package, not the cwd
                            stdout=log_file, stderr=subprocess.STDOUT, text=True)
    url = None
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        m = re.search(r"baseplace dashboard: (http://\S+)", log_path.read_text())
        if m:
            url = m.group(1)
            break
        time.sleep(0.2)
    if url is None:
        proc.kill()
        pytest.fail("server did not start:\n" + log_path.read_text())
    yield url
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
    log_file.close()


class SceneWatcher:
    """The scene as the browser receives it: viser's websocket frames, decoded.

    Frames are [8 bytes: msgpack size][8 bytes: zstd size][zstd msgpack][raw binary buffers];
    each message names the node it creates (it has props) or removes. ``nodes`` maps a
    node name to (message type, instance count for batched meshes and arrows).
    """

    def __init__(self):
        self.nodes: dict[str, tuple[str, int | None]] = {}
        self.positions: dict[str, tuple] = {}  # node name → last position / wxyz the browser was sent
        self.orientations: dict[str, tuple] = {}
        self.points: dict[str, np.ndarray] = {}  # arrows and line segments: node name → (n, 2, 3) float32
        self.texts: dict[str, str] = {}  # labels: node name → text

    def attach(self, page) -> None:
        page.on("websocket", lambda ws: ws.on("framereceived", self._on_frame))

    def _on_frame(self, payload) -> None:
        import msgspec
        import zstandard

        if isinstance(payload, str):
            return
        n_inner, n_zstd = int.from_bytes(payload[:8], "little"), int.from_bytes(payload[8:16], "little")
        data = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(payload[16:16 + n_zstd],
                                                                               max_output_size=n_inner))
        lengths = data["binaryBufferLengths"]
        starts, at = [], 16 + n_zstd  # the raw buffers follow, each 8-byte aligned
        for n in lengths:
            at += -at % 8
            starts.append(at)
            at += n
        for m in data["messages"]:
            if m["type"] == "RemoveSceneNodeMessage":
                self.nodes.pop(m["name"], None)
                self.points.pop(m["name"], None)
            elif m["type"] == "SetPositionMessage":
                self.positions[m["name"]] = tuple(m["position"])
            elif m["type"] == "SetOrientationMessage":
                self.orientations[m["name"]] = tuple(m["wxyz"])
            elif "name" in m and isinstance(m.get("props"), dict) and "virtual" in m:
                self.nodes[m["name"]] = (m["type"], self._instances(m["props"], lengths))
                if isinstance(m["props"].get("text"), str):
                    self.texts[m["name"]] = m["props"]["text"]
                ref = m["props"].get("points")
                if m["type"] in ("ArrowMessage", "LineSegmentsMessage") and isinstance(ref, dict):
                    i = ref["__binary_index"]
                    raw = payload[starts[i]:starts[i] + lengths[i]]
                    self.points[m["name"]] = np.frombuffer(raw, np.float32).reshape(-1, 2, 3)

    @staticmethod
    def _instances(props: dict, lengths) -> int | None:
        for key, nbytes in (("batched_positions", 12), ("points", 24)):  # float32 (n, 3) / (n, 2, 3)
            ref = props.get(key)
            if isinstance(ref, dict) and "__binary_index" in ref:
                return lengths[ref["__binary_index"]] // nbytes
        return None

    def count(self, name: str) -> int | None:
        return self.nodes[name][1] if name in self.nodes else None


@pytest.fixture(scope="module")
def scene_watcher():
    return SceneWatcher()


@pytest.fixture(scope="module")
def page(server_url, scene_watcher):
    ARTIFACTS.mkdir(exist_ok=True)
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=str(CHROMIUM),
            args=["--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"],
        )
        pg = browser.new_page(viewport={"width": 1500, "height": 950})
        # Every wait is for a state; a page rendering in software beside a heavy job takes its time.
        pg.set_default_timeout(PAGE_TIMEOUT_MS)
        scene_watcher.attach(pg)  # before the page opens its websocket
        pg.goto(server_url)
        yield pg
        browser.close()


def _until(page, condition, timeout_s: float = 30) -> bool:
    """Poll condition while Playwright delivers events (websocket frames) to the watcher."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if condition():
            return True
        page.wait_for_timeout(200)
    return condition()


def _scene_line(page) -> str:
    return page.get_by_text(re.compile(r"^Scene: ")).first.inner_text()


def _wait_text(page, pattern: str, timeout_s: float = 90):
    page.get_by_text(re.compile(pattern)).first.wait_for(timeout=timeout_s * 1000)


def _map_src(page, arm: str) -> str:
    """The blob URL of an arm's score-map image: it changes whenever the image does."""
    label = page.locator("p", has_text=re.compile(f"^{arm} arm$")).first
    return label.locator("xpath=following-sibling::div//img").first.get_attribute("src") or ""


def test_scene_has_robots_heat_map_and_arrows(page):
    _wait_text(page, r"Up to date")
    text = _scene_line(page)
    m = re.search(r"robots left, right · heat map (\d+) voxels · (\d+) orientation arrows", text)
    assert m and int(m.group(1)) > 20 and int(m.group(2)) > int(m.group(1))
    assert _map_src(page, "left") and _map_src(page, "right")
    # The server says so in its log too (what .ci/run's wheel check waits for).
    log = (ARTIFACTS / "server.log").read_text()
    assert re.search(r"first view up to date, \d+\.\d s after start: operator_a", log), log[-2000:]
    page.screenshot(path=str(ARTIFACTS / "dashboard_loaded.png"))


def _pixel(point, viewport) -> tuple[float, float]:
    """Where a world point [m] appears on a page of ``viewport`` from the dashboard's usual camera
    (the workspace centred on the origin): a pinhole of viser's default 50° vertical field."""
    from app.dashboard.server import CAMERA_AT_M, CAMERA_FROM_M
    from app.dashboard.setup_view import USUAL_FOV_RAD

    f = CAMERA_AT_M - CAMERA_FROM_M
    f = f / np.linalg.norm(f)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r = r / np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(point, dtype=float) - CAMERA_FROM_M
    w, h = viewport["width"], viewport["height"]
    t = np.tan(USUAL_FOV_RAD / 2) * (d @ f)
    return (1 + (d @ r) / (t * w / h)) / 2 * w, (1 - (d @ u) / t) / 2 * h


def test_clicking_a_voxel_shows_its_clusters(page):
    _wait_text(page, r"Up to date")
    # The default camera looks at the workspace from the same place every time: its centre's
    # pixel, and a few around it.
    cx, cy = _pixel(np.zeros(3), page.viewport_size)
    for x, y in [(cx, cy), (cx - 5, cy - 15), (cx + 5, cy + 15), (cx + 10, cy - 5), (cx - 10, cy + 5)]:
        page.mouse.click(x, y)
        try:
            _wait_text(page, r"^Voxel \d+ at", timeout_s=3)
            break
        except playwright.Error:
            continue
    text = page.get_by_text(re.compile(r"^Voxel \d+ at")).first.evaluate("e => e.closest('div').innerText")
    assert re.search(r"left arm: \d+ visits, \d+ clusters", text)
    assert re.search(r"\d+ samples, rotvec .*(JM \d\.\d\d|unreachable)", text)


def test_alpha_slider_changes_the_score_map(page):
    _wait_text(page, r"Up to date")
    before = _map_src(page, "left")
    row = page.get_by_text("α (unvisited weight)").first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]"
    )
    thumb = row.get_by_role("slider")
    thumb.focus()
    thumb.press("Home")  # drag to the extreme: α = 0
    assert thumb.get_attribute("aria-valuenow") == "0"
    deadline = time.time() + 60
    while time.time() < deadline and _map_src(page, "left") == before:
        time.sleep(0.3)
    assert _map_src(page, "left") != before, "the contour map did not change after moving α"
    _wait_text(page, r"Up to date")
    page.screenshot(path=str(ARTIFACTS / "dashboard_alpha.png"))


def _vector_input(page, label: str, index: int):
    row = page.get_by_text(label, exact=True).first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]"
    )
    return row.locator("input").nth(index)


def test_an_empty_workspace_leaves_no_stale_heat_map_in_the_browser(page, scene_watcher):
    _wait_text(page, r"Up to date")
    n_heat = int(re.search(r"heat map (\d+) voxels", _scene_line(page)).group(1))
    assert _until(page, lambda: scene_watcher.count("/pattern/heat") == n_heat > 20)
    assert scene_watcher.count("/pattern/arrows/shafts") == scene_watcher.count("/pattern/arrows/heads") > n_heat
    box = _vector_input(page, "Workspace centre [m]", 0)
    box.fill("0.3")  # no recorded pose inside the box
    box.press("Enter")
    _wait_text(page, r"heat map 0 voxels · 0 orientation arrows", timeout_s=60)
    assert _until(
        page, lambda: "/pattern/heat" not in scene_watcher.nodes and "/pattern/arrows" not in scene_watcher.nodes
    ), sorted(n for n in scene_watcher.nodes if n.startswith("/pattern"))
    _wait_text(page, r"No recorded pose lies inside the workspace box")
    page.screenshot(path=str(ARTIFACTS / "dashboard_empty_workspace.png"))
    box.fill("0")
    box.press("Enter")
    assert _until(page, lambda: scene_watcher.count("/pattern/heat") == n_heat, timeout_s=60)
    _wait_text(page, r"Up to date")


def test_optimise_shows_ghost_robots_and_fills_the_panel(page):
    from app.dashboard.views import ANSWER_ONLY

    _wait_text(page, r"Up to date")
    # The exact answer, without the surrogates: the same ghosts and panel in seconds (the
    # surrogates' own path through the dashboard is tests/test_dashboard.py's).
    _choose(page, "Budget", ANSWER_ONLY)
    page.get_by_role("button", name="Optimise").click()
    _wait_text(page, r"Optimum found", timeout_s=240)
    box = page.get_by_text(re.compile(r"left port: X -?\d+\.\d cm")).first.inner_text()
    assert "room" in box and "°" in box  # the recommendation's box, first in the panel
    page.get_by_text("Details", exact=True).first.click()  # the engineers' fold: each arm alone, the surrogates
    _wait_text(page, r"budget “answer only”")
    _wait_text(page, r"ghosts left, right", timeout_s=30)
    page.screenshot(path=str(ARTIFACTS / "dashboard_optimum.png"))


def test_export_downloads_the_result(page, tmp_path):
    import zipfile

    _wait_text(page, r"Optimum found", timeout_s=240)
    with page.expect_download(timeout=60_000) as info:
        page.get_by_role("button", name="Export result").click()
    path = tmp_path / "result.zip"
    info.value.save_as(path)
    names = set(zipfile.ZipFile(path).namelist())
    assert {"result.json", "report.html", "contour_left.png", "contour_right.png"} <= names
    # Printed from the browser, the report is its set-up sheet: one page, with the figure.
    zipfile.ZipFile(path).extract("report.html", tmp_path)
    sheet = page.context.browser.new_page()
    sheet.set_default_timeout(PAGE_TIMEOUT_MS)
    sheet.goto((tmp_path / "report.html").as_uri())
    assert sheet.get_by_text("Set-up sheet").is_visible() and sheet.get_by_text("Signature").is_visible()
    for fmt in ("A4", "Letter"):
        pdf = sheet.pdf(format=fmt)
        (ARTIFACTS / f"setup_sheet_{fmt}.pdf").write_bytes(pdf)
        assert len(re.findall(rb"/Type\s*/Page[^s]", pdf)) == 1, fmt
        assert re.search(rb"/Subtype\s*/Image", pdf), fmt
    sheet.close()


def test_a_browser_connecting_later_sees_the_same_state(page, server_url):
    ctx = page.context.browser.new_context(viewport={"width": 1500, "height": 950})
    late = ctx.new_page()
    late.set_default_timeout(PAGE_TIMEOUT_MS)
    late.goto(server_url)
    _wait_text(late, r"ghosts left, right", timeout_s=60)
    _wait_text(late, r"Recommendation for")
    first = _scene_line(page)
    assert _scene_line(late) == first
    late.screenshot(path=str(ARTIFACTS / "dashboard_second_client.png"))
    ctx.close()


def test_the_setup_view_shows_the_placement_from_above_and_leaves_it(page):
    _wait_text(page, r"ghosts left, right")
    page.get_by_role("button", name="Set-up view").click()
    _wait_text(page, r"set-up view, 3 labels")
    _wait_text(page, r"ports \d+\.\d cm apart")  # a label of the scene, drawn in the page
    page.screenshot(path=str(ARTIFACTS / "dashboard_setup_view.png"))
    page.get_by_role("button", name="Leave set-up view").click()
    assert _until(page, lambda: "set-up view" not in _scene_line(page), timeout_s=60)


def _exact_scores(arm: str, alpha: float, grid: int, base):
    """Sample operator_a at α, computed here, independently of the server: the best exact score
    on the grid³ of the arm's range, and the exact score at ``base`` (X [m], Y [m], Θ [rad])."""
    import numpy as np

    from app import logs, pattern, scoring
    from app.settings import Settings

    s = Settings()
    traj = logs.load(SAMPLE_LOGS / "operator_a" / "train").arm(arm)
    wp = pattern.analyze(traj.positions, traj.rotations, s.workspace)
    bases = np.vstack([grid_bases(s.ranges[arm], grid), np.asarray(base, float)[None]])
    total = scoring.score_bases(bases, wp.rep_positions, wp.rep_rotations, wp.rep_visited, alpha, s.base_z)
    return float(total[:-1].max()), float(total[-1])


def _choose(page, label: str, option: str) -> None:
    """Pick an option of one of viser's dropdowns (a Mantine select)."""
    row = page.get_by_text(label, exact=True).first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]"
    )
    row.locator("input").first.click()
    page.get_by_role("option", name=option, exact=True).click()


def _box_port(page, arm: str) -> tuple[float, float, float]:
    """X [cm], Y [cm], Θ [°] of an arm's port as the recommendation's box prints them."""
    text = page.get_by_text(re.compile(rf"{arm} port: X -?[\d.]+ cm")).first.inner_text()
    return tuple(float(v) for v in re.search(rf"{arm} port: X (-?[\d.]+) cm, Y (-?[\d.]+) cm, Θ (-?[\d.]+)°",
                                             text).groups())


def test_after_alpha_changes_the_box_the_set_up_view_and_the_export_agree_and_say_they_differ(
        page, scene_watcher, tmp_path):
    import json
    import zipfile

    _wait_text(page, r"Optimum for operator_a \(α = 0\.00,")  # optimised at α = 0 (the α test's)
    ports = {arm: _box_port(page, arm) for arm in ("left", "right")}

    def ghosts_at_box():  # the ghosts stand where the box says (to its rounding)
        pos = {arm: scene_watcher.positions.get(f"/ghosts/{arm}") for arm in ports}
        return all(p is not None and abs(p[0] * 100 - ports[a][0]) < 0.051 and abs(p[1] * 100 - ports[a][1]) < 0.051
                   for a, p in pos.items())

    assert _until(page, ghosts_at_box, timeout_s=30)
    thumb = _slider(page, "α (unvisited weight)")
    thumb.focus()
    thumb.press("End")
    assert thumb.get_attribute("aria-valuenow") == "1"
    # Every view of the recommendation says it is for α = 0, and it stays that one.
    _wait_text(page, r"Not for the settings on screen", timeout_s=60)
    _wait_text(page, r"α 0\.00 \(on screen: 1\.00\)")
    assert page.get_by_role("button", name="Place again").is_visible()
    assert {arm: _box_port(page, arm) for arm in ports} == ports and ghosts_at_box()
    page.get_by_role("button", name="Set-up view").click()
    _wait_text(page, r"set-up view, 4 labels")  # the ports, their separation, and that it is not current
    assert _until(page, lambda: all(f"/setup/label_{arm}" in scene_watcher.texts for arm in ports))
    for arm, (x, y, theta) in ports.items():
        label = scene_watcher.texts[f"/setup/label_{arm}"]
        assert f"X {x:.1f} cm  Y {y:.1f} cm" in label and f"Θ {theta:.1f}°" in label, label
    assert "α 0.00 (on screen: 1.00)" in scene_watcher.texts.get("/setup/stale", "")
    page.screenshot(path=str(ARTIFACTS / "dashboard_setup_view_stale.png"))
    page.get_by_role("button", name="Leave set-up view").click()
    with page.expect_download(timeout=60_000) as info:
        page.get_by_role("button", name="Export result").click()
    info.value.save_as(tmp_path / "result.zip")
    with zipfile.ZipFile(tmp_path / "result.zip") as z:
        result, sheet = json.loads(z.read("result.json")), z.read("report.html").decode()
    assert "α 0.00 (on screen: 1.00)" in result["notice"] and "on screen: 1.00" in sheet
    for arm, (x, y, theta) in ports.items():
        b = result["recommendation"]["bases"][arm]
        assert (round(b["x"] * 100, 1), round(b["y"] * 100, 1), round(b["theta_deg"], 1)) == (x, y, theta)
    thumb.focus()
    thumb.press("Home")  # back at the α it was computed for: current again
    assert _until(page, lambda: not page.get_by_text("Not for the settings on screen").count(), timeout_s=60)


def test_replay_plays_the_motion_and_pause_stops_it(page, scene_watcher):
    _wait_text(page, r"Up to date|Optimum found")  # replay needs no optimum: the test runs alone too
    page.get_by_text("Replay", exact=True).first.click()  # the folder starts collapsed
    time_slider = _slider(page, "Time [s]")
    # Before Play, the time slider spans the recording, and the timeline's x axis is seconds.
    assert _until(page, lambda: float(time_slider.get_attribute("aria-valuemax")) > 10.0, timeout_s=60)
    plot = page.locator(".uplot").first
    plot.scroll_into_view_if_needed()

    def time_at_middle() -> str:  # the plot redraws as the replays follow the view: hover it again each time
        box = plot.locator(".u-over").bounding_box()
        page.mouse.move(box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"])
        return plot.locator(".u-legend .u-series").first.locator(".u-value").inner_text().strip()

    assert _until(page, lambda: re.fullmatch(r"-?\d+(\.\d+)?", time_at_middle()) and float(time_at_middle()) > 1.0,
                  timeout_s=30), plot.locator(".u-legend").inner_text()  # seconds, not "12:05am", nor 0 … 1
    page.get_by_role("button", name="Play").click()
    link = "/robots/left/"

    def joint_frames():
        return {n: w for n, w in scene_watcher.orientations.items() if n.startswith(link)}

    assert _until(page, lambda: float(time_slider.get_attribute("aria-valuenow")) > 1.0, timeout_s=30)
    first = joint_frames()
    page.wait_for_timeout(600)
    assert _until(page, lambda: any(joint_frames().get(n) != w for n, w in first.items()), timeout_s=10), \
        "the robot's joints did not move while playing"
    assert page.locator(".uplot").count() >= 1  # the timeline plot
    page.screenshot(path=str(ARTIFACTS / "dashboard_replay.png"))
    page.get_by_role("button", name="Pause").click()
    # Paused once the playback thread says so: its last frame was sent before the label.
    page.get_by_role("button", name="Play").wait_for(timeout=60_000)
    _wait_text(page, r"Paused at")
    paused = time_slider.get_attribute("aria-valuenow")
    page.wait_for_timeout(1000)
    assert time_slider.get_attribute("aria-valuenow") == paused


def test_moving_one_port_onto_the_other_colours_the_arms_red(page, scene_watcher):
    _wait_text(page, r"Up to date|Optimum found")
    red = lambda: {n for n in scene_watcher.nodes if re.fullmatch(r"/clearance/robots/(left|right)/\d+", n)}  # noqa: E731
    thumb = _slider(page, "left Y [cm]")
    thumb.focus()
    thumb.press("Home")  # left port at y = -5 cm, 2 cm from the right one
    assert _until(page, lambda: len(red()) > 0, timeout_s=60), sorted(scene_watcher.nodes)[:40]
    _wait_text(page, r"ports 2\.0 cm apart ⚠", timeout_s=30)
    page.screenshot(path=str(ARTIFACTS / "dashboard_collision.png"))
    thumb.focus()
    thumb.press("End")  # and far away again: nothing red
    assert _until(page, lambda: not red(), timeout_s=60)


def _slider(page, label: str):
    row = page.get_by_text(label, exact=True).first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]"
    )
    return row.get_by_role("slider")


def test_impossible_workspace_gives_a_message_and_the_server_keeps_going(page):
    _wait_text(page, r"Up to date|Optimum found")
    for label, key in (("Voxel [m]", "Home"), ("Workspace x [m]", "End"), ("Workspace y [m]", "End")):
        thumb = _slider(page, label)
        thumb.focus()
        thumb.press(key)
        # Each heavy intermediate view has started (newer ones must cancel it), or the last is refused.
        _wait_text(page, r"^Updating operator_a|maximum is 100000", timeout_s=120)
    _wait_text(page, r"maximum is 100000", timeout_s=120)  # the notification and the status line
    assert page.get_by_text(re.compile(r"Showing the last good result")).count() >= 1
    assert "Traceback" not in page.content()
    page.screenshot(path=str(ARTIFACTS / "dashboard_error.png"))
    thumb = _slider(page, "Voxel [m]")
    thumb.focus()
    thumb.press("End")  # 5 cm voxels: a valid grid again
    _wait_text(page, r"Up to date", timeout_s=120)


def test_upload_of_a_bad_file_notifies_and_a_good_one_is_selected(page, tmp_path):
    bad = tmp_path / "broken.csv"
    bad.write_text("t,arm,x,y,z,qx,qy,qz,qw\n0,left,0,0,0,0,0,0,1\n0.1,left,0,0,zero,0,0,0,1\n")
    page.set_input_files("input[type=file]", str(bad))
    _wait_text(page, r"broken\.csv: line 3: non-numeric value in column 'z'", timeout_s=30)
    shot = tmp_path / "screenshot.png"
    shot.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(256))  # a file picked by mistake: said in plain words
    page.set_input_files("input[type=file]", str(shot))
    _wait_text(page, r"screenshot\.png: not a recording baseplace reads \(it is a PNG image\).*ROS bags", timeout_s=30)
    good = SAMPLE_LOGS / "operator_b" / "test" / "needle_threading_layout3.csv.gz"
    page.set_input_files("input[type=file]", str(good))
    _wait_text(page, r"Recording loaded", timeout_s=60)
    _wait_text(page, r"Up to date .*upload: needle_threading_layout3\.csv\.gz", timeout_s=120)
    recording = page.get_by_text("Recording", exact=True).first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]").locator("input").first
    assert "needle_threading_layout3" in recording.input_value()  # the upload is the recording shown
    assert "Traceback" not in page.content()
    page.screenshot(path=str(ARTIFACTS / "dashboard_upload.png"))


def test_a_second_upload_under_the_same_name_is_shown_at_once(page, scene_watcher, tmp_path):
    from app import logs

    first = logs.load(SAMPLE_LOGS / "operator_a" / "test" / "peg_board_layout3.csv.gz")
    few = {arm: logs.Trajectory(t.t[:150], t.positions[:150], t.rotations[:150]) for arm, t in first.arms.items()}
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    logs.write_baseplace_csv(tmp_path / "a" / "probe.csv", first.arms, comments=("frame: world",))
    logs.write_baseplace_csv(tmp_path / "b" / "probe.csv", few, comments=("frame: world",))
    page.set_input_files("input[type=file]", str(tmp_path / "a" / "probe.csv"))
    _wait_text(page, r"^Scene: upload: probe\.csv · ", timeout_s=120)
    _wait_text(page, r"Up to date .*: upload: probe\.csv$", timeout_s=60)
    n_first = int(re.search(r"heat map (\d+) voxels", _scene_line(page)).group(1))
    assert _until(page, lambda: scene_watcher.count("/pattern/heat") == n_first)
    page.set_input_files("input[type=file]", str(tmp_path / "b" / "probe.csv"))  # same name, other data
    _wait_text(page, r"^Scene: upload: probe\.csv \(2\) · ", timeout_s=120)
    _wait_text(page, r"Up to date .*: upload: probe\.csv \(2\)$", timeout_s=60)
    n_second = int(re.search(r"heat map (\d+) voxels", _scene_line(page)).group(1))
    assert n_second < n_first  # 150 samples visit fewer voxels than the whole recording
    assert _until(page, lambda: scene_watcher.count("/pattern/heat") == n_second)
    page.screenshot(path=str(ARTIFACTS / "dashboard_second_upload.png"))


def test_a_ros_bag_starts_at_its_recorded_set_up_and_optimise_draws_the_moves(page, scene_watcher):
    from app import logs
    from app.dashboard.views import ANSWER_ONLY

    bag = SAMPLE_LOGS / "rosbag" / "pick_place_setup" / "pick_place_setup.mcap"
    recorded = logs.load(bag).placements  # independently of the server: arm → x, y [m], theta_deg, height_m
    page.set_input_files("input[type=file]", str(bag))
    _wait_text(page, r"Up to date .*: upload: pick_place_setup\.mcap$", timeout_s=120)
    _wait_text(page, r"^Frame: exact \(setup joints\)")
    height = np.mean([r["height_m"] for r in recorded.values()])
    at = {f"/robots/{arm}": (r["x"], r["y"], height) for arm, r in recorded.items()}
    # The robots stand where the recording had them.
    assert _until(page, lambda: all(np.allclose(scene_watcher.positions.get(name, (np.nan,) * 3), xyz, atol=1e-6)
                                    for name, xyz in at.items())), {n: scene_watcher.positions.get(n) for n in at}
    _choose(page, "Budget", ANSWER_ONLY)
    page.get_by_role("button", name="Optimise").click()
    _wait_text(page, r"Recommendation for upload: pick_place_setup\.mcap", timeout_s=240)
    _wait_text(page, r"From your recorded set-up")
    lines = page.get_by_text(re.compile(r"^From your recorded set-up")).first.evaluate(
        "e => e.closest('div').parentElement.innerText")
    assert "left arm: the port moves" in lines and "right arm: the port moves" in lines, lines
    # One arrow per arm just above the ports, from the recorded port (a grey ring) to its ghost's.
    from app.dashboard.scene import MOVE_LIFT_M

    assert _until(page, lambda: "/moves" in scene_watcher.points and len(scene_watcher.points["/moves"]) == 2)
    segs = scene_watcher.points["/moves"]
    for k, arm in enumerate(("left", "right")):
        ghost = scene_watcher.positions[f"/ghosts/{arm}"]
        np.testing.assert_allclose(segs[k, 0, :2], (recorded[arm]["x"], recorded[arm]["y"]), atol=1e-6)
        np.testing.assert_allclose(segs[k, 1], np.add(ghost, (0.0, 0.0, MOVE_LIFT_M)), atol=1e-6)
        assert np.hypot(*(segs[k, 1, :2] - segs[k, 0, :2])) > 0.005  # the bag's set-up is deliberately off
        assert f"/recorded_ports/{arm}" in scene_watcher.nodes
    page.screenshot(path=str(ARTIFACTS / "dashboard_bag_moves.png"))
    # The export carries the move: result.json's recommendation and the sheet's words. The
    # optimisation's end first: until then Export writes the answer, and the ghosts may yet move.
    import json
    import zipfile

    _wait_text(page, r"Optimum found for upload: pick_place_setup\.mcap", timeout_s=240)

    with page.expect_download(timeout=60_000) as info:
        page.get_by_role("button", name="Export result").click()
    path = ARTIFACTS / "bag_result.zip"
    info.value.save_as(path)
    with zipfile.ZipFile(path) as z:
        result, sheet = json.loads(z.read("result.json")), z.read("report.html").decode()
    rec = result["recommendation"]
    assert set(rec["move"]) == {"left", "right"} and "notice" not in result
    for arm in ("left", "right"):
        assert rec["move"][arm]["from"]["x"] == pytest.approx(recorded[arm]["x"], abs=1e-9)
        to = rec["move"][arm]["to"]["x"]
        assert _until(page, lambda a=arm, x=to: abs(scene_watcher.positions[f"/ghosts/{a}"][0] - x) < 1e-6)
    import html

    for line in rec["instructions"]:
        assert html.escape(line) in sheet


def test_a_bag_opens_from_the_data_folder_through_the_picker(page, scene_watcher, data_dir):
    """serve --data: the picker lists what lies in DIR and nothing beside it, a bag opens from
    disk and the robots stand at its recorded set-up; a path typed out of DIR is refused."""
    from app import logs

    row = page.get_by_text(f"In {data_dir.name}/", exact=True).first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]")
    row.locator("input").first.click()
    listed = page.get_by_role("option").all_inner_texts()
    assert listed == ["lab/run/", "probe.csv.gz"], listed  # not the link out, not the secret
    page.get_by_role("option", name="lab/run/", exact=True).click()
    page.get_by_role("button", name="Open", exact=True).click()
    _wait_text(page, r"^Opened disk: lab/run\.$", timeout_s=120)
    _wait_text(page, r"Up to date .*: disk: lab/run$", timeout_s=120)
    recorded = logs.load(data_dir / "lab" / "run").placements
    height = np.mean([r["height_m"] for r in recorded.values()])
    at = {f"/robots/{arm}": (r["x"], r["y"], height) for arm, r in recorded.items()}
    assert _until(page, lambda: all(np.allclose(scene_watcher.positions.get(name, (np.nan,) * 3), xyz, atol=1e-6)
                                    for name, xyz in at.items()))
    path = page.get_by_text("Path in the folder", exact=True).first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]").locator("input").first
    for attempt, why in (("../secret/notes.csv", "'..' would lead out"),
                         ("shared/notes.csv", "it is a link that leads out")):
        path.fill(attempt)
        path.press("Enter")
        page.get_by_role("button", name="Open", exact=True).click()
        _wait_text(page, re.escape(f"{attempt}: refused, {why}"), timeout_s=60)
    assert "Traceback" not in page.content()
    page.screenshot(path=str(ARTIFACTS / "dashboard_data_folder.png"))
