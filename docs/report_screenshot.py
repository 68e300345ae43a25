"""The README's picture of a report in a browser: the verdict table and a failing check's
figure (left) beside that check's worst seed in Rerun's web viewer (right), both taken in
headless Chromium from a report served by `python -m harness view`.

    python docs/report_screenshot.py REPORT_DIR docs/figures/report-browser.png [CHECK] [SECONDS]

CHECK is the section id of a failing check (default check-03), SECONDS how long the viewer
gets before the shot (default 60: it draws after ~20-40 s under SwiftShader and plays the
episode once). Needs chromium and the browser extra (pip install -e '.[browser]').
"""

import os
import signal
import subprocess
import sys
import tempfile
import time

from PIL import Image
from playwright.sync_api import sync_playwright

FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]


def main(report: str, out: str, check: str = "check-03", seconds: float = 60.0) -> None:
    server = subprocess.Popen([sys.executable, "-m", "harness", "view", report, "--port", "0"],
                              stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONUNBUFFERED": "1"})
    server.stdout.readline()
    url = server.stdout.readline().strip()
    scratch = tempfile.mkdtemp(prefix="report-screenshot-")
    try:
        with sync_playwright() as api:
            browser = api.chromium.launch_persistent_context(
                os.path.join(scratch, "profile"), executable_path="/usr/bin/chromium",
                headless=True, args=FLAGS, viewport={"width": 1000, "height": 800})
            page = browser.new_page()
            page.goto(url)
            page.wait_for_load_state("load")
            parts = []
            for index, selector in enumerate(["h1", "#verdicts", f"#{check} h2",
                                              f"#{check} img"]):
                path = os.path.join(scratch, f"part{index}.png")
                page.locator(selector).screenshot(path=path)
                parts.append(Image.open(path))
            link = page.locator(f"#{check} a.web-viewer").first.get_attribute("href")
            page.set_viewport_size({"width": 1280, "height": 800})
            page.goto(url.rsplit("/", 1)[0] + f"/{link}?renderer=webgl")
            time.sleep(seconds)
            viewer = os.path.join(scratch, "viewer.png")
            page.screenshot(path=viewer)
            browser.close()
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=30)
    height = max(800, 10 + sum(p.height + 12 for p in parts))
    left = Image.new("RGB", (max(p.width for p in parts) + 20, height), "white")
    y = 10
    for part in parts:
        left.paste(part, (10, y))
        y += part.height + 12
    right = Image.open(viewer)
    both = Image.new("RGB", (left.width + right.width + 10, height), "white")
    both.paste(left, (0, 0))
    both.paste(right, (left.width + 10, 0))
    small = both.resize((both.width * 6 // 10, both.height * 6 // 10), Image.LANCZOS)
    small.quantize(colors=256).save(out, optimize=True)  # a palette PNG: a third of the size
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], *sys.argv[3:4], *map(float, sys.argv[4:5]))
