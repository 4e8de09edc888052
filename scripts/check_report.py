"""Load an rmib HTML report in headless Chromium: every image must decode, no console errors; screenshot.

    python scripts/check_report.py runs/latest/report/index.html [--screenshot shot.png]

Needs `pip install playwright` and a Chromium: Playwright's own (`python -m playwright install chromium`)
or a system one (Debian `chromium` / `chromium-headless-shell`, found on PATH or via $RMIB_CHROMIUM).
Exit code 0 when the page is fine, 1 with the problems listed, 77 when no browser is available.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

CANDIDATES = ("chromium-headless-shell", "chromium", "chromium-browser", "google-chrome")


def find_browser() -> str | None:
    """A system Chromium executable, or None (Playwright's bundled one is tried by `check` itself)."""
    env = os.environ.get("RMIB_CHROMIUM")
    if env and Path(env).exists():
        return env
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def _launch(p):
    exe = find_browser()
    try:
        return p.chromium.launch(**({"executable_path": exe} if exe else {}), args=["--no-sandbox"])
    except Exception as exc:  # noqa: BLE001
        raise RuntimeError(f"no usable Chromium ({exc.__class__.__name__}: {str(exc).splitlines()[0]})") from None


def check(html_path: str | Path, screenshot: str | Path | None = None, width: int = 1200) -> dict:
    """{'images': [(src, naturalWidth, naturalHeight)], 'broken': [...], 'errors': [...], 'sections': [...]}."""
    from playwright.sync_api import sync_playwright

    url = Path(html_path).resolve().as_uri()
    with sync_playwright() as p:
        browser = _launch(p)
        try:
            page = browser.new_page(viewport={"width": width, "height": 900})
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url, wait_until="load")
            images = page.evaluate("Array.from(document.images).map(i => [i.getAttribute('src').slice(0, 80), "
                                   "i.naturalWidth, i.naturalHeight, i.complete])")
            sections = page.evaluate("Array.from(document.querySelectorAll('h2')).map(h => h.textContent)")
            if screenshot:
                page.screenshot(path=str(screenshot), full_page=True)
        finally:
            browser.close()
    broken = [src for src, w, h, done in images if not done or w == 0 or h == 0]
    return {"images": [tuple(i[:3]) for i in images], "broken": broken, "errors": errors, "sections": sections}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("html")
    ap.add_argument("--screenshot", default=None)
    a = ap.parse_args(argv)
    try:
        import playwright  # noqa: F401
    except ImportError:
        print("check_report: playwright is not installed (pip install playwright)", file=sys.stderr)
        return 77
    try:
        r = check(a.html, a.screenshot)
    except RuntimeError as exc:
        print(f"check_report: {exc}", file=sys.stderr)
        return 77
    print(f"{len(r['images'])} images, {len(r['broken'])} broken, {len(r['errors'])} console errors; "
          f"sections: {', '.join(r['sections'])}")
    for b in r["broken"]:
        print(f"  broken image: {b}")
    for e in r["errors"]:
        print(f"  console error: {e}")
    return 1 if r["broken"] or r["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
