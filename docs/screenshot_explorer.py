"""Take the README's explorer screenshot (docs/images/explorer.png) in headless Chromium.

Run: ``python docs/screenshot_explorer.py [DESIGN] [--out docs/images/explorer.png]``. Needs Debian's
``chromium`` and playwright (the test extras).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("design", nargs="?", default="trefoil-lamp")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "images" / "explorer.png"))
    parser.add_argument("--size", default="1280x760")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    from playwright.sync_api import sync_playwright

    from ctubes.explorer import start

    server = start(args.design, out_dir=tempfile.mkdtemp(prefix="ctubes-shot-"))
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS, headless=True)
            page = browser.new_page(viewport={"width": width, "height": height})
            page.goto(server.url)
            page.wait_for_selector(".ctubes-revision", timeout=60_000)
            page.wait_for_timeout(2500)
            # viser warns about software WebGL (no GPU here); that toast is not part of the explorer
            for close in page.locator(".mantine-Notification-root button").all():
                close.click()
            page.wait_for_timeout(800)
            page.screenshot(path=args.out)
            browser.close()
    finally:
        server.stop()
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
