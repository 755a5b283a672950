"""Live-update latency of the dashboard: what follows each kind of control change, no browser.

Prints the time of the live view computation (both arms, exact 100 × 100 score maps and the
current scores) after an α change, a "what if" base change of one arm, a workspace change and move,
with the caches as the dashboard has them, the time to draw one score-map image, and the
clearance of both arms that its own worker computes after the view (the pair over the whole
recording and the maps' collision shading).

Then, with Debian's Chromium (skipped without it), a control's action while Replay plays with
4 pages connected: Pause and Play clicked on the first page, timed from the click to the
server carrying it out (the playback thread's toggle, in this process: the clicks come from
here too, so one clock), from the button's GUI event reaching the server to it carried out,
and to the change each page shows (the button's new label), median and worst of ACTIONS clicks,
with the frame rate the replay was paced to; then the same with one page. Also the first page's
frame interval before and during Replay (its own animation-frame clock).
Run: python bench/bench_dashboard.py
"""

import os
import re
import socket
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from app import scoring
from app.dashboard import figures, server, state

CHROMIUM = Path("/usr/bin/chromium")
CLIENTS = 4
ACTIONS = 10


def timed(session, view, label: str):
    calls = {"score_bases": 0, "score_poses": 0}
    wrapped = {name: getattr(scoring, name) for name in calls}

    def counting(name):
        def call(*args, **kwargs):
            calls[name] += 1
            return wrapped[name](*args, **kwargs)
        return call

    for name in calls:
        setattr(scoring, name, counting(name))
    try:
        t0 = time.perf_counter()
        res = session.compute_view(view, lambda: False, lambda s, f: None)
        dt = time.perf_counter() - t0
    finally:
        for name, fn in wrapped.items():
            setattr(scoring, name, fn)
    print(f"{label}: {dt:.3f} s ({calls['score_bases']} map scorings, {calls['score_poses']} base scorings)")
    return res


def main() -> None:
    # Patterns computed, not read from an earlier run's disk cache (app.pattern_cache): a box the user has not had.
    os.environ["BASEPLACE_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench-dashboard-")
    scoring.wait_for_kernels(kernels=state.DASHBOARD_KERNELS)  # as a served dashboard has them
    session = state.Session()
    view = state.default_view(session)
    timed(session, view, "first view (working patterns of both arms + maps)")
    timed(session, replace(view, alpha=0.2), "alpha change (both arms)")
    x, y, t = view.bases["left"]
    moved = replace(view, alpha=0.2, bases={**view.bases, "left": (x + 0.01, y, t)})
    timed(session, moved, "base change (one arm)")
    ws = replace(view, alpha=0.2, workspace_size=(0.22, 0.1, 0.1))
    res = timed(session, ws, "workspace change (both arms)")
    timed(session, replace(ws, workspace_center=(0.02, 0.0, 0.0)), "workspace moved 2 cm (both arms)")
    timed(session, replace(ws, voxel=0.005, workspace_size=(0.2, 0.1, 0.1)), "voxel 5 mm (both arms)")
    figures.contour_image(res.arms["left"], None, "left")  # first use loads fonts
    t0 = time.perf_counter()
    for _ in range(5):
        figures.contour_image(res.arms["left"], None, "left")
    print(f"one score-map image (matplotlib): {(time.perf_counter() - t0) / 5:.3f} s")
    for label, v in (("first view", view), ("after a base change of one arm", moved),
                     ("after an α change", replace(moved, alpha=0.7))):
        res = session.compute_view(v, lambda: False, lambda s, f: None)  # cached: the pair follows the view
        t0 = time.perf_counter()
        session.compute_pair((res, None), lambda: False, lambda s, f: None)
        print(f"clearance worker, {label}: {time.perf_counter() - t0:.3f} s")
    if CHROMIUM.exists():
        action_during_replay(session)
        action_during_replay(session, clients=1)  # one page per machine, as when each viewer has their own PC
    else:
        print(f"action during replay: skipped ({CHROMIUM} is not installed)")


def action_during_replay(session, clients: int = CLIENTS, actions: int = ACTIONS) -> None:
    from playwright.sync_api import sync_playwright

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    dash = server.Dashboard(session, port=port)
    done: list[float] = []  # when the playback thread carried out each toggle
    heard: list[float] = []  # when the button's GUI event reached the server (its handler ran)
    do_toggle, toggle = dash.replay._do_toggle, dash.replay.toggle
    dash.replay._do_toggle = lambda: (do_toggle(), done.append(time.perf_counter()))
    dash.replay.toggle = lambda: (heard.append(time.perf_counter()), toggle())
    sent: list[float] = []  # when each replay frame went out
    send = dash.replay.pacer.sent
    dash.replay.pacer.sent = lambda at: (sent.append(time.perf_counter()), send(at))
    try:
        assert dash.wait_idle(300)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=[
                "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking", "--no-first-run"])
            pages = []
            for _ in range(clients):
                page = browser.new_context(viewport={"width": 1500, "height": 950}).new_page()
                page.set_default_timeout(120_000)
                page.goto(f"http://127.0.0.1:{port}")
                page.get_by_text(re.compile("Up to date")).first.wait_for()
                page.get_by_text("Replay", exact=True).first.click()  # the folder starts collapsed
                pages.append(page)
            idle = _frame_interval_ms(pages[0])
            pages[0].get_by_role("button", name="Play").click()
            pages[0].get_by_role("button", name="Pause").wait_for()
            t_play = time.perf_counter()
            pages[0].wait_for_timeout(1500)
            playing = _frame_interval_ms(pages[0])
            frames = sum(t >= t_play for t in sent) / (time.perf_counter() - t_play)
            to_server, in_process, to_page, to_slowest = [], [], [], []
            for k in range(actions):
                pages[0].wait_for_timeout(1500)  # playing (or paused) a while, frames streaming to every page
                label = "Pause" if k % 2 == 0 else "Play"
                new = "Play" if label == "Pause" else "Pause"
                box = pages[0].get_by_role("button", name=label).bounding_box()
                n_done = len(done)
                # A click where the button is, as a hand does: no wait for the button to hold still.
                t0 = time.perf_counter()
                pages[0].mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
                seen = []
                for page in pages:
                    page.get_by_role("button", name=new).wait_for()
                    seen.append(time.perf_counter() - t0)
                while len(done) == n_done:
                    time.sleep(0.001)
                to_server.append(done[n_done] - t0)
                in_process.append(done[n_done] - heard[n_done])
                to_page.append(seen[0])
                to_slowest.append(max(seen))
            browser.close()
    finally:
        dash.stop()
    fmt = lambda v: f"{statistics.median(v):.3f} s (worst {max(v):.3f} s)"  # noqa: E731
    who = f"{clients} client{'s' if clients > 1 else ''}"
    print(f"action during replay ({who}): {fmt(to_server)}, click → carried out on the server; "
          f"{actions} Pause/Play clicks; {fmt(in_process)} from the GUI event to it carried out; replay at "
          f"{frames:.2g} frames/s while playing (paced to the pages)")
    print(f"action during replay ({who}), in the browser: {fmt(to_page)} click → the clicking page shows "
          f"it; {fmt(to_slowest)} → the slowest page shows it")
    print(f"first page's frame interval ({who}): {idle:.0f} ms before Play, {playing:.0f} ms playing "
          "(median over 3 s; software rendering)")


# The page's own clock: the median gap between animation frames over 3 s. 17 ms at 60 Hz when
# the page has nothing to do; longer when each frame goes to rendering (software WebGL) or JS.
_FRAMES_JS = """() => new Promise(done => { const t = [];
  const f = x => { t.push(x); if (t.length < 2 || x - t[0] < 3000) requestAnimationFrame(f); else done(t); };
  requestAnimationFrame(f); })"""


def _frame_interval_ms(page) -> float:
    t = page.evaluate(_FRAMES_JS)
    return float(statistics.median(b - a for a, b in zip(t, t[1:])))


if __name__ == "__main__":
    main()
