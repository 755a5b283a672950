"""A new user's first minute: ``baseplace serve`` on the sample logs, opened in a real browser
(Debian's headless Chromium through Playwright), timed until the status says "Up to date".

Cold (empty numba and pattern caches, as on a fresh install), warm (the caches the cold run wrote), and
warm with the page opened only once the server is idle (what loading the page itself takes).
Prints, per run, the seconds from starting the server to its URL, and from opening the page
(at once) to the working pattern drawn and to "Up to date".

Run: python bench/bench_serve.py
"""

import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(label: str, cache: str, browser, settle_s: float = 0.0) -> None:
    port = _free_port()
    with tempfile.TemporaryDirectory() as cwd, open(Path(cwd) / "serve.log", "w+") as log:
        # numba's kernels and the working patterns (app.pattern_cache), both empty on the cold run
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(cache, "numba"),
                   BASEPLACE_CACHE_DIR=os.path.join(cache, "baseplace"),
                   PYTHONPATH=os.pathsep.join(filter(None, [str(Path(__file__).resolve().parent.parent),
                                                           os.environ.get("PYTHONPATH")])))
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port)], cwd=cwd, env=env,
                                stdout=log, stderr=subprocess.STDOUT, text=True)
        try:
            url = None
            while url is None:
                if proc.poll() is not None or time.perf_counter() - t0 > 300:
                    log.seek(0)
                    sys.exit(f"serve did not start:\n{log.read()}")
                log.seek(0)
                m = re.search(r"baseplace dashboard: (http://\S+)", log.read())
                url = m.group(1) if m else None
                time.sleep(0.05)
            t_url = time.perf_counter() - t0
            time.sleep(settle_s)
            page = browser.new_page()
            t1 = time.perf_counter()
            page.goto(url)
            page.get_by_text(re.compile(r"^Scene: .*heat map|working pattern drawn")).first.wait_for(timeout=300_000)
            t_pattern = time.perf_counter() - t1
            page.get_by_text(re.compile(r"^Up to date")).first.wait_for(timeout=300_000)
            t_done = time.perf_counter() - t1
            page.close()
        finally:
            proc.terminate()
            proc.wait(timeout=20)
    print(f"{label}: server URL after {t_url:.1f} s; from opening the page: working pattern drawn after "
          f"{t_pattern:.1f} s, 'Up to date' after {t_done:.1f} s ({t_url + t_done:.1f} s from the start)")


def main() -> None:
    with tempfile.TemporaryDirectory() as cache, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        run("cold (empty numba cache)", cache, browser)
        run("warm", cache, browser)
        # The page alone: opened once the server has long finished its first view.
        run("warm, page opened 10 s after the server", cache, browser, settle_s=10.0)
        browser.close()


if __name__ == "__main__":
    main()
