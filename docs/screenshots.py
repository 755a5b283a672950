"""The README's screenshots, taken as a user sees the dashboard: `baseplace serve` on the sample
logs in headless Chromium (Debian's, /usr/bin/chromium), 1500 × 950.

    python docs/screenshots.py [--out static] [--budget quick] [--only si]

Writes dashboard.png (the first view, up to date), recommendation.png (after Optimise with the
"answer only" budget: the recommendation's box and its ghosts) and setup_view.png (the Set-up
view of that recommendation), and prints how long each state took to reach; and si_arm.png
(`serve --arm-type left=si --instrument right=420006`: the left arm a dVRK-Si PSM with the S/Si
large needle driver, the right a Classic PSM with that instrument's longer shaft, the Arm and
instrument panel open).
"""

from __future__ import annotations

import argparse
import contextlib
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
TIMEOUT_MS = 300_000


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _served(*options: str):
    """`baseplace serve` with options, on a free port, for the block: yields its URL."""
    log = Path(tempfile.mkdtemp()) / "server.log"
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), *options],
                            stdout=log.open("w"), stderr=subprocess.STDOUT, cwd=tempfile.gettempdir())
    try:
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None:
            m = re.search(r"baseplace dashboard: (http://\S+)", log.read_text())
            if m:
                break
            time.sleep(0.2)
        else:
            raise SystemExit("the server did not start:\n" + log.read_text())
        yield m.group(1)
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def main() -> None:
    from playwright.sync_api import sync_playwright

    from app.dashboard.views import ANSWER_ONLY, BUDGETS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("static"))
    ap.add_argument("--budget", default=ANSWER_ONLY, help="the Optimise budget (the start of its name will do)")
    ap.add_argument("--only", choices=("si",), default=None, help="only si_arm.png")
    args = ap.parse_args()
    budget = next((b for b in BUDGETS if b.startswith(args.budget)), None)
    if budget is None:
        raise SystemExit(f"no budget {args.budget!r}: {', '.join(BUDGETS)}")
    args.out.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--enable-unsafe-swiftshader"])
        if args.only is None:
            _main_views(browser, args.out, budget)
        _si_view(browser, args.out)
        browser.close()


def _open(browser, url: str):
    """A page at url, up to date, viser's own notice of software WebGL (headless Chromium renders
    so) closed: it is not part of the dashboard. Returns (page, wait(pattern))."""
    page = browser.new_page(viewport={"width": 1500, "height": 950})
    page.set_default_timeout(TIMEOUT_MS)
    t0 = time.perf_counter()
    page.goto(url)
    wait = lambda pattern: page.get_by_text(re.compile(pattern)).first.wait_for()  # noqa: E731
    wait(r"^Up to date")
    toast = page.get_by_text("Software WebGL rendering detected")
    if toast.count():
        toast.first.locator("xpath=ancestor::div[contains(@class,'mantine-Notification-root')][1]") \
            .get_by_role("button").first.click()
    print(f"first view up to date: {time.perf_counter() - t0:.1f} s after the page opened")
    return page, wait


def _si_view(browser, out: Path) -> None:
    with _served("--arm-type", "left=si", "--instrument", "right=420006") as url:
        page, wait = _open(browser, url)
        page.get_by_text("Arm and instrument", exact=True).first.click()
        wait(r"Scored for:")
        page.wait_for_timeout(1000)  # the folder's opening animation: then its last line is where it stays
        page.get_by_text(re.compile(r"Scored for:")).first.scroll_into_view_if_needed()
        page.wait_for_timeout(2500)
        page.screenshot(path=str(out / "si_arm.png"))
        page.close()
    print(f"wrote {out / 'si_arm.png'}")


def _main_views(browser, out: Path, budget: str) -> None:
    with _served() as url:
        page, wait = _open(browser, url)
        page.wait_for_timeout(1500)  # the last frames of the scene
        page.screenshot(path=str(out / "dashboard.png"))
        row = page.get_by_text("Budget", exact=True).first.locator(
            "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]")
        row.locator("input").first.click()
        page.get_by_role("option", name=budget, exact=True).click()
        t1 = time.perf_counter()
        page.get_by_role("button", name="Optimise").click()
        wait(r"left port: X")
        print(f"Optimise ({budget}): the first answer in the box after {time.perf_counter() - t1:.1f} s")
        wait(r"Place both arms here: every constraint holds with the cart")
        print(f"Optimise ({budget}): the recommendation (robust pair) after {time.perf_counter() - t1:.1f} s")
        wait(r"Optimum found")
        print(f"Optimise ({budget}): 'Optimum found' after {time.perf_counter() - t1:.1f} s")
        page.get_by_text(re.compile(r"left port: X")).first.scroll_into_view_if_needed()
        page.wait_for_timeout(1500)
        page.screenshot(path=str(out / "recommendation.png"))
        page.get_by_role("button", name="Set-up view").click()
        wait(r"set-up view, 3 labels")
        page.wait_for_timeout(2500)
        page.screenshot(path=str(out / "setup_view.png"))
        page.close()
    print(f"wrote {', '.join(str(out / n) for n in ('dashboard.png', 'recommendation.png', 'setup_view.png'))}")


if __name__ == "__main__":
    main()
