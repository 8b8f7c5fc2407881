"""``POST /api/v1/checks`` with a ``reference``: how much of a shot lands on the first shot of a series.

The towel flash photo against crops of itself as the reference: the photo
lies inside the whole photo (overlap 1), half of it inside the left half, a
quarter inside the left quarter (below ``MIN_OVERLAP``: a ``low_overlap``
warning, the photo still ``ok``).
"""

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from server.capture import MIN_OVERLAP

TOKEN = "a-test-token-of-24-chars"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
TOWEL = Path(__file__).resolve().parents[1] / "data" / "real" / "flash_pair_towel" / "point.jpg"
OTHER = Path(__file__).resolve().parents[1] / "data" / "real" / "flash_single" / "IMG_6950.png"


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from server.web import create_app

    app = create_app({"DATA_DIR": str(tmp_path_factory.mktemp("checks")), "BACKGROUND": False, "API_TOKEN": TOKEN})
    yield app
    app.extensions["svbrdf.jobs"].close()


def _jpeg(image):
    """JPEG bytes small enough that a request of two stays in memory (the test client spools larger ones
    to a temporary file it leaves open)."""
    buffer = io.BytesIO()
    image.save(buffer, "JPEG", quality=80)
    return buffer.getvalue()


def _towel_left(width):
    """The left ``width`` columns of the towel photo (800 x 600), as JPEG bytes."""
    return _jpeg(Image.open(TOWEL).convert("RGB").crop((0, 0, width, 600)))


PHOTO = _towel_left(800)


def _post(app, photo, reference, **fields):
    form = dict(fields, photo=(io.BytesIO(photo), "photo.jpg"))
    if reference is not None:
        form["reference"] = (io.BytesIO(reference), "reference.jpg")
    return app.test_client().post("/api/v1/checks", data=form, headers=AUTH, content_type="multipart/form-data")


def test_without_a_reference_there_is_no_overlap(app):
    body = _post(app, PHOTO, None).get_json()
    assert body["ok"] is True and "overlap" not in body


@pytest.mark.parametrize("width, share", [(800, 1.0), (400, 0.5)])
def test_the_share_of_the_photo_on_the_reference(app, width, share):
    response = _post(app, PHOTO, _towel_left(width))
    assert response.status_code == 200
    body = response.get_json()
    overlap = body["overlap"]
    assert overlap["ok"] is True and overlap["overlap"] == pytest.approx(share, abs=0.03)
    assert overlap["inliers"] >= 24 and f"{round(100 * overlap['overlap'])} %" in overlap["message"]
    assert body["ok"] is True and "low_overlap" not in [w["code"] for w in body["warnings"]]


def test_too_little_overlap_is_a_warning_that_leaves_the_photo_usable(app):
    body = _post(app, PHOTO, _towel_left(200)).get_json()
    overlap = body["overlap"]
    assert overlap["ok"] is False and overlap["overlap"] == pytest.approx(0.25, abs=0.03)
    warning = next(w for w in body["warnings"] if w["code"] == "low_overlap")
    assert warning["message"] == overlap["message"] and "Only 25 %" in warning["message"]
    assert warning["value"] == overlap["overlap"] and warning["threshold"] == MIN_OVERLAP
    assert body["ok"] is True and body["errors"] == []


def test_a_photo_of_something_else_is_not_placed(app):
    other = _jpeg(Image.open(OTHER).convert("RGB").resize((800, 600)))
    body = _post(app, other, PHOTO).get_json()
    assert body["overlap"]["ok"] is False and body["overlap"]["overlap"] == 0
    assert "could not be placed on the first photo" in body["overlap"]["message"]
    assert "low_overlap" in [w["code"] for w in body["warnings"]]


def test_an_undecodable_photo_has_its_own_error_and_no_overlap(app):
    body = _post(app, PHOTO[:2000], PHOTO).get_json()
    assert body["ok"] is False and body["errors"][0]["code"] == "corrupt_image"
    assert body["overlap"] is None


@pytest.mark.parametrize("reference, words", [
    (bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)), "is not an image that can be read"),
    (PHOTO[:2000], ""),
    (b"", "is empty"),
], ids=["not-an-image", "truncated", "empty"])
def test_a_bad_reference_is_a_400_that_says_so(app, reference, words):
    response = _post(app, PHOTO, reference)
    assert response.status_code == 400
    error = response.get_json()["error"]
    assert error["code"] == "bad_reference" and error["field"] == "reference"
    assert error["message"].startswith("The reference photo (the first shot of the series) ")
    assert words in error["message"]


def test_the_photos_own_request_errors_come_first(app):
    response = _post(app, PHOTO, b"", role="ambient")
    assert response.status_code == 400 and response.get_json()["error"]["code"] == "bad_options"
