"""The README's picture of the 3D viewer: a predict viewer page opened in a real browser
(Debian's chromium driven by Playwright: `pip install playwright`, `apt-get install chromium`;
no browser download) and saved as a PNG of its window once the image has loaded.

    snappose3d predict snappose3d/assets/pose2sim_cam03_frame0.jpg --out runs/viewer_page
    python scripts/viewer_screenshot.py runs/viewer_page/pose2sim_cam03_frame0.html \
        docs/viewer/pose2sim_cam03_frame0.png
"""
from __future__ import annotations

import argparse
import shutil
from pathlib import Path

WINDOW = {"width": 1280, "height": 760}  # px: a laptop's browser window


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("page", type=Path, help="a viewer page written by snappose3d predict (<name>.html)")
    ap.add_argument("png", type=Path, help="the PNG to write")
    opts = ap.parse_args()
    if not opts.page.is_file():
        raise SystemExit(f"no viewer page at {opts.page}")
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        raise SystemExit("no chromium on PATH (Debian: apt-get install -y chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe)
        page = browser.new_page(viewport=WINDOW)
        page.goto(opts.page.resolve().as_uri())
        page.wait_for_function("document.body.dataset.image !== 'loading'")
        opts.png.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(opts.png))
        browser.close()
    print(f"wrote {opts.png}")


if __name__ == "__main__":
    main()
