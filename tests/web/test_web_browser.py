"""The phone page's parts in headless Chromium: the server's refusal shown as it is, the WebGL viewer.

The flow itself is in ``test_browser_flow.py``; jobs that survive a reload in
``test_browser_jobs.py``; layouts in ``test_browser_layout.py``; the photo
checks in ``test_browser_checks.py``.
"""

import base64
import io
import json

import numpy as np
from PIL import Image

from .conftest import ARTIFACTS, NO_CAMERA_JS, TOWEL


def test_rejected_upload_shows_the_servers_message(page, capture_pair, tmp_path, api):
    """Two photos of the same shape but not of the same spot: the server refuses the pair, the page says why.

    (A pair of different shapes is refused earlier, at the second photo's review: test_browser_flow.py.)
    """
    page.add_init_script(NO_CAMERA_JS)
    page.goto("/")
    page.click(".choice[data-method='fake_pair']")
    page.click("#start")
    flash, other = tmp_path / "flash.jpg", tmp_path / "other.jpg"
    flash.write_bytes(capture_pair["flash"])
    Image.open(TOWEL / "ambient.jpg").resize((512, 384)).save(other, quality=92)   # another spot
    for path in (flash, other):
        page.wait_for_selector("#camera-app.primary")
        page.set_input_files("#file-input", str(path))
        page.wait_for_selector("#accept:not([disabled]):not([hidden])")
        page.click("#accept")
    page.wait_for_function("document.body.dataset.step === 'error'")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "rejected-upload.png"), full_page=True)
    expected = api.post_job(capture_pair["flash"], other.read_bytes(), method="fake_pair").json()["error"]
    assert page.inner_text("#error-message") == expected["message"]
    assert expected["code"] == "not_aligned" and "not_aligned" in page.inner_text("#error-code")
    page.click("#error-home")
    page.wait_for_function("document.body.dataset.step === 'method'")


def server_render(maps8, width, height, focal, light):
    """server.material.render of 8-bit maps (the viewer's inputs) as 8-bit sRGB, (height, width, 3)."""
    from server.capture import linear_to_srgb, srgb_to_linear
    from server.material import SVBRDF, Camera, PointLight, render

    maps = {k: v.astype(np.float64) / 255 for k, v in maps8.items()}
    normal = maps["normal"] * 2 - 1
    material = SVBRDF(diffuse=srgb_to_linear(maps["diffuse"]), specular=srgb_to_linear(maps["specular"]),
                      roughness=maps["roughness"][..., 0], normal=normal / np.linalg.norm(normal, axis=-1, keepdims=True))
    camera = Camera(width, height, focal)
    expected = render(material, camera.surface_points(), camera.position, PointLight(light, light[2] ** 2))
    return np.round(linear_to_srgb(np.clip(expected, 0, 1)) * 255)


def viewer_pixels(page, urls, geometry, light, repeat=1):
    """Draw maps with client_web/viewer.js in a fresh canvas; returns its RGB (rows from the top)."""
    page.goto("/")
    page.wait_for_selector(".choice")
    page.evaluate("""async ([urls, geometry, light, repeat]) => {
        const { Viewer } = await import('/viewer.js');
        const canvas = document.createElement('canvas');
        document.body.append(canvas);
        const v = new Viewer(canvas);
        await v.load(urls, geometry, {repeat});
        v.light = light; v.draw();
        window.testViewer = v;
    }""", [urls, geometry, light, repeat])
    w, h = page.evaluate("[window.testViewer.canvas.width, window.testViewer.canvas.height]")
    pixels = np.array(page.evaluate("Array.from(window.testViewer.pixels())"), np.uint8).reshape(h, w, 4)
    return pixels[::-1, :, :3].astype(np.float64)  # WebGL rows start at the bottom


def test_viewer_matches_the_server_renderer(page, api, capture_pair):
    """The WebGL shader and server.material.render agree on the same (8-bit) maps."""
    job = api.wait(api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                                options=json.dumps({"roughness": 0.3})).json()["id"])
    light = [0.12, -0.08, 0.5]
    focal = 398.22222222222223
    shown = viewer_pixels(page, job["links"]["textures"], {"width": 512, "height": 384, "focalPx": focal}, light)
    maps = {}
    for name in ("diffuse", "specular", "roughness", "normal"):
        data = api.session.get(api.root + job["links"]["textures"][name], timeout=30).content
        maps[name] = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    difference = np.abs(shown - server_render(maps, 512, 384, focal, light))
    assert np.percentile(difference, 99) <= 2 and difference.mean() < 0.5, (difference.mean(), difference.max())


def png_data_url(array):
    buf = io.BytesIO()
    Image.fromarray(array).save(buf, "PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def test_viewer_repeats_a_tile_as_a_material(page):
    """A tiled result (one-shot) is drawn as the tile repeated 3 x 3 under one light: the server's render of np.tile."""
    rng = np.random.default_rng(0)
    rows, cols = np.mgrid[0:48, 0:64]
    bump = np.sin(2 * np.pi * cols / 64) * np.cos(2 * np.pi * rows / 48)  # periodic: seamless when repeated
    normal = np.stack([0.3 * bump, 0.2 * bump, np.ones_like(bump)], -1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    tile = {"diffuse": rng.integers(40, 200, (48, 64, 3)).astype(np.uint8),
            "specular": np.full((48, 64, 3), 60, np.uint8),
            "roughness": np.repeat(np.round(80 + 60 * (bump + 1)).astype(np.uint8)[..., None], 3, -1),
            "normal": np.round((normal + 1) / 2 * 255).astype(np.uint8)}
    light = [0.1, -0.05, 0.5]
    focal = 150.0
    shown = viewer_pixels(page, {k: png_data_url(v) for k, v in tile.items()},
                          {"width": 192, "height": 144, "focalPx": focal}, light, repeat=3)
    assert shown.shape == (144, 192, 3)
    tiled = {k: np.tile(v, (3, 3, 1)) for k, v in tile.items()}
    difference = np.abs(shown - server_render(tiled, 192, 144, focal, light))
    assert np.percentile(difference, 99) <= 2 and difference.mean() < 0.5, (difference.mean(), difference.max())


def test_time_left_and_sizes_in_words(page):
    """client_web/format.js: the progress line's time left and the downloads' sizes."""
    page.goto("/")
    page.wait_for_selector(".choice")
    words = page.evaluate("""async () => {
        const { timeLeft, formatBytes } = await import('/format.js');
        return {
            left: [null, undefined, NaN, 0, 4, 12, 38, 59, 60, 150, 3600].map(timeLeft),
            bytes: [null, 0, 999, 1000, 830_000, 2_400_000, 17_049_000, 150_000_000, 2.5e9].map(formatBytes),
        };
    }""")
    assert words["left"] == ["", "", "", "a few seconds left", "a few seconds left", "about 10 s left",
                             "about 40 s left", "about 1 min left", "about 1 min left", "about 3 min left",
                             "about 60 min left"]
    assert words["bytes"] == ["", "0 B", "999 B", "1.0 kB", "830 kB", "2.4 MB", "17.0 MB", "150 MB", "2.5 GB"]
