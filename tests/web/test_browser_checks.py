"""The phone shows the server's verdict on each photo (POST /api/v1/checks) before "Use photo".

Errors block (only "Retake" is left), warnings offer "Use anyway". Only the
decoding runs on the phone, for when the server cannot be asked.
"""

import io

import numpy as np
import pytest
from PIL import Image, ImageFilter

from .conftest import NO_CAMERA_JS, TOWEL, jpeg_bytes


def server_verdict(api, data, role="flash"):
    answer = api.session.post(api.base + "/checks", files={"photo": ("photo.jpg", data, "image/jpeg")},
                              data={"role": role}, timeout=60)
    assert answer.status_code == 200, answer.text
    return answer.json()


def review(page, path, method="fake_pair"):
    """Pick ``path`` as the flash photo through the camera-app path; returns the review's [(code, class)]."""
    page.add_init_script(NO_CAMERA_JS)
    page.goto("/")
    page.click(f".choice[data-method='{method}']")
    page.click("#start")
    page.wait_for_selector("#camera-app.primary")
    page.set_input_files("#file-input", str(path))
    page.wait_for_selector("#review-checks li:not(.pending)")
    return page.eval_on_selector_all("#review-checks li", "els => els.map(e => [e.dataset.code, e.className])")


def blocked(page):
    return page.is_hidden("#accept") and "primary" in page.get_attribute("#retake", "class")


def towel_blurred(sigma):
    """The towel flash photo blurred by a Gaussian of ``sigma`` pixels, as JPEG bytes."""
    image = Image.open(TOWEL / "point.jpg").convert("RGB")
    if sigma:
        image = image.filter(ImageFilter.GaussianBlur(sigma))
    buf = io.BytesIO()
    image.save(buf, "JPEG", quality=92)
    return buf.getvalue()


def test_a_tiny_photo_is_refused_with_the_servers_message(page, api, capture_pair, tmp_path):
    path = tmp_path / "tiny.jpg"
    path.write_bytes(jpeg_bytes(np.ascontiguousarray(capture_pair["flash_linear"][::8, ::8][:36, :48])))
    with Image.open(path) as image:
        assert image.size == (48, 36)
    expected = server_verdict(api, path.read_bytes())
    assert not expected["ok"] and [e["code"] for e in expected["errors"]] == ["too_small"]
    assert review(page, path) == [["too_small", "error"]]
    assert page.inner_text("#review-checks") == expected["errors"][0]["message"]
    assert blocked(page)
    assert page.errors == []


@pytest.mark.parametrize("method, refused", [("fake_pair", True), ("fake_flash", False)])
def test_the_smallest_side_is_the_methods(page, capture_pair, tmp_path, method, refused):
    """A 256 x 192 photo is too small for a pair method (384 px) and large enough for a flash-only one (128 px)."""
    path = tmp_path / "small.jpg"
    path.write_bytes(jpeg_bytes(np.ascontiguousarray(capture_pair["flash_linear"][::2, ::2])))
    checks = dict(review(page, path, method))
    assert (checks.get("too_small") == "error") is refused, checks


def test_random_bytes_named_jpg_are_refused(page, api, tmp_path):
    path = tmp_path / "photo.jpg"
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 50_000, dtype=np.uint8).tobytes())
    expected = server_verdict(api, path.read_bytes())
    assert not expected["ok"]
    codes = review(page, path)
    assert codes == [[e["code"], "error"] for e in expected["errors"]]
    assert page.inner_text("#review-checks") == expected["errors"][0]["message"]
    assert blocked(page)
    assert page.is_hidden("#review-img")  # no broken-image icon
    assert page.errors == []


@pytest.mark.parametrize("sigma", [8])
def test_a_blurred_photo_is_refused_or_warned_about(page, api, tmp_path, sigma):
    path = tmp_path / "blurred.jpg"
    path.write_bytes(towel_blurred(sigma))
    checks = dict(review(page, path))
    assert checks.get("blurred") in ("warning", "error"), checks
    if checks["blurred"] == "warning":
        assert page.inner_text("#accept") == "Use anyway"
    else:
        assert blocked(page)
    assert page.errors == []


def test_the_sharp_towel_photo_passes(page, tmp_path):
    path = tmp_path / "sharp.jpg"
    path.write_bytes(towel_blurred(0))
    checks = dict(review(page, path))
    assert "error" not in checks.values() and "blurred" not in checks, checks
    assert page.is_visible("#accept") and not page.is_disabled("#accept")


def test_without_the_server_only_decoding_is_judged(page, tmp_path):
    page.route("**/api/v1/checks", lambda route: route.abort() if route.request.method == "POST" else route.continue_())
    junk = tmp_path / "junk.jpg"
    junk.write_bytes(b"not a photo at all" * 100)
    assert review(page, junk) == [["undecodable", "error"]]
    assert blocked(page)
    page.click("#retake")
    page.wait_for_selector("#camera-app.primary")
    page.set_input_files("#file-input", str(TOWEL / "point.jpg"))
    page.wait_for_selector("#review-checks li:not(.pending)")
    assert page.eval_on_selector_all("#review-checks li", "els => els.map(e => [e.dataset.code, e.className])") \
        == [["checks_unavailable", "warning"]]
    assert "server checks it" in page.inner_text("#review-checks")
    assert page.inner_text("#accept") == "Use photo"
    assert page.errors == []
