"""The phone page in headless Chromium (Debian's chromium through Playwright), in a phone viewport.

The fake camera plays a still of the synthetic flash photo (a Y4M file), so
both shots pass the server's checks. Screenshots of every step go to
``test-artifacts/web/``.
"""

import io
import json
import shutil
import zipfile

import numpy as np
import pytest

from .conftest import ARTIFACTS, jpeg_bytes

playwright = pytest.importorskip("playwright.sync_api", reason="needs the playwright package")

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium)")

PHONE = {"viewport": {"width": 390, "height": 844}, "device_scale_factor": 2, "is_mobile": True,
         "has_touch": True}
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-fake-device-for-media-stream",
         "--use-fake-ui-for-media-stream", "--disable-background-networking", "--disable-component-update",
         "--disable-sync"]
TIMEOUT_MS = 120_000


def write_y4m(path, linear):
    """A one-frame Y4M video (4:2:0, full range) of a linear image, for --use-file-for-fake-video-capture."""
    from server.capture import linear_to_srgb

    rgb = linear_to_srgb(np.clip(linear, 0, 1)).astype(np.float64) * 255
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    y = 0.299 * r + 0.587 * g + 0.114 * b
    u = 128 - 0.168736 * r - 0.331264 * g + 0.5 * b
    v = 128 + 0.5 * r - 0.418688 * g - 0.081312 * b
    sub = lambda c: c.reshape(c.shape[0] // 2, 2, c.shape[1] // 2, 2).mean(axis=(1, 3))
    planes = [np.clip(np.round(p), 0, 255).astype(np.uint8).tobytes() for p in (y, sub(u), sub(v))]
    h, w = y.shape
    path.write_bytes(f"YUV4MPEG2 W{w} H{h} F30:1 Ip A1:1 C420jpeg XCOLORRANGE=FULL\n".encode()
                     + b"FRAME\n" + b"".join(planes))


@pytest.fixture(scope="module")
def browser(tmp_path_factory, capture_pair):
    video = tmp_path_factory.mktemp("camera") / "flash.y4m"
    write_y4m(video, capture_pair["flash_linear"])
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                              args=FLAGS + [f"--use-file-for-fake-video-capture={video}"])
        yield b
        b.close()


@pytest.fixture
def page(browser, server, request):
    context = browser.new_context(**PHONE, accept_downloads=True, base_url=server.url, bypass_csp=True)
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.errors = errors
    yield page
    context.close()


def shot(page, name):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=True, animations="disabled")


def visible_step(page):
    return page.evaluate("document.querySelector('.step.active').dataset.step")


def choose_pair_method(page):
    page.goto("/")
    page.wait_for_selector(".choice[data-method='fake_pair']")
    assert page.query_selector(".choice[data-method='fourier']") is None  # rig sessions come from the rig app
    page.click(".choice[data-method='fake_pair']")


def canvas_stats(page):
    return page.evaluate("""() => {
        const px = window.svbrdf.viewer.pixels();
        let sum = 0, sq = 0, n = px.length / 4;
        for (let i = 0; i < px.length; i += 4) { const v = px[i] + px[i + 1] + px[i + 2]; sum += v; sq += v * v; }
        const mean = sum / n;
        return {mean, std: Math.sqrt(sq / n - mean * mean), frame: window.svbrdf.viewer.frame};
    }""")


def test_full_flow_from_the_fake_camera_to_the_zip(page):
    choose_pair_method(page)
    shot(page, "1-method")
    page.click("#start")
    page.wait_for_function("document.getElementById('video').videoWidth > 0 && !document.getElementById('shutter').disabled")
    page.evaluate("window.dispatchEvent(Object.assign(new Event('deviceorientation'), {beta: 2, gamma: -1}))")
    assert page.inner_text("#level-text") == "Level ✓"
    shot(page, "2-camera-flash")
    page.click("#shutter")
    page.wait_for_selector("#review-checks li")
    assert visible_step(page) == "review"
    assert page.eval_on_selector_all("#review-checks li", "els => els.map(e => e.className)") == ["ok"] * 3
    shot(page, "3-review-flash")
    page.click("#accept")
    page.wait_for_function("document.getElementById('camera-title').textContent.includes('without')")
    page.evaluate("window.dispatchEvent(Object.assign(new Event('deviceorientation'), {beta: 20, gamma: 4}))")
    assert "Tilted" in page.inner_text("#level-text")
    page.wait_for_function("!document.getElementById('shutter').disabled")
    shot(page, "4-camera-noflash")
    page.click("#shutter")
    page.wait_for_selector("#review-checks li")
    page.click("#accept")
    page.wait_for_function("document.body.dataset.step === 'upload'")
    shot(page, "5-upload")
    page.wait_for_function("document.body.dataset.step === 'result' && window.svbrdf.viewer && window.svbrdf.viewer.frame > 0")
    page.wait_for_function("[...document.querySelectorAll('#maps img')].every(i => i.complete && i.naturalWidth > 0)")
    shot(page, "6-result")
    before = canvas_stats(page)
    assert before["mean"] > 30 and before["std"] > 2, before  # drawn, not blank
    box = page.locator("#viewer").bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.15, box["y"] + box["height"] * 0.2)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.2, box["y"] + box["height"] * 0.25)
    page.wait_for_function(f"window.svbrdf.viewer.frame > {before['frame']}")
    after = canvas_stats(page)
    assert after["mean"] != before["mean"]  # the light followed the pointer
    page.mouse.up()
    shot(page, "7-result-relit")
    with page.expect_download() as download:
        page.click("#download-zip")
    names = zipfile.ZipFile(download.value.path()).namelist()
    assert {"diffuse.png", "specular.png", "roughness.png", "normal.png", "material.gltf"} <= set(names)
    assert page.errors == []


def test_file_input_fallback_without_camera(page, capture_pair, tmp_path):
    page.add_init_script("Object.defineProperty(navigator, 'mediaDevices', {value: undefined})")
    choose_pair_method(page)
    page.click("#start")
    page.wait_for_selector("#vf-empty:not(.hidden)")
    assert page.is_disabled("#shutter")
    assert "camera app" in page.inner_text("#camera-error")
    assert "primary" in page.get_attribute("#file-label", "class")
    shot(page, "fallback-1-no-camera")
    for role in ("flash", "noflash"):
        path = tmp_path / f"{role}.jpg"
        path.write_bytes(capture_pair[role])
        page.set_input_files("#file-input", str(path))
        page.wait_for_selector("#review-checks li")
        page.click("#accept")
    page.wait_for_function("document.body.dataset.step === 'result' && window.svbrdf.viewer && window.svbrdf.viewer.frame > 0")
    shot(page, "fallback-2-result")
    assert canvas_stats(page)["std"] > 2
    assert page.errors == []


def test_rejected_upload_shows_the_servers_message(page, capture_pair, tmp_path, api):
    page.add_init_script("Object.defineProperty(navigator, 'mediaDevices', {value: undefined})")
    choose_pair_method(page)
    page.click("#start")
    page.wait_for_selector("#vf-empty:not(.hidden)")
    flash, other = tmp_path / "flash.jpg", tmp_path / "other.jpg"
    flash.write_bytes(capture_pair["flash"])
    other.write_bytes(jpeg_bytes(np.ascontiguousarray(capture_pair["noflash_linear"][:, :384])))
    for path in (flash, other):
        page.set_input_files("#file-input", str(path))
        page.wait_for_selector("#review-checks li")
        page.click("#accept")
    page.wait_for_function("document.body.dataset.step === 'error'")
    shot(page, "rejected-upload")
    expected = api.post_job(capture_pair["flash"], other.read_bytes(), method="fake_pair").json()["error"]
    assert page.inner_text("#error-message") == expected["message"]
    assert "size_mismatch" in page.inner_text("#error-code")
    page.click("#error-home")
    assert visible_step(page) == "method"


def test_on_phone_checks_flag_a_dark_photo(page, capture_pair, tmp_path):
    page.add_init_script("Object.defineProperty(navigator, 'mediaDevices', {value: undefined})")
    choose_pair_method(page)
    page.click("#start")
    path = tmp_path / "dark.jpg"
    path.write_bytes(jpeg_bytes(capture_pair["flash_linear"] * 0.003))
    page.set_input_files("#file-input", str(path))
    page.wait_for_selector("#review-checks li")
    codes = page.eval_on_selector_all("#review-checks li.error", "els => els.map(e => e.dataset.code)")
    assert "too_dark" in codes
    assert page.inner_text("#accept") == "Use anyway"
    shot(page, "check-too-dark")


def review_flash_photo(page, capture_pair, tmp_path):
    """Pick the flash photo through the file input; returns the review's [(code, severity)]."""
    page.add_init_script("Object.defineProperty(navigator, 'mediaDevices', {value: undefined})")
    choose_pair_method(page)
    page.click("#start")
    path = tmp_path / "flash.jpg"
    path.write_bytes(capture_pair["flash"])
    page.set_input_files("#file-input", str(path))
    page.wait_for_selector("#review-checks li")
    return page.eval_on_selector_all("#review-checks li", "els => els.map(e => [e.dataset.code, e.className])")


def test_on_phone_checks_use_the_servers_thresholds(page, api, capture_pair, tmp_path):
    """The page judges with what GET /api/v1/checks serves (here raised past any photo), not its own copy."""
    from server.capture import srgb_to_linear

    limits = api.get("/checks").json()["limits"]
    strict = dict(limits, dark_level=2.0, blur_warning=0.0, blur_error=0.0)
    page.route("**/api/v1/checks", lambda route: route.fulfill(json={"limits": strict}))
    checks = dict(review_flash_photo(page, capture_pair, tmp_path))
    assert checks["too_dark"] == "error" and checks["blurred"] == "error"
    served = page.evaluate("async (level) => (await import('/checks.js')).saturationCode(level)",
                           limits["clip_level"])
    assert served == int(np.argmax(srgb_to_linear(np.arange(256) / 255) >= limits["clip_level"]))  # 253 for 0.98
    assert page.errors == []


def test_on_phone_checks_defer_to_the_server_without_thresholds(page, capture_pair, tmp_path):
    page.route("**/api/v1/checks", lambda route: route.abort())
    assert review_flash_photo(page, capture_pair, tmp_path) == [["checks_unavailable", "warning"]]
    assert "server will check" in page.inner_text("#review-checks")
    assert page.inner_text("#accept") == "Use photo"
    shot(page, "check-unavailable")
    assert page.errors == []


def test_viewer_matches_the_server_renderer(page, api, capture_pair):
    """The WebGL shader and server.material.render agree on the same (8-bit) maps."""
    from PIL import Image

    from server.capture import linear_to_srgb, srgb_to_linear
    from server.material import SVBRDF, Camera, PointLight, render

    job = api.wait(api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                                options=json.dumps({"roughness": 0.3})).json()["id"])
    page.goto("/")
    page.wait_for_selector(".choice")
    light = [0.12, -0.08, 0.5]
    page.evaluate("""async ([job, light]) => {
        const { Viewer } = await import('/viewer.js');
        const canvas = document.createElement('canvas');
        document.body.append(canvas);
        const v = new Viewer(canvas);
        await v.load(job.links.textures, {width: 512, height: 384, focalPx: 398.22222222222223});
        v.light = light; v.draw();
        window.testViewer = v;
    }""", [job, light])
    pixels = np.array(page.evaluate("Array.from(window.testViewer.pixels())"), np.uint8).reshape(384, 512, 4)
    shown = pixels[::-1, :, :3].astype(np.float64)  # WebGL rows start at the bottom
    maps = {}
    for name in ("diffuse", "specular", "roughness", "normal"):
        data = api.session.get(api.root + job["links"]["textures"][name], timeout=30).content
        maps[name] = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), np.float64) / 255
    normal = maps["normal"] * 2 - 1
    material = SVBRDF(diffuse=srgb_to_linear(maps["diffuse"]), specular=srgb_to_linear(maps["specular"]),
                      roughness=maps["roughness"][..., 0], normal=normal / np.linalg.norm(normal, axis=-1, keepdims=True))
    camera = Camera(512, 384, 398.22222222222223)
    expected = render(material, camera.surface_points(), camera.position, PointLight(light, light[2] ** 2))
    expected = np.round(linear_to_srgb(np.clip(expected, 0, 1)) * 255)
    difference = np.abs(shown - expected)
    assert np.percentile(difference, 99) <= 2 and difference.mean() < 0.5, (difference.mean(), difference.max())
