"""The multi-flash series in headless Chromium: plan, shots with their checks and a retake, upload, result.

The series is offered for any method whose ``photos.flash.max`` is over 1;
these tests use ``fake_multiflash`` (2 to 12 flash photos, the guide
optional, a ``coverage.png`` in its result; ``tests/web/web_fake_multiflash.py``).
One series is lit by the torch of the live (fake) camera, whose track is
made to list ``torch`` (an init script that also logs the torch switching);
the other comes through the camera app (the file input), as on a browser
that cannot light the photo. The checks, the overlap with photo 1 included,
are the server's real ones.
"""


import pytest
from PIL import Image

from .conftest import ARTIFACTS, TOWEL, open_page, shoot_live, with_job_options
from .test_browser_flow import tab_to, wait_for_result
from .test_browser_layout import in_view

METHOD = "fake_multiflash"
OTHER = TOWEL.parent / "flash_single" / "IMG_6950.png"
"""A photo of another material: it cannot be placed on the towel."""

TORCH_JS = """(() => {
  // A camera whose track lists a torch (Chromium's fake camera has none); the page's torch calls are logged.
  window.torchLog = [];
  const capabilities = MediaStreamTrack.prototype.getCapabilities;
  MediaStreamTrack.prototype.getCapabilities = function () { return { ...capabilities.call(this), torch: true }; };
  const apply = MediaStreamTrack.prototype.applyConstraints;
  MediaStreamTrack.prototype.applyConstraints = function (constraints) {
    const torch = constraints && constraints.advanced && constraints.advanced.find((c) => 'torch' in c);
    if (torch) { window.torchLog.push(torch.torch); return Promise.resolve(); }
    return apply.call(this, constraints);
  };
})();"""

PARTS_JS = """(() => {
  // The parts of the page's POST /api/v1/jobs, in order: [name, file name, bytes] or [name, value].
  window.jobParts = null;
  const open = XMLHttpRequest.prototype.open, send = XMLHttpRequest.prototype.send;
  XMLHttpRequest.prototype.open = function (method, url, ...rest) {
    this.isJobPost = method === 'POST' && /\\/api\\/v1\\/jobs$/.test(url);
    return open.call(this, method, url, ...rest);
  };
  XMLHttpRequest.prototype.send = function (body) {
    if (this.isJobPost && body instanceof FormData) {
      window.jobParts = [...body.entries()].map(([k, v]) => typeof v === 'string' ? [k, v] : [k, v.name, v.size]);
    }
    return send.call(this, body);
  };
})();"""

SLOW = {"steps": 4, "delay": 0.5}
"""The fake job's options: four progress reports half a second apart, so the progress screen is seen."""


def shot(page, name):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"multiflash-{name}.png"), full_page=True, animations="disabled")


def verdict(page):
    """Wait for the server's verdict on the shot under review; returns [(code, class)]."""
    page.wait_for_selector("#mf-checks li:not(.pending)")
    return page.eval_on_selector_all("#mf-checks li", "els => els.map(e => [e.dataset.code, e.className])")


def start_series(page):
    page.goto("/")
    page.click(f".choice[data-method='{METHOD}']")
    page.click("#start")
    page.wait_for_function("document.body.dataset.step === 'mf-plan'")


def wait_for_shutter(page, title):
    page.wait_for_function("([title]) => document.body.dataset.step === 'camera'"
                           " && document.getElementById('camera-title').textContent === title"
                           " && !document.getElementById('shutter').disabled"
                           " && document.getElementById('video').videoWidth > 0", arg=[title])


def kept_parts(page):
    """The job's parts as the page sent them, without the test's own options."""
    page.wait_for_function("location.hash.startsWith('#/job/')")
    return [part for part in page.evaluate("window.jobParts") if part[0] != "options"]


def check_progress_and_result(page, api, parts):
    """The job's progress, then the result with the coverage picture and the relit viewer; returns the job."""
    job_id = page.evaluate("location.hash.slice(6)")
    page.wait_for_function("document.getElementById('job-stage').textContent.includes('%')")
    assert page.evaluate("document.getElementById('upload-thumbs').children.length") == len(parts) - 1
    shot(page, "progress")
    wait_for_result(page)
    page.wait_for_function("document.getElementById('coverage-img').complete"
                           " && document.getElementById('coverage-img').naturalWidth > 0")
    assert page.is_visible("#coverage") and "/textures/coverage" in page.get_attribute("#coverage-img", "src")
    assert page.is_visible("#viewer")
    shot(page, "result")
    job = api.get(f"/jobs/{job_id}").json()
    assert job["method"] == METHOD and job["state"] == "succeeded"
    flash = [part for part in parts if part[0] == "flash"]
    assert [photo["bytes"] for photo in job["inputs"]["flash"]] == [size for _, _, size in flash]
    return job


def test_a_series_of_five_lit_by_the_torch(page, api):
    """Five live shots under the torch, each checked; shot 3 retaken; the guide skipped; five parts in order."""
    page.add_init_script(TORCH_JS)
    page.add_init_script(PARTS_JS)
    with_job_options(page, SLOW)
    start_series(page)
    # the catalogue's 2 to 12 flash photos: the page offers 3 to 9, 5 at first
    offered = page.eval_on_selector_all("#mf-count option", "els => els.map(e => e.value)")
    assert offered == [str(n) for n in range(3, 10)]
    assert page.input_value("#mf-count") == "5"
    assert page.evaluate("document.querySelector('.steps li[aria-current=step]').dataset.for") == "flash"
    assert page.is_visible("#mf-plan-diagram") and page.locator("#mf-plan-diagram .spot").count() == 5
    shot(page, "plan")
    page.click("#mf-begin")
    places = ["straight above the centre", "from the left", "from the right", "from the top", "from the bottom"]
    kept = []
    for index, place in enumerate(places):
        for take in range(2 if index == 2 else 1):
            wait_for_shutter(page, f"Photo {index + 1} of 5: {place}")
            assert page.inner_text("#flash-note") == "The light turns on for a moment when you take the photo."
            label = page.get_attribute("#shot-target", "aria-label")
            assert label.startswith(f"Top view of the sample: photo {index + 1}"), label
            assert page.locator("#shot-target .spot.done").count() == index  # the photos kept so far, ticked
            if index == 1:
                shot(page, "camera-2")
            shoot_live(page, "flash")
            checks = verdict(page)
            groups = ["sharpness", "exposure", "highlight"] + (["overlap"] if index else [])
            assert [code for code, _ in checks] == groups, checks
            assert all(cls == "ok" for _, cls in checks), checks
            if index:
                assert "Overlap with photo 1: 100 %" in page.inner_text("#mf-checks")
            assert page.inner_text("#mf-keep") == "Keep"
            if index == 1:
                shot(page, "review-2")
            if take == 0 and index == 2:
                page.click("#mf-retake")  # shot 3 again
                continue
            kept.append(page.evaluate("window.svbrdf.series.pending.size"))
            page.click("#mf-keep")
    assert page.evaluate("window.torchLog") == [True, False] * 6  # on for each of the six shots, then off
    page.wait_for_function("document.body.dataset.step === 'mf-guide'")
    assert page.is_visible("#mf-guide-skip")
    page.click("#mf-guide-skip")
    parts = kept_parts(page)
    assert parts == [["method", METHOD]] + [["flash", f"flash{i + 1}.jpg", size] for i, size in enumerate(kept)]
    job = check_progress_and_result(page, api, parts)
    assert "noflash" not in job["inputs"]
    assert page.errors == []


def _towel_view(left, top, path):
    """A 720 x 540 window of the towel flash photo at (left, top): a shot of the same towel from elsewhere."""
    Image.open(TOWEL / "point.jpg").convert("RGB").crop((left, top, left + 720, top + 540)).save(path, "JPEG",
                                                                                                  quality=90)
    return path


def _towel_views(folder, count):
    """The towel flash photo as photo 1 (the fake camera's no-flash frame lines up with it), then
    ``count - 1`` views of it from elsewhere."""
    return [TOWEL / "point.jpg"] + [_towel_view(40 + 10 * i, 30 + 5 * (i % 2), folder / f"view{i + 2}.jpg")
                                    for i in range(count - 1)]


def take_from_camera_app(page, paths):
    """Each photo of the series through the camera app, kept once its checks are in; returns the last checks."""
    for index, path in enumerate(paths):
        page.wait_for_function(f"document.body.dataset.step === 'camera' && document.getElementById('camera-title')"
                               f".textContent.startsWith('Photo {index + 1} of {len(paths)}')")
        page.wait_for_selector("#camera-app.primary")
        page.set_input_files("#file-input", str(path))
        checks = dict(verdict(page))
        page.click("#mf-keep")
    return checks


def take_guide_live(page):
    """The photo without the flash from the live camera; returns its checks."""
    page.wait_for_function("document.body.dataset.step === 'mf-guide'")
    page.click("#mf-guide-take")
    wait_for_shutter(page, "The photo without the flash")
    shoot_live(page, "noflash")
    return dict(verdict(page))


def test_a_series_through_the_camera_app_with_a_warning_and_the_guide(page, api, tmp_path):
    """No torch, no flash control: each flash photo comes from the camera app; a photo of something else
    gets an overlap warning (keepable), is retaken; the guide comes from the live camera, flash off."""
    page.add_init_script(PARTS_JS)
    with_job_options(page, SLOW)
    start_series(page)
    page.click("#mf-begin")
    files = _towel_views(tmp_path, 5)
    for index, path in enumerate(files):
        page.wait_for_function(f"document.body.dataset.step === 'camera' && document.getElementById('camera-title')"
                               f".textContent.startsWith('Photo {index + 1} of 5')")
        page.wait_for_selector("#camera-app.primary")
        assert "cannot fire the flash" in page.inner_text("#camera-message")
        assert not page.is_visible("#shutter") and page.is_visible("#shot-target")
        assert "turn its flash on for every photo" in page.inner_text("#file-note")
        if index == 1:  # first a photo of another material: it does not overlap photo 1
            page.set_input_files("#file-input", str(OTHER))
            checks = dict(verdict(page))
            assert checks["overlap"] == "warning", checks
            assert "could not be placed on the first photo" in page.inner_text("#mf-checks li[data-code='overlap']")
            assert page.is_visible("#mf-keep") and page.inner_text("#mf-keep") == "Keep anyway"
            assert "primary" in page.get_attribute("#mf-retake", "class")
            assert page.inner_text("#mf-review-note") == "You may keep it anyway, or take it again."
            shot(page, "review-warning")
            page.click("#mf-retake")
            page.wait_for_selector("#camera-app.primary")
        page.set_input_files("#file-input", str(path))
        checks = dict(verdict(page))
        assert "error" not in checks.values(), checks
        assert checks.get("overlap", "ok") == "ok" and ("overlap" in checks) == (index > 0), checks
        page.click("#mf-keep")
    page.wait_for_function("document.body.dataset.step === 'mf-guide'")
    assert page.evaluate("document.querySelector('.steps li[aria-current=step]').dataset.for") == "noflash"
    page.click("#mf-guide-take")
    # the photo without the flash needs no light: the live camera
    wait_for_shutter(page, "The photo without the flash")
    assert page.inner_text("#flash-note") == "The flash stays off for this photo."
    shoot_live(page, "noflash")
    checks = verdict(page)
    assert "overlap" not in dict(checks) and "error" not in dict(checks).values(), checks
    guide_size = page.evaluate("window.svbrdf.series.pending.size")
    page.click("#mf-keep")
    parts = kept_parts(page)
    sizes = [path.stat().st_size for path in files]
    assert parts == ([["method", METHOD]] + [["flash", f"flash{i + 1}.jpg", size] for i, size in enumerate(sizes)]
                     + [["noflash", "noflash.jpg", guide_size]])
    job = check_progress_and_result(page, api, parts)
    assert job["inputs"]["noflash"]["bytes"] == guide_size
    assert page.errors == []


def test_a_guide_that_does_not_line_up_goes_back_to_its_step_and_keeps_the_flash_photos(page, api, tmp_path):
    """Photo 1 from elsewhere than the guide: the upload is refused (not_aligned), the page offers the guide
    again with the reason, and skipping it uploads the three flash photos."""
    page.add_init_script(PARTS_JS)
    start_series(page)
    page.select_option("#mf-count", "3")
    page.click("#mf-begin")
    files = _towel_views(tmp_path, 4)[1:]  # three views, none from where the fake camera's guide is
    take_from_camera_app(page, files)
    assert "error" not in take_guide_live(page).values()
    page.click("#mf-keep")
    page.wait_for_function("document.body.dataset.step === 'mf-guide'"
                           " && document.getElementById('mf-guide-note').textContent !== ''")
    assert "does not line up with photo 1" in page.inner_text("#mf-guide-note")
    assert "your 3 flash photos are kept" in page.inner_text("#mf-guide-note")
    shot(page, "guide-refused")
    page.click("#mf-guide-skip")
    parts = kept_parts(page)
    sizes = [path.stat().st_size for path in files]
    assert parts == [["method", METHOD]] + [["flash", f"flash{i + 1}.jpg", size] for i, size in enumerate(sizes)]
    job = api.wait(page.evaluate("location.hash.slice(6)"))
    assert job["state"] == "succeeded" and "noflash" not in job["inputs"]
    assert page.errors == []


@pytest.mark.parametrize("width, height", [(360, 640), (640, 360)], ids=["portrait-360x640", "landscape-640x360"])
def test_each_screen_has_its_main_action_in_view(browser, server, width, height):
    """Plan, camera, review and the guide's offer at a small phone's size, upright and sideways; labels and
    the keyboard focus."""
    page = open_page(browser, server, viewport={"width": width, "height": height})
    try:
        page.add_init_script(TORCH_JS)
        start_series(page)
        assert page.get_by_label("Number of flash photos", exact=True).evaluate("e => e.id") == "mf-count"
        page.select_option("#mf-count", "3")
        assert page.locator("#mf-plan-diagram .spot").count() == 3
        assert "then 2 from around it" in page.get_by_role("img", name="Top view of the sample").first.get_attribute(
            "aria-label")
        assert in_view(page, "mf-begin"), "plan"
        tab_to(page, "mf-begin")  # the keyboard reaches the main action, with a visible focus ring
        page.keyboard.press("Enter")
        for index in range(3):
            page.wait_for_function("document.body.dataset.step === 'camera'"
                                   " && !document.getElementById('shutter').disabled"
                                   " && document.getElementById('video').videoWidth > 0")
            assert in_view(page, "shutter") and in_view(page, "shot-target"), f"camera {index + 1}"
            assert page.evaluate("document.scrollingElement.scrollHeight") <= height + 1
            page.screenshot(path=str(ARTIFACTS / f"multiflash-layout-camera{index + 1}-{width}x{height}.png"))
            page.click("#shutter")
            verdict(page)
            assert in_view(page, "mf-keep") and in_view(page, "mf-retake"), f"review {index + 1}"
            page.screenshot(path=str(ARTIFACTS / f"multiflash-layout-review{index + 1}-{width}x{height}.png"))
            page.click("#mf-keep")
        page.wait_for_function("document.body.dataset.step === 'mf-guide'")
        assert in_view(page, "mf-guide-take") and in_view(page, "mf-guide-skip"), "guide"
        tab_to(page, "mf-guide-skip")
        assert page.errors == []
    finally:
        page.context.close()


def test_a_method_with_one_flash_photo_keeps_the_two_shot_flow(page):
    page.goto("/")
    page.click(".choice[data-method='fake_pair']")
    page.click("#start")
    page.wait_for_function("document.body.dataset.step === 'camera'")
    assert page.inner_text("#camera-title") == "Photo 1 of 2: with the flash"
    assert page.is_hidden("#shot-target")


SHOT_CHECKS_JS = """async () => {
    const { shotChecks } = await import('/checks.js');
    const dark = { checked: true, errors: [{ code: 'too_dark', message: 'Too dark.' }], warnings: [],
                   measures: { width: 800, luminance_p99: 0.001 }, overlap: null };
    const edge = { checked: true, errors: [], measures: { blur_px: 1.2, clipped_fraction: 0 },
                   warnings: [{ code: 'highlight_off_centre', message: 'Near the edge.' },
                              { code: 'low_overlap', message: 'Only 10 %.' }],
                   overlap: { overlap: 0.1, inliers: 40, ok: false, message: 'Only 10 %.' } };
    const lines = (verdict, options) => shotChecks(verdict, options).map((l) => [l.code, l.className, l.message]);
    return [lines(dark, {}), lines(edge, {}), lines(edge, { tilted: true }), lines(dark, { role: 'noflash' })];
}"""


def test_the_shot_checks_claim_only_what_the_server_measured(page):
    """A too-dark photo is measured no further: no "Sharp."; from the side an off-centre highlight is fine;
    too little overlap is one line, not two."""
    page.goto("/")
    dark, flat, tilted, dark_guide = page.evaluate(SHOT_CHECKS_JS)
    assert dark == [["exposure", "error", "Too dark."]] == dark_guide
    assert [line[:2] for line in flat] == [["sharpness", "ok"], ["exposure", "ok"], ["highlight", "warning"],
                                           ["overlap", "warning"]]
    assert flat[2][2] == "Near the edge." and flat[3][2] == "Only 10 %."
    assert tilted[2] == ["highlight", "ok",
                         "The highlight is towards the edge, as it should be for a shot from the side."]
