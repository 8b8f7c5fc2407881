import io

import numpy as np
import pytest
from numpy.testing import assert_allclose
from PIL import Image
from PIL.TiffImagePlugin import IFDRational

from server.capture import EXIF_KEYS, Photo, exposure_scale, focal_px, linear_to_srgb, load_photo


def photo_with(synth, rows=30, cols=40, **tags):
    image = np.full((rows, cols, 3), 128, np.uint8)
    return load_photo(synth.encode(image, "JPEG", exif=synth.make_exif(**tags)))


def test_focal_from_35mm_equivalent(synth):
    photo = photo_with(synth, focal_35mm=26, focal_mm=4.2)
    focal = focal_px(photo)
    assert focal.from_exif and focal.focal_35mm == 26.0
    assert focal.px == pytest.approx(26 / 36 * 40)


def test_focal_uses_long_side_after_rotation(synth):
    photo = photo_with(synth, orientation=8, focal_35mm=36)
    assert photo.size == (30, 40)
    assert focal_px(photo).px == pytest.approx(40.0)


def test_focal_default_when_missing(synth):
    photo = photo_with(synth, focal_mm=4.2)  # real focal length alone gives no field of view
    focal = focal_px(photo)
    assert not focal.from_exif and focal.focal_35mm == 28.0
    assert focal.px == pytest.approx(28 / 36 * 40)
    px, f35, from_exif = focal_px(photo, default_35mm=50.0)
    assert (px, f35, from_exif) == (pytest.approx(50 / 36 * 40), 50.0, False)
    with pytest.raises(ValueError, match="default_35mm"):
        focal_px(photo, default_35mm=0)


def test_implausible_values_are_missing(synth):
    photo = photo_with(synth, focal_35mm=0, exposure_s=IFDRational(1, 0), iso=0, orientation=42)
    assert photo.exif["focal_length_35mm"] is None
    assert photo.exif["exposure_time_s"] is None and photo.exif["iso"] is None
    assert photo.exif["orientation"] == 1
    assert not focal_px(photo).from_exif
    assert exposure_scale(photo) is None


def test_exposure_scale(synth):
    photo = photo_with(synth, exposure_s=IFDRational(1, 50), iso=400)
    assert exposure_scale(photo) == pytest.approx(8.0)
    assert exposure_scale(photo_with(synth, iso=400)) is None


@pytest.mark.parametrize("flash, fired", [(0x00, False), (0x01, True), (0x10, False), (0x19, True), (0x18, False)])
def test_flash_bit(synth, flash, fired):
    assert photo_with(synth, flash=flash).exif["flash_fired"] is fired


def test_no_exif_gives_all_keys():
    buffer = io.BytesIO()
    Image.new("RGB", (8, 8)).save(buffer, "PNG")
    exif = load_photo(buffer.getvalue()).exif
    assert tuple(exif) == EXIF_KEYS
    assert exif["orientation"] == 1 and all(exif[key] is None for key in EXIF_KEYS if key != "orientation")


def test_text_tags_cleaned(synth):
    photo = photo_with(synth, make="ACME\x00\x00", model="  X1  ")
    assert photo.exif["make"] == "ACME" and photo.exif["model"] == "X1"


def test_real_towel_exif(real_data):
    photo = load_photo(real_data / "flash_pair_towel" / "point.jpg")
    assert photo.exif["make"] == "HUAWEI" and photo.exif["flash_fired"] is True
    assert focal_px(photo) == (pytest.approx(27 / 36 * 800), 27.0, True)
    assert exposure_scale(photo) == pytest.approx(0.1 * 100)
    assert load_photo(real_data / "flash_pair_towel" / "ambient.jpg").exif["flash_fired"] is False


class TestFromArray:
    def test_linear_float(self):
        image = np.random.default_rng(0).random((4, 5, 3)).astype(np.float32)
        photo = Photo.from_array(image)
        assert_allclose(photo.linear, image)
        assert_allclose(photo.srgb, linear_to_srgb(image))
        assert photo.size == (5, 4) and photo.bit_depth == 32 and photo.format is None

    def test_srgb_uint8_and_grey(self):
        grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
        photo = Photo.from_array(grey, colorspace="srgb", exif={"iso": 100.0}, source_name="g")
        assert photo.srgb.dtype == np.uint8 and photo.linear.shape == (3, 4, 3)
        assert photo.exif["iso"] == 100.0 and photo.exif["orientation"] == 1 and photo.source_name == "g"

    def test_clipped_and_read_only(self):
        photo = Photo.from_array(np.full((2, 2, 3), 1.5))
        assert photo.linear.max() == 1.0
        with pytest.raises(ValueError):
            photo.linear[0, 0, 0] = 0.0

    @pytest.mark.parametrize("bad", [np.zeros((2, 2, 4)), np.zeros((2,)), np.zeros((0, 3, 3)),
                                     np.full((2, 2, 3), np.nan), np.zeros((2, 2, 3), np.int32)])
    def test_rejects(self, bad):
        with pytest.raises(ValueError, match="image"):
            Photo.from_array(bad)

    def test_rejects_unknown_exif_and_colorspace(self):
        with pytest.raises(ValueError, match="exif"):
            Photo.from_array(np.zeros((2, 2, 3)), exif={"lens": "x"})
        with pytest.raises(ValueError, match="colorspace"):
            Photo.from_array(np.zeros((2, 2, 3)), colorspace="p3")

    def test_constructor_checks_shapes(self):
        with pytest.raises(ValueError, match="linear"):
            Photo(np.zeros((2, 2, 3)), np.zeros((2, 2, 3)))
        with pytest.raises(ValueError, match="srgb"):
            Photo(np.zeros((2, 2, 3), np.float32), np.zeros((2, 3, 3)))
