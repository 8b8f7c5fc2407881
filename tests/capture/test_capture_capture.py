"""server.capture.read_capture and Capture: the photos of one reconstruction, decoded, checked, with the camera."""

import numpy as np
import pytest

from conftest import encode, flash_pair, flash_photo, make_exif, similarity
from server.capture import Capture, ImageTooSmall, Photo, read_capture
from server.material import Camera


def _srgb_bytes(linear, **exif):
    from server.capture import linear_to_srgb

    return encode((linear_to_srgb(linear) * 255).round().astype(np.uint8), "JPEG", quality=95,
                  exif=make_exif(**exif) if exif else None)


def test_one_flash_photo_from_bytes_with_the_focal_length_from_exif():
    capture = read_capture(_srgb_bytes(flash_photo((384, 512)), focal_35mm=26))
    assert len(capture.flash) == 1 and capture.guide is None and capture.photo is capture.flash[0]
    assert capture.focal_35mm == 26 and capture.focal_from_exif
    assert capture.camera.focal_px == pytest.approx(26 / 36 * 512)
    record = capture.record()
    assert [p["size"] for p in record["flash"]] == [[512, 384]] and record["guide"] is None


def test_several_flash_photos_in_order_with_a_guide_and_the_callers_focal_length():
    flash, noflash = flash_pair((384, 512), similarity((384, 512), shift=(3.0, -2.0), angle_deg=0.5))
    photos = [Photo.from_array(flash), Photo.from_array(flash_photo((384, 512), seed=1, centre=(0.5, 0.4)))]
    geometry = {"photos": [{"camera_m": [0.0, 0.0, 0.3], "light_m": [0.0, 0.01, 0.3]}] * 2}
    capture = read_capture(photos, Photo.from_array(noflash), focal_35mm=30.0, geometry=geometry)
    assert capture.flash == tuple(photos) and capture.guide is not None and len(capture.geometry.photos) == 2
    assert capture.focal_35mm == 30.0 and not capture.focal_from_exif
    assert all("photo" in issue for issue in capture.issues)       # with several photos each warning names its photo


def test_a_bad_photo_is_refused_with_its_place():
    small = Photo.from_array(flash_photo((64, 96)))
    with pytest.raises(ImageTooSmall, match="^Flash photo 2 of 2: The flash photo is only 96 x 64"):
        read_capture([Photo.from_array(flash_photo((384, 512))), small])
    with pytest.raises(ImageTooSmall, match="^The flash photo is only"):
        read_capture(small)


def test_a_capture_holds_photos_and_a_camera():
    photo = Photo.from_array(flash_photo((48, 64)))
    camera = Camera.from_focal_35mm(64, 48)
    assert Capture(photo, camera=camera).flash == (photo,)
    with pytest.raises(ValueError, match="each a server.capture.Photo"):
        Capture(np.zeros((48, 64, 3), np.float32), camera=camera)
    with pytest.raises(ValueError, match="at least one|one or more"):
        Capture((), camera=camera)
    with pytest.raises(ValueError, match="camera"):
        Capture(photo)
    with pytest.raises(ValueError, match="guide"):
        Capture(photo, np.zeros((48, 64, 3)), camera=camera)
