"""The capture screen fits small phones and landscape; without a camera or a flash there is one clear path.

Sizes are CSS pixels: 360 x 640 (a small phone), 839 x 412 (a Pixel 7 turned
sideways, as Chrome's device list has it).
"""

import pytest

from .conftest import ARTIFACTS, FLASH_CONTROL_JS, NO_CAMERA_JS, TOWEL, open_page, with_job_options

IN_VIEW_JS = """(id) => {
    const r = document.getElementById(id).getBoundingClientRect();
    return r.width > 0 && r.height > 0 && r.top >= 0 && r.left >= 0
        && r.bottom <= window.innerHeight && r.right <= window.innerWidth;
}"""


def in_view(page, element_id):
    """True if the element is shown whole inside the viewport, without scrolling."""
    return page.evaluate(IN_VIEW_JS, element_id)


def box(page, element_id):
    return page.evaluate(f"(() => {{ const r = document.getElementById('{element_id}').getBoundingClientRect();"
                         " return [r.width, r.height]; })()")


@pytest.mark.parametrize("width, height", [(360, 640), (839, 412)], ids=["portrait-360x640", "landscape-839x412"])
def test_shutter_and_confirm_in_view(browser, server, width, height):
    page = open_page(browser, server, viewport={"width": width, "height": height})
    try:
        page.add_init_script(FLASH_CONTROL_JS)
        page.goto("/")
        page.click(".choice[data-method='fake_pair']")
        page.click("#start")
        page.wait_for_function("!document.getElementById('shutter').disabled"
                               " && document.getElementById('video').videoWidth > 0")
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / f"layout-camera-{width}x{height}.png"))
        assert page.evaluate("window.scrollY") == 0
        assert page.evaluate("document.scrollingElement.scrollHeight") <= height + 1  # nothing below the fold
        assert in_view(page, "shutter") and in_view(page, "camera-app")
        vf_width, vf_height = box(page, "viewfinder")
        assert vf_width >= 0.6 * min(width, 560) and vf_height >= 0.4 * height, (vf_width, vf_height)
        page.click("#shutter")
        page.wait_for_selector("#review-checks li:not(.pending)")
        page.screenshot(path=str(ARTIFACTS / f"layout-review-{width}x{height}.png"))
        assert in_view(page, "accept") and in_view(page, "retake")
        assert page.errors == []
    finally:
        page.context.close()


def test_without_camera_no_dead_viewfinder(browser, server):
    page = open_page(browser, server, viewport={"width": 360, "height": 640})
    try:
        page.add_init_script(NO_CAMERA_JS)
        page.goto("/")
        page.click("#start")
        page.wait_for_function("document.body.dataset.step === 'camera'")
        page.wait_for_selector("#camera-app.primary")
        assert not page.is_visible("#viewfinder") and not page.is_visible("#shutter")
        assert "camera app" in page.inner_text("#camera-message")
        assert page.evaluate("document.getElementById('camera-app').tagName") == "BUTTON"
        assert in_view(page, "camera-app")
        assert page.errors == []
    finally:
        page.context.close()


def test_without_flash_control_the_camera_app_is_the_one_path(browser, server):
    """Chromium's fake camera has no flash: the flash photo goes through the camera app, the no-flash one live."""
    page = open_page(browser, server, viewport={"width": 360, "height": 640})
    try:
        page.goto("/")
        page.click(".choice[data-method='fake_pair']")
        page.click("#start")
        page.wait_for_selector("#camera-app.primary")
        assert "cannot fire the flash" in page.inner_text("#camera-message")
        assert not page.is_visible("#shutter") and not page.is_visible("#viewfinder")
        assert page.locator("button:visible").all_inner_texts() == ["Take the photo with the camera app"]
        page.set_input_files("#file-input", str(TOWEL / "point.jpg"))
        page.wait_for_selector("#accept:not([disabled]):not([hidden])")
        page.click("#accept")
        # the no-flash photo needs no flash, but the pair must match: the camera app again
        page.wait_for_function("window.svbrdf.role === 'noflash'")
        page.wait_for_selector("#camera-app.primary")
        assert not page.is_visible("#shutter") and not page.is_visible("#viewfinder")
        assert "Photo 1 came from your camera app" in page.inner_text("#camera-message")
        assert page.errors == []
    finally:
        page.context.close()


def test_result_canvas_lets_the_page_scroll(page, api, capture_pair):
    """A vertical swipe that starts on the relit image scrolls the page; a tap moves the light."""
    job = api.wait(api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()["id"])
    page.goto(f"/#/job/{job['id']}")
    page.wait_for_function("document.body.dataset.step === 'result' && window.svbrdf.viewer"
                           " && window.svbrdf.viewer.frame > 0")
    assert page.evaluate("getComputedStyle(document.getElementById('viewer')).touchAction") != "none"
    frame = page.evaluate("window.svbrdf.viewer.frame")
    page.tap("#viewer")
    page.wait_for_function(f"window.svbrdf.viewer.frame > {frame}")
    rect = page.locator("#viewer").bounding_box()
    assert page.evaluate("window.scrollY") == 0
    cdp = page.context.new_cdp_session(page)
    x, y = rect["x"] + rect["width"] / 2, rect["y"] + rect["height"] * 0.8
    cdp.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": x, "y": y}]})
    for i in range(1, 11):
        cdp.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": [{"x": x, "y": y - 25 * i}]})
    cdp.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
    page.wait_for_function("window.scrollY > 50")  # with touch-action: none it stays at 0


OVERLAPS_JS = """(ids) => {
    const boxes = ids.map((id) => [id, document.getElementById(id)])
        .filter(([, el]) => el && el.getClientRects().length && getComputedStyle(el).visibility !== 'hidden')
        .map(([id, el]) => [id, el.getBoundingClientRect()]);
    const hits = [];
    for (let i = 0; i < boxes.length; i++) for (let j = i + 1; j < boxes.length; j++) {
        const [a, ra] = boxes[i], [b, rb] = boxes[j];
        if (ra.left < rb.right - 1 && rb.left < ra.right - 1 && ra.top < rb.bottom - 1 && rb.top < ra.bottom - 1)
            hits.push([a, b]);
    }
    return hits;
}"""
CAMERA_TEXTS = ["camera-title", "camera-hint", "camera-message", "flash-note", "shutter", "camera-app", "file-note"]
"""The words and buttons of the camera screen, none of which may cover another."""


def assert_in_view(page, screen, *ids):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    size = page.viewport_size
    page.screenshot(path=str(ARTIFACTS / f"layout-{screen}-{size['width']}x{size['height']}.png"))
    for element_id in ids:
        assert in_view(page, element_id), (screen, element_id, page.evaluate(
            f"JSON.stringify(document.getElementById('{element_id}').getBoundingClientRect())"))


@pytest.mark.parametrize("width, height", [(640, 360), (360, 640)], ids=["landscape-640x360", "portrait-360x640"])
def test_every_screens_main_action_is_in_view(browser, server, width, height):
    """First screen, both camera screens, the reviews, progress and result: the main action without scrolling."""
    page = open_page(browser, server, viewport={"width": width, "height": height})
    try:
        page.add_init_script(FLASH_CONTROL_JS)
        with_job_options(page, {"steps": 16, "delay": 0.25})
        page.goto("/")
        page.wait_for_selector(".choice input:checked")
        page.click(".choice[data-method='fake_pair']")
        assert_in_view(page, "method", "start")
        page.click("#start")
        for role in ("flash", "noflash"):
            page.wait_for_function(f"window.svbrdf.role === '{role}' && !document.getElementById('shutter').disabled"
                                   " && document.getElementById('video').videoWidth > 0")
            assert_in_view(page, f"camera-{role}", "shutter", "camera-app")
            assert page.evaluate(OVERLAPS_JS, CAMERA_TEXTS) == []
            page.click("#shutter")
            page.wait_for_selector("#review-checks li:not(.pending)")
            page.wait_for_selector("#accept:not([hidden])")
            assert_in_view(page, f"review-{role}", "accept", "retake")
            page.click("#accept")
        page.wait_for_function("document.getElementById('job-stage').textContent.includes('%')")
        assert_in_view(page, "progress", "job-stage", "cancel")
        page.wait_for_function("document.body.dataset.step === 'result' && window.svbrdf.viewer"
                               " && window.svbrdf.viewer.frame > 0")
        assert_in_view(page, "result", "viewer")
        assert page.errors == []
    finally:
        page.context.close()
