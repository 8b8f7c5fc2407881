"""``/api/v1/checks``: the thresholds of server.capture (GET) and its checks of one photo (POST)."""

import dataclasses
import io
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from server.capture import DEFAULT_LIMITS, CheckLimits, srgb_to_linear

from .conftest import jpeg_bytes

TOKEN = "a-test-token-of-24-chars"


@pytest.fixture
def app(tmp_path):
    from server.web import create_app

    app = create_app({"DATA_DIR": str(tmp_path), "BACKGROUND": False, "API_TOKEN": TOKEN})
    yield app
    app.extensions["svbrdf.jobs"].close()


def test_the_thresholds_are_those_of_server_capture(app):
    response = app.test_client().get("/api/v1/checks", headers={"Authorization": f"Bearer {TOKEN}"})
    assert response.status_code == 200
    limits = response.get_json()["limits"]
    assert limits == dataclasses.asdict(DEFAULT_LIMITS)
    assert set(limits) == {field.name for field in dataclasses.fields(CheckLimits)}


def test_the_thresholds_need_the_token_like_the_rest_of_the_api(app):
    assert app.test_client().get("/api/v1/checks").status_code == 401


def test_the_documented_saturation_code_matches_the_linear_level():
    """checks_api and the page convert clip_level (linear) to the first saturated 8-bit code: 253 for 0.98."""
    linear = srgb_to_linear(np.arange(256) / 255)
    assert int(np.argmax(linear >= DEFAULT_LIMITS.clip_level)) == 253


# ---------------------------------------------------------------- POST /checks: the server's checks of one photo

AUTH = {"Authorization": f"Bearer {TOKEN}"}
TOWEL = Path(__file__).resolve().parents[1] / "data" / "real" / "flash_pair_towel" / "point.jpg"


def _post(app, data, filename="photo.jpg", **fields):
    form = dict(fields)
    if data is not None:
        form["photo"] = (io.BytesIO(data), filename)
    return app.test_client().post("/api/v1/checks", data=form, headers=AUTH, content_type="multipart/form-data")


def _jpeg(array):
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, "JPEG", quality=90)
    return buffer.getvalue()


def test_a_good_photo_passes_with_its_measures(app, capture_pair):
    response = _post(app, capture_pair["flash"], method="oneshot")
    assert response.status_code == 200
    body = response.get_json()
    assert body["ok"] is True and body["errors"] == []
    assert body["measures"]["width"] == 512 and body["measures"]["blur_px"] is not None


@pytest.mark.parametrize("data, code", [
    (bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)), "unsupported_format"),
    (TOWEL.read_bytes()[:2000], "corrupt_image"),
    (None, None),
])
def test_undecodable_photos_are_refused_with_the_servers_code(app, data, code):
    if data is None:          # a tiny photo: too small for either method
        data = _jpeg(np.full((36, 48, 3), 128, np.uint8))
        code = "too_small"
    body = _post(app, data).get_json()
    assert body["ok"] is False and body["errors"][0]["code"] == code and body["errors"][0]["message"]


def test_the_check_and_the_submission_agree(app):
    """A photo POST /checks refuses is refused by POST /jobs with the same code and message."""
    small = _jpeg(np.full((36, 48, 3), 128, np.uint8))
    check = _post(app, small, method="oneshot").get_json()["errors"][0]
    job = app.test_client().post("/api/v1/jobs", data={"flash": (io.BytesIO(small), "f.jpg"), "method": "oneshot"},
                                 headers=AUTH, content_type="multipart/form-data").get_json()["error"]
    assert (check["code"], check["message"]) == (job["code"], job["message"])


def test_the_method_sets_the_smallest_side(app, capture_pair):
    middle = cv2.resize(capture_pair["flash_linear"], (320, 240), interpolation=cv2.INTER_AREA)
    data = jpeg_bytes(middle)
    assert _post(app, data, method="oneshot").get_json()["ok"] is True
    pair = _post(app, data, method="twoshot", role="noflash").get_json()
    assert pair["ok"] is False and pair["errors"][0]["code"] == "too_small"


def test_a_towel_photo_blurred_by_sigma_8_is_warned_about_or_refused(app):
    image = cv2.GaussianBlur(cv2.imread(str(TOWEL)), (0, 0), 8)
    blurred = _post(app, cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes(),
                    method="oneshot").get_json()
    assert "blurred" in [issue["code"] for issue in blurred["errors"] + blurred["warnings"]]
    sharp = _post(app, TOWEL.read_bytes(), method="oneshot").get_json()
    assert "blurred" not in [issue["code"] for issue in sharp["errors"] + sharp["warnings"]]


@pytest.mark.parametrize("fields, code, status", [
    ({}, "missing_photo", 400), ({"role": "ambient"}, "bad_options", 400), ({"method": "nope"}, "unknown_method", 400),
    ({"colour": "red"}, "unknown_field", 400),
])
def test_bad_check_requests_are_400(app, capture_pair, fields, code, status):
    data = None if not fields else capture_pair["flash"]
    response = _post(app, data, **fields)
    assert response.status_code == status and response.get_json()["error"]["code"] == code


def test_the_check_needs_the_token(app, capture_pair):
    response = app.test_client().post("/api/v1/checks", data={"photo": (io.BytesIO(capture_pair["flash"]), "p.jpg")},
                                      content_type="multipart/form-data")
    assert response.status_code == 401


BLANK = {"grey": (128, 128, 128), "green": (40, 200, 60)}
"""Uniform frames: what a covered lens, a blank wall or a camera's test colour gives."""


@pytest.mark.parametrize("colour", BLANK)
@pytest.mark.parametrize("role", ["flash", "noflash"])
def test_a_blank_photo_is_warned_about(app, colour, role):
    frame = np.empty((600, 800, 3), np.uint8)
    frame[...] = BLANK[colour]
    noise = np.random.default_rng(0).normal(0, 1.5, frame.shape)       # a little sensor noise
    body = _post(app, _jpeg(np.clip(frame + noise, 0, 255).astype(np.uint8)), method="twoshot", role=role).get_json()
    warning = next(w for w in body["warnings"] if w["code"] == "no_texture")
    assert body["measures"]["texture"] < DEFAULT_LIMITS.texture_warning
    assert ("blank" if role == "flash" else "no texture") in warning["message"]


def test_a_real_looking_photo_has_no_texture_warning(app, capture_pair):
    for role in ("flash", "noflash"):
        body = _post(app, capture_pair[role], method="twoshot", role=role).get_json()
        assert "no_texture" not in [w["code"] for w in body["warnings"]], body
    towel = _post(app, TOWEL.read_bytes(), method="oneshot").get_json()
    assert towel["measures"]["texture"] > 2 * DEFAULT_LIMITS.texture_warning


def test_job_submission_gives_the_same_blank_photo_warning(app):
    blank = _jpeg(np.full((600, 800, 3), 128, np.uint8))
    check = next(w for w in _post(app, blank, method="oneshot").get_json()["warnings"] if w["code"] == "no_texture")
    job = app.test_client().post("/api/v1/jobs", data={"flash": (io.BytesIO(blank), "f.jpg"), "method": "oneshot"},
                                 headers=AUTH, content_type="multipart/form-data")
    assert job.status_code == 202, job.get_json()
    warnings = [w for w in job.get_json()["warnings"] if w["code"] == "no_texture"]
    assert [w["message"] for w in warnings] == [check["message"]]
