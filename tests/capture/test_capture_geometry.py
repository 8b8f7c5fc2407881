"""server.capture.read_geometry and CaptureGeometry: the capture.json of a multi-photo capture."""

import json

import numpy as np
import pytest

from conftest import flash_photo
from server.capture import BadGeometry, CaptureGeometry, Photo, read_capture, read_geometry


def _document(files=("a.png", "b.png")):
    return {"sample_size_m": 0.068, "rectified": True,
            "photos": [{"file": f, "camera_m": [0.01 * i, 0, 0.3], "light_m": [0.01 * i + 0.005, 0, 0.3]}
                       for i, f in enumerate(files)]}


def test_a_document_is_read_and_matched_to_the_photos_by_name():
    geometry = read_geometry(json.dumps(_document()).encode())
    assert isinstance(geometry, CaptureGeometry) and geometry.rectified and geometry.sample_size_m == 0.068
    swapped = geometry.for_photos(["/photos/b.png", "/photos/a.png"])
    assert [p.file for p in swapped.photos] == ["b.png", "a.png"] and swapped.photos[0].camera_m == (0.01, 0.0, 0.3)
    assert geometry.for_photos([None, None]) is geometry           # unnamed photos (uploads): in order
    assert read_geometry(geometry.as_dict()) == geometry


@pytest.mark.parametrize("document, words", [
    (b"{not json", "not JSON"),
    ([1, 2], "JSON object"),
    ({"photos": []}, "'photos'"),
    ({"photos": [{"camera_m": [0, 0], "light_m": [0, 0, 1]}]}, "'camera_m' must be three numbers"),
    ({"photos": [{"camera_m": [0, 0, "x"], "light_m": [0, 0, 1]}]}, "three numbers"),
    ({"photos": [{"camera_m": [0, 0, -0.3], "light_m": [0, 0, 1]}]}, "camera is on or below the sample plane"),
    ({"photos": [{"camera_m": [0, 0, 0.3], "light_m": [0, 0, 0]}]}, "flash is on or below"),
    ({"photos": [{"camera_m": [0, 0, 0.3], "light_m": [0, 0, 0.3]}], "sample_size_m": -1}, "sample_size_m"),
    ({"photos": [{"camera_m": [0, 0, 0.3], "light_m": [0, 0, 0.3]}], "rectified": "yes"}, "'rectified'"),
    (_document(("a.png", "a.png")), "twice"),
])
def test_a_bad_document_names_its_field(document, words):
    with pytest.raises(BadGeometry, match=words) as info:
        read_geometry(document)
    assert info.value.code == "bad_geometry" and info.value.field == "geometry"


def test_entries_that_do_not_fit_the_photos_are_refused():
    geometry = read_geometry(_document())
    with pytest.raises(BadGeometry, match="names b.png, not among the photos"):
        geometry.for_photos(["a.png", "c.png"])
    with pytest.raises(BadGeometry, match="lists 2 photos for 3 flash photos"):
        geometry.for_photos([None, None, None])


def test_read_capture_carries_the_geometry_in_the_photos_order():
    photos = [Photo.from_array(flash_photo((384, 512), seed=s)) for s in (0, 1)]
    capture = read_capture(photos, geometry=_document())
    assert [p.file for p in capture.geometry.photos] == ["a.png", "b.png"]
    assert capture.record()["geometry"]["rectified"] is True
    with pytest.raises(BadGeometry, match="lists 2 photos for 1"):
        read_capture(photos[:1], geometry=_document())
