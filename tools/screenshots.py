"""Screenshots of each step of the phone page at 390 x 844 CSS pixels, for docs/service.md.

Usage (from the repository root, with Debian's chromium and the test extras)::

    python tools/screenshots.py [--out docs/img/service] [--quick]

It starts ``svbrdf serve`` on a free loopback port with a temporary data
folder, opens the page in headless Chromium in the phone profile of the
browser tests, with the real towel pair (tests/data/real/flash_pair_towel) as
the fake camera and a browser that can fire the flash, and walks the two-shot
flow on the real ``twoshot`` method: default options (about 2.5 minutes on 2
busy cores), or ``--quick`` for the browser tests' quick options. The server,
the fake camera and the page helpers are those of the browser tests
(tests/web/conftest.py), so the pictures show what the tests check.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # tests/web is the package "web" (tests/ has no __init__.py)
sys.path.insert(0, str(REPO))

from web.conftest import (  # noqa: E402
    CHROMIUM, CHROMIUM_FLAGS, FLASH_CONTROL_JS, NO_CAMERA_JS, TOWEL, Api, open_page, serve, shoot_live,
    with_job_options, write_towel_video)

QUICK_TWOSHOT = {"working_side": 400, "refine": False, "photometric": False, "initial_iterations": 3,
                 "final_iterations": 2, "match_iterations": 2}
JOB_TIMEOUT_MS = 600_000


def shoot(page, out, name, *, full_page=False):
    """Save a screenshot of the page as ``out/name.png``."""
    path = out / f"{name}.png"
    page.screenshot(path=str(path), full_page=full_page, animations="disabled", caret="hide")
    print(f"wrote {path.relative_to(REPO) if path.is_relative_to(REPO) else path}")


def walk(browser, server, out, *, options):
    """The two-shot flow from the live (fake) camera; one screenshot per step."""
    page = open_page(browser, server, device_scale_factor=1)
    page.set_default_timeout(JOB_TIMEOUT_MS)
    page.add_init_script(FLASH_CONTROL_JS)
    if options:
        with_job_options(page, options)
    page.goto("/")
    page.wait_for_selector(".choice[data-method='twoshot'] input:checked")
    shoot(page, out, "1-method")
    page.click("#start")
    for role, step in (("flash", 2), ("noflash", 4)):
        page.wait_for_function(f"window.svbrdf.role === '{role}' && !document.getElementById('shutter').disabled"
                               " && document.getElementById('video').videoWidth > 0")
        page.evaluate("window.dispatchEvent(Object.assign(new Event('deviceorientation'), {beta: 2, gamma: -1}))")
        page.wait_for_timeout(300)
        shoot(page, out, f"{step}-camera-{role}")
        shoot_live(page, role)
        page.wait_for_selector("#review-checks li:not(.pending)")
        shoot(page, out, f"{step + 1}-review-{role}")
        page.click("#accept")
    page.wait_for_function("document.getElementById('job-stage').textContent.includes('left')"
                           " || document.getElementById('job-bar').value >= 0.3")
    shoot(page, out, "6-progress")
    page.wait_for_function("document.body.dataset.step === 'result' && window.svbrdf.viewer"
                           " && window.svbrdf.viewer.frame > 0")
    page.wait_for_function("[...document.querySelectorAll('#maps img')].every(i => i.complete && i.naturalWidth > 0)")
    shoot(page, out, "7-result", full_page=True)
    if page.is_visible("#confidence-toggle"):
        page.check("#show-confidence")
        page.wait_for_timeout(300)
        shoot(page, out, "8-result-confidence")
    page.click("#again")
    page.wait_for_selector("#recent-list a")
    shoot(page, out, "9-recent-captures")
    page.context.close()


def no_camera(browser, server, out):
    """The flash step where the page has no camera: one button, the camera app."""
    page = open_page(browser, server, device_scale_factor=1)
    page.add_init_script(NO_CAMERA_JS)
    page.goto("/")
    page.wait_for_selector(".choice input:checked")
    page.click("#start")
    page.wait_for_selector("#camera-app.primary")
    shoot(page, out, "10-no-camera")
    page.context.close()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "img" / "service", help="folder for the PNGs")
    parser.add_argument("--quick", action="store_true", help="the browser tests' quick two-shot options")
    args = parser.parse_args(argv)
    if CHROMIUM is None:
        parser.error("needs Debian's chromium (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        video = write_towel_video(tmp / "towel.y4m")
        server = serve(tmp / "data", env={"SVBRDF_TEST_METHODS": "0"})  # the methods a user sees
        try:
            Api(server.url).get("/health").raise_for_status()
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                            args=CHROMIUM_FLAGS + [f"--use-file-for-fake-video-capture={video}"])
                walk(browser, server, args.out, options=QUICK_TWOSHOT if args.quick else None)
                no_camera(browser, server, args.out)
                browser.close()
        finally:
            server.stop()
    print(f"photos: {TOWEL.relative_to(REPO)}")


if __name__ == "__main__":
    main()
