"""The whole phone flow in headless Chromium, on the real towel pair through the fake camera.

The two-shot test runs the real ``twoshot`` pipeline (quick options, added to
the page's upload: the page itself sends none); the others use the fast test
method ``fake_pair``. Screenshots go to ``test-artifacts/web/``.
"""

import json
import shutil
import subprocess

import pygltflib

from .conftest import ARTIFACTS, FLASH_CONTROL_JS, NO_CAMERA_JS, TOWEL, shoot_live, with_job_options

QUICK_TWOSHOT = {"working_side": 400, "refine": False, "photometric": False, "initial_iterations": 3,
                 "final_iterations": 2, "match_iterations": 2}
"""A small, fast two-shot run (about 30 s on 2 busy cores for the 800 x 600 towel pair)."""

BLENDER = shutil.which("blender")

_BLENDER_SCRIPT = """
import bpy, json
import numpy
if not hasattr(numpy, "bool"):  # Debian's Blender 3.4 importer still uses the removed numpy.bool alias
    numpy.bool = numpy.bool_
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath={path!r})
images = [i for i in bpy.data.images if i.size[0] > 0]
print("SVBRDF_RESULT " + json.dumps({{"materials": len(bpy.data.materials), "images": len(images),
                                      "meshes": len(bpy.data.meshes)}}))
"""


def shot(page, name):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=True, animations="disabled")


def current_step(page):
    return page.evaluate("document.querySelector('.steps li[aria-current=step]').dataset.for")


def wait_for_verdict(page):
    """Wait for the server's verdict on the photo under review; returns [(code, class)]."""
    page.wait_for_selector("#review-checks li:not(.pending)")
    return page.eval_on_selector_all("#review-checks li", "els => els.map(e => [e.dataset.code, e.className])")


def wait_for_result(page):
    page.wait_for_function("document.body.dataset.step === 'result' && window.svbrdf.viewer"
                           " && window.svbrdf.viewer.frame > 0")
    page.wait_for_function("[...document.querySelectorAll('#maps img')].every(i => i.complete && i.naturalWidth > 0)")


def canvas_mean(page):
    return page.evaluate("""() => {
        const px = window.svbrdf.viewer.pixels();
        let sum = 0;
        for (let i = 0; i < px.length; i += 4) sum += px[i] + px[i + 1] + px[i + 2];
        return sum / (px.length / 4);
    }""")


def check_glb(path, *, blender=False):
    """The downloaded material.glb loads in pygltflib with its textures embedded (and in Blender if asked)."""
    glb = pygltflib.GLTF2().load(str(path))
    assert path.read_bytes()[:4] == b"glTF"
    assert glb.materials and glb.meshes and len(glb.images) >= 3
    assert all(image.uri is None and image.bufferView is not None for image in glb.images)  # self-contained
    material = glb.materials[0]
    assert material.pbrMetallicRoughness.baseColorTexture is not None and material.normalTexture is not None
    if blender and BLENDER:
        run = subprocess.run([BLENDER, "-b", "--factory-startup", "--python-exit-code", "1",
                              "--python-expr", _BLENDER_SCRIPT.format(path=str(path))],
                             capture_output=True, text=True, timeout=180, check=False)
        lines = [line for line in run.stdout.splitlines() if line.startswith("SVBRDF_RESULT ")]
        assert run.returncode == 0 and lines, run.stdout[-2000:] + run.stderr[-2000:]
        result = json.loads(lines[-1].removeprefix("SVBRDF_RESULT "))
        assert result["materials"] >= 1 and result["meshes"] == 1 and result["images"] >= 3, result


def test_two_shot_flow_on_the_real_pipeline(page, api, tmp_path):
    """Method, flash and no-flash shots from the live (fake) camera, checks, upload, progress, result, .glb."""
    page.add_init_script(FLASH_CONTROL_JS)
    with_job_options(page, QUICK_TWOSHOT)
    page.goto("/")
    page.wait_for_selector(".choice[data-method='twoshot'] input:checked")
    assert current_step(page) == "method"
    page.click("#start")
    page.wait_for_function("document.getElementById('video').videoWidth > 0"
                           " && !document.getElementById('shutter').disabled")
    assert current_step(page) == "flash"
    assert page.is_visible("#viewfinder") and page.is_visible("#shutter")
    assert "small" in page.get_attribute("#camera-app", "class")  # the alternative, not a second main button
    assert page.inner_text("#flash-note") == "The flash fires when you take the photo."
    page.evaluate("window.dispatchEvent(Object.assign(new Event('deviceorientation'), {beta: 2, gamma: -1}))")
    assert page.inner_text("#level-text") == "Level ✓"
    shot(page, "flow-1-camera-flash")
    for role in ("flash", "noflash"):
        if role == "noflash":
            page.wait_for_function("document.getElementById('camera-title').textContent.includes('without')"
                                   " && !document.getElementById('shutter').disabled")
            assert current_step(page) == "noflash"
        shoot_live(page, role)
        verdict = wait_for_verdict(page)
        assert not [code for code, cls in verdict if cls == "error"], verdict
        shot(page, f"flow-2-review-{role}")
        page.click("#accept")
    page.wait_for_function("location.hash.startsWith('#/job/')")
    job_id = page.evaluate("location.hash.slice(6)")
    assert page.evaluate("JSON.parse(localStorage.getItem('svbrdf.jobs'))[0].id") == job_id
    page.wait_for_function("document.getElementById('job-stage').textContent.includes('%')")
    shot(page, "flow-3-progress")
    wait_for_result(page)
    assert current_step(page) == "result"
    shot(page, "flow-4-result")
    job = api.get(f"/jobs/{job_id}").json()
    assert job["method"] == "twoshot" and job["options"]["working_side"] == 400
    # every download with its size, the .glb first
    shown = page.eval_on_selector_all("#downloads a", "els => els.map(e => [e.dataset.name, e.innerText])")
    assert [name for name, _ in shown] == [d["name"] for d in job["downloads"]]
    assert shown[0][0] == "material.glb"
    for (_, text), download in zip(shown, job["downloads"]):
        assert download["bytes"] > 0 and ("kB" in text or "MB" in text), text
    assert page.is_visible("#blender-help")
    names = page.eval_on_selector_all("#blender-help .model-name", "els => els.map(e => e.textContent)")
    assert names == ["material.glb", "material.glb"]
    # the map thumbnails are the job's map files, each linked to its full-size file
    thumbnails = page.eval_on_selector_all("#maps figure", "els => els.map(e => [e.querySelector('figcaption')"
                                                           ".textContent, e.querySelector('a').pathname])")
    maps = [f for f in job["files"] if f["role"] == "map" and "thumbnail" in f]
    assert thumbnails == [[f["map"], f["url"].split("?")[0]] for f in maps]
    assert [name for name, _ in thumbnails][:4] == ["diffuse", "specular", "roughness", "normal"]
    # the confidence map as an overlay: it tints the share of the maps the method calls a guess
    assert page.is_visible("#confidence-toggle")
    before = canvas_mean(page)
    page.evaluate("window.untinted = window.svbrdf.viewer.pixels().slice()")
    frame = page.evaluate("window.svbrdf.viewer.frame")
    page.check("#show-confidence")
    page.wait_for_function(f"window.svbrdf.viewer.frame > {frame}")
    assert canvas_mean(page) != before
    tinted = page.evaluate("""() => {
        const now = window.svbrdf.viewer.pixels(), old = window.untinted;
        let changed = 0;
        for (let i = 0; i < now.length; i += 4)
            if (Math.abs(now[i] - old[i]) + Math.abs(now[i + 1] - old[i + 1]) + Math.abs(now[i + 2] - old[i + 2]) > 12)
                changed++;
        return changed / (now.length / 4);
    }""")
    manifest = api.session.get(api.root + job["links"]["manifest"].split("?")[0]).json()
    guess = manifest["method"]["confidence"]
    assert abs(tinted - guess["guess_fraction"]) < 0.05, (tinted, guess)
    assert f"({int(guess['guess_fraction'] * 100 + 0.5)} % of them)" in page.inner_text("#confidence-toggle")
    for warning in job["warnings"]:
        if warning["code"] == "not_stationary":       # the warning names the share the tint covers
            assert f"a guess over {guess['guess_fraction']:.0%}" in warning["message"], warning
    page.uncheck("#show-confidence")
    # the light follows the pointer
    box = page.locator("#viewer").bounding_box()
    frame = page.evaluate("window.svbrdf.viewer.frame")
    page.mouse.move(box["x"] + box["width"] * 0.2, box["y"] + box["height"] * 0.25)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.25, box["y"] + box["height"] * 0.3)
    page.mouse.up()
    page.wait_for_function(f"window.svbrdf.viewer.frame > {frame}")
    with page.expect_download() as download:
        page.click("#downloads a[data-name='material.glb']")
    path = tmp_path / "material.glb"
    download.value.save_as(path)
    check_glb(path)
    assert page.errors == []


def test_glb_download_opens_in_a_gltf_loader(page, api, capture_pair, tmp_path):
    """The one-tap download is a self-contained .glb: pygltflib reads it, Blender imports it when installed."""
    job = api.wait(api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()["id"])
    page.goto(f"/#/job/{job['id']}")
    wait_for_result(page)
    first = page.locator("#downloads a").first
    assert first.get_attribute("data-name") == "material.glb"
    assert "primary" in first.get_attribute("class")
    with page.expect_download() as download:
        first.click()
    path = tmp_path / "material.glb"
    download.value.save_as(path)
    assert path.stat().st_size == job["downloads"][0]["bytes"]
    check_glb(path, blender=True)


def tab_to(page, element_id, limit=12):
    """Press Tab until the element with ``element_id`` has the focus; it must show a visible focus ring."""
    for _ in range(limit):
        page.keyboard.press("Tab")
        if page.evaluate("document.activeElement.id") == element_id:
            style = page.evaluate("(() => { const s = getComputedStyle(document.activeElement);"
                                  " return [s.outlineStyle, s.outlineWidth]; })()")
            assert style[0] != "none" and style[1] != "0px", (element_id, style)
            return
    raise AssertionError(f"Tab never reached #{element_id}; focus is on {page.evaluate('document.activeElement.outerHTML')[:200]}")


def test_keyboard_only_completion_of_the_camera_app_path(page):
    """Without a camera: the method by arrow keys, then Tab and Enter only, photos from the camera app."""
    page.add_init_script(NO_CAMERA_JS)
    # Playwright turns on its file-chooser interception when a listener is added, without waiting for it:
    # a key press right after expect_file_chooser() could open the (headless, unseen) native chooser instead.
    page.on("filechooser", lambda chooser: None)
    page.goto("/")
    page.wait_for_selector(".choice input:checked")
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.name") == "method"  # the checked radio takes the focus
    first = page.evaluate("document.activeElement.value")
    seen = [first]
    for _ in range(6):
        if seen[-1] == "fake_pair":
            break
        page.keyboard.press("ArrowDown")  # a real radio group: the arrow moves the choice
        seen.append(page.evaluate("document.activeElement.value"))
        assert page.evaluate("document.querySelector('#methods input:checked').value") == seen[-1]
    assert seen[-1] == "fake_pair" and len(set(seen)) == len(seen)
    assert page.evaluate("window.svbrdf.method.name") == "fake_pair"
    tab_to(page, "start")
    page.keyboard.press("Enter")
    for role, name in (("flash", "point.jpg"), ("noflash", "ambient.jpg")):
        page.wait_for_function(f"document.body.dataset.step === 'camera' && window.svbrdf.role === '{role}'")
        assert not page.is_visible("#viewfinder") and not page.is_visible("#shutter")  # no dead viewfinder
        assert page.get_attribute("#camera-app", "class").startswith("primary")
        tab_to(page, "camera-app")
        with page.expect_file_chooser(timeout=10_000) as chooser:
            page.keyboard.press("Enter")
        chooser.value.set_files(str(TOWEL / name))
        wait_for_verdict(page)
        page.wait_for_selector("#accept:not([disabled])")
        tab_to(page, "accept")
        page.keyboard.press("Enter")
    wait_for_result(page)
    tab_to(page, "viewer")  # the relit view takes the keyboard too
    frame = page.evaluate("window.svbrdf.viewer.frame")
    page.keyboard.press("ArrowLeft")
    page.wait_for_function(f"window.svbrdf.viewer.frame > {frame}")
    assert page.errors == []


def _wide_photo(tmp_path):
    """The towel's no-flash photo cropped to 16:9 (800 x 450): the shape of a 3840 x 2160 live-camera frame."""
    from PIL import Image

    path = tmp_path / "wide.jpg"
    Image.open(TOWEL / "ambient.jpg").crop((0, 75, 800, 525)).save(path, quality=92)
    return path


def test_a_pair_from_the_camera_app_stays_one_pair(page, api, tmp_path):
    """Photo 1 from the camera app (no flash control): photo 2 is offered there too; a photo of another shape is
    refused at its review, before any upload, and the matching one ends in an accepted job."""
    page.goto("/")
    page.click(".choice[data-method='fake_pair']")
    page.click("#start")
    page.wait_for_selector("#camera-app.primary")
    page.set_input_files("#file-input", str(TOWEL / "point.jpg"))
    page.wait_for_selector("#accept:not([disabled]):not([hidden])")
    page.click("#accept")
    page.wait_for_function("window.svbrdf.role === 'noflash'")
    page.wait_for_selector("#camera-app.primary")
    assert not page.is_visible("#shutter")
    page.set_input_files("#file-input", str(_wide_photo(tmp_path)))
    verdict = wait_for_verdict(page)
    assert ["size_mismatch", "error"] in verdict, verdict
    assert page.is_hidden("#accept") and "different shapes" in page.inner_text("#review-checks")
    assert "primary" in page.get_attribute("#retake", "class")
    page.click("#retake")
    page.wait_for_selector("#camera-app.primary")
    page.set_input_files("#file-input", str(TOWEL / "ambient.jpg"))
    page.wait_for_selector("#accept:not([disabled]):not([hidden])")
    page.click("#accept")
    page.wait_for_function("location.hash.startsWith('#/job/')")
    assert api.wait(page.evaluate("location.hash.slice(6)"))["state"] == "succeeded"
    assert page.errors == []


def test_a_live_flash_photo_and_a_camera_app_photo_of_another_shape_are_refused_at_review(page, tmp_path):
    page.add_init_script(FLASH_CONTROL_JS)
    page.goto("/")
    page.click(".choice[data-method='fake_pair']")
    page.click("#start")
    page.wait_for_function("!document.getElementById('shutter').disabled"
                           " && document.getElementById('video').videoWidth > 0")
    shoot_live(page, "flash")
    wait_for_verdict(page)
    page.click("#accept")
    page.wait_for_function("window.svbrdf.role === 'noflash' && !document.getElementById('shutter').disabled")
    page.set_input_files("#file-input", str(_wide_photo(tmp_path)))
    verdict = wait_for_verdict(page)
    assert ["size_mismatch", "error"] in verdict, verdict
    assert "with this page's shutter" in page.inner_text("#review-checks")
    assert page.evaluate("location.hash") == "#/capture" and page.is_hidden("#accept")


def test_the_relit_views_focus_ring_is_not_clipped(page, api, capture_pair):
    """The wrapper clips its canvas to rounded corners: the ring is drawn inside the canvas, within that clip."""
    job = api.wait(api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()["id"])
    page.goto(f"/#/job/{job['id']}")
    wait_for_result(page)
    page.focus("#result-title")
    tab_to(page, "viewer", limit=4)
    ring = page.evaluate("""() => {
        const canvas = document.getElementById('viewer'), wrap = canvas.parentElement;
        const s = getComputedStyle(canvas), w = getComputedStyle(wrap);
        const out = parseFloat(s.outlineOffset) + parseFloat(s.outlineWidth);   // how far the ring reaches out
        const r = canvas.getBoundingClientRect(), c = wrap.getBoundingClientRect(), b = parseFloat(w.borderTopWidth);
        return {overflow: w.overflow, out, inside: r.left - out >= c.left + b - 0.5 && r.right + out <= c.right - b + 0.5
                && r.top - out >= c.top + b - 0.5 && r.bottom + out <= c.bottom - b + 0.5};
    }""")
    assert ring["overflow"] == "hidden" and ring["out"] <= 0 and ring["inside"], ring


def test_result_warnings_come_above_the_downloads(page, api):
    """A blank photo's warning goes with the job and is shown before the downloads."""
    from .conftest import jpeg_bytes
    import numpy as np

    blank = jpeg_bytes(np.full((384, 512, 3), 0.3, np.float32))
    job = api.wait(api.post_job(blank, method="fake_flash").json()["id"])
    assert "no_texture" in [w["code"] for w in job["warnings"]]
    page.goto(f"/#/job/{job['id']}")
    wait_for_result(page)
    tops = page.evaluate("[document.querySelector('#result-warnings li'), document.getElementById('downloads')]"
                         ".map(e => e.getBoundingClientRect().top)")
    assert tops[0] < tops[1], tops
    assert "blank" in page.inner_text("#result-warnings")
