import io
import os
import warnings

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from PIL import Image, ImageOps

from server.capture import (
    CaptureError,
    CorruptImage,
    ImageTooLarge,
    Photo,
    UnsupportedFormat,
    _decode,
    heif_supported,
    load_photo,
    srgb_to_linear,
)

FUZZ = settings(derandomize=True, database=None, max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])


def quadrants(rows=40, cols=60):
    """uint8 image with four flat colour quadrants, so orientation survives JPEG."""
    image = np.zeros((rows, cols, 3), np.uint8)
    image[: rows // 2, : cols // 2] = (250, 20, 20)
    image[: rows // 2, cols // 2 :] = (20, 250, 20)
    image[rows // 2 :, : cols // 2] = (20, 20, 250)
    image[rows // 2 :, cols // 2 :] = (240, 240, 240)
    return image


def corner_colours(srgb):
    """Mean colour of the four corner regions (top-left, top-right, bottom-left, bottom-right)."""
    rows, cols = srgb.shape[:2]
    r, c = rows // 4, cols // 4
    return np.array([srgb[:r, :c].mean((0, 1)), srgb[:r, -c:].mean((0, 1)),
                     srgb[-r:, :c].mean((0, 1)), srgb[-r:, -c:].mean((0, 1))])


def test_jpeg_exif_orientation_and_tags(synth, tmp_path):
    image = quadrants()
    exif = synth.make_exif(orientation=6, focal_mm=4.25, focal_35mm=26, exposure_s=0.01, iso=200, flash=0x19,
                           make="ACME", model="Phone 1")
    path = tmp_path / "shot.jpg"
    path.write_bytes(synth.encode(image, "JPEG", exif=exif, quality=95))
    photo = load_photo(path)
    assert photo.size == (40, 60)  # 6: rotated 90 degrees clockwise for display
    assert photo.format == "JPEG" and photo.source_name == "shot.jpg" and photo.bit_depth == 8
    expected = corner_colours(np.rot90(image, -1).astype(float))
    assert np.abs(corner_colours(photo.srgb.astype(float)) - expected).max() < 12
    assert photo.exif == {
        "focal_length_mm": 4.25, "focal_length_35mm": 26.0, "exposure_time_s": 0.01, "iso": 200.0,
        "flash_fired": True, "make": "ACME", "model": "Phone 1", "orientation": 6,
    }


@pytest.mark.parametrize("orientation", range(1, 9))
def test_every_orientation_matches_exif_transpose(synth, orientation):
    image = np.random.default_rng(orientation).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    data = synth.encode(image, "PNG", exif=synth.make_exif(orientation=orientation))
    expected = np.asarray(ImageOps.exif_transpose(Image.open(io.BytesIO(data))))
    photo = load_photo(data)
    assert_array_equal(photo.srgb, expected)
    assert photo.exif["orientation"] == orientation


@pytest.mark.parametrize("orientation", [3, 5, 6, 8])
def test_16bit_png_orientation(synth, orientation):
    image = np.random.default_rng(0).integers(0, 65536, (6, 9, 3), dtype=np.uint16)
    png = cv2.imencode(".png", image[:, :, ::-1])[1].tobytes()
    photo = load_photo(synth.with_exif_chunk(png, synth.make_exif(orientation=orientation)))
    reference = np.asarray(ImageOps.exif_transpose(
        Image.open(io.BytesIO(synth.encode((image[:, :, 0] >> 8).astype(np.uint8), "PNG",
                                           exif=synth.make_exif(orientation=orientation))))))
    assert_array_equal(np.round(photo.srgb[:, :, 0] * 65535).astype(np.uint16) >> 8, reference)


def test_png_8bit_exact():
    image = np.random.default_rng(1).integers(0, 256, (12, 10, 3), dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, "PNG")
    photo = load_photo(buffer.getvalue())
    assert_array_equal(photo.srgb, image)
    assert_array_equal(photo.linear, srgb_to_linear(image))
    assert photo.linear.dtype == np.float32 and photo.linear.shape == (12, 10, 3)
    assert photo.source_name == "<bytes>"


def test_png_16bit_rgb_keeps_full_depth():
    image = np.random.default_rng(2).integers(0, 65536, (8, 11, 3), dtype=np.uint16)
    photo = load_photo(cv2.imencode(".png", image[:, :, ::-1])[1].tobytes())
    assert photo.bit_depth == 16 and photo.srgb.dtype == np.float32
    assert_allclose(photo.srgb, image / 65535.0, atol=1e-7)
    assert_allclose(photo.linear, srgb_to_linear(image), atol=1e-7)


def test_png_16bit_grey_and_rgba():
    grey = np.random.default_rng(3).integers(0, 65536, (5, 6), dtype=np.uint16)
    photo = load_photo(cv2.imencode(".png", grey)[1].tobytes())
    assert photo.bit_depth == 16
    assert_allclose(photo.srgb, np.repeat(grey[:, :, None], 3, 2) / 65535.0, atol=1e-7)
    rgba = np.random.default_rng(4).integers(0, 65536, (5, 6, 4), dtype=np.uint16)
    photo = load_photo(cv2.imencode(".png", rgba)[1].tobytes())
    assert_allclose(photo.srgb, rgba[:, :, 2::-1] / 65535.0, atol=1e-7)


@pytest.mark.parametrize("mode", ["L", "RGBA", "P", "LA", "1"])
def test_other_modes_become_rgb(mode):
    image = Image.fromarray(quadrants(8, 8)).convert(mode)
    buffer = io.BytesIO()
    image.save(buffer, "PNG")
    photo = load_photo(buffer.getvalue())
    assert photo.linear.shape == (8, 8, 3)
    assert_array_equal(photo.srgb, np.asarray(image.convert("RGB")))


def test_linear_colorspace(synth):
    image = np.random.default_rng(5).integers(0, 256, (6, 6, 3), dtype=np.uint8)
    photo = load_photo(synth.encode(image, "PNG"), colorspace="linear")
    assert_allclose(photo.linear, image / 255.0, atol=1e-7)
    assert photo.colorspace == "linear" and photo.srgb.dtype == np.float32


def test_sources_path_bytes_and_files(synth, tmp_path):
    data = synth.encode(quadrants(8, 8), "PNG")
    path = tmp_path / "a.png"
    path.write_bytes(data)
    expected = load_photo(data).srgb
    with open(path, "rb") as handle:
        from_file = load_photo(handle)
        assert not handle.closed
    stream = io.BytesIO(b"junk" + data)
    stream.seek(4)

    class Pipe:  # read() only, not seekable
        def __init__(self, payload):
            self._buffer = io.BytesIO(payload)

        def read(self, *args):
            return self._buffer.read(*args)

    for photo in (load_photo(str(path)), load_photo(path), from_file, load_photo(stream),
                  load_photo(Pipe(data)), load_photo(bytearray(data)), load_photo(memoryview(data))):
        assert_array_equal(photo.srgb, expected)
    assert load_photo(path).source_name == "a.png"
    assert from_file.source_name == "a.png"
    assert load_photo(data, name="upload.png").source_name == "upload.png"


def test_arguments_checked(synth, tmp_path):
    data = synth.encode(quadrants(8, 8), "PNG")
    with pytest.raises(ValueError, match="colorspace"):
        load_photo(data, colorspace="rec2020")
    with pytest.raises(ValueError, match="max_pixels"):
        load_photo(data, max_pixels=0)
    with pytest.raises(ValueError, match="source"):
        load_photo(12345)
    text = tmp_path / "t.txt"
    text.write_text("hello")
    with open(text) as handle, pytest.raises(ValueError, match="binary"):
        load_photo(handle)
    with pytest.raises(FileNotFoundError):
        load_photo(tmp_path / "missing.jpg")


def test_empty_input():
    with pytest.raises(CorruptImage, match="empty") as info:
        load_photo(b"")
    assert info.value.code == "corrupt_image"


@pytest.mark.parametrize("fmt, keep", [("JPEG", 0.5), ("JPEG", 0.05), ("PNG", 0.5), ("PNG", 0.1)])
def test_truncated_files(synth, fmt, keep):
    image = (synth.texture((64, 64), np.random.default_rng(0)) * 255).astype(np.uint8)
    data = synth.encode(image, fmt)
    with pytest.raises(CorruptImage, match="damaged or incomplete"):
        load_photo(data[: int(len(data) * keep)])


def test_text_file_and_random_bytes(tmp_path):
    text = tmp_path / "notes.jpg"  # the name says JPEG; the content decides
    text.write_text("this is not a photo\n" * 20)
    with pytest.raises(UnsupportedFormat, match="not an image"):
        load_photo(text)
    with pytest.raises(UnsupportedFormat):
        load_photo(np.random.default_rng(0).bytes(4000))


def test_other_image_format_named(synth):
    with pytest.raises(UnsupportedFormat, match="GIF"):
        load_photo(synth.encode(quadrants(8, 8), "GIF"))
    with pytest.raises(UnsupportedFormat, match="TIFF"):
        load_photo(synth.encode(quadrants(8, 8), "TIFF"))


def test_max_pixels(synth):
    data = synth.encode(quadrants(40, 60), "JPEG")
    with pytest.raises(ImageTooLarge, match="megapixels") as info:
        load_photo(data, max_pixels=1000)
    assert info.value.code == "image_too_large"
    assert load_photo(data, max_pixels=2400).size == (60, 40)


def test_bomb_header_rejected_before_decoding(synth):
    bomb = synth.png_header_only(30000, 30000)  # 900 megapixels declared in ~100 bytes
    assert len(bomb) < 200
    with pytest.raises(ImageTooLarge):
        load_photo(bomb)


@pytest.mark.parametrize("side", [10000, 14000, 50000])
def test_pillow_bomb_guard_also_applies(synth, side):
    # Above Pillow's MAX_IMAGE_PIXELS (about 89 megapixels) its warning, and above twice that
    # its error, must both come out as ImageTooLarge, even with our own limit switched off.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ImageTooLarge):
            load_photo(synth.png_header_only(side, side), max_pixels=None)


@given(st.binary(max_size=2048))
@FUZZ
def test_fuzz_random_bytes_only_capture_errors(data):
    try:
        photo = load_photo(data)
    except CaptureError:
        return
    assert isinstance(photo, Photo)


def _seed_files():
    image = np.random.default_rng(9).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    out = []
    for fmt in ("JPEG", "PNG"):
        buffer = io.BytesIO()
        Image.fromarray(image).save(buffer, fmt)
        out.append(buffer.getvalue())
    return out


@given(st.sampled_from(_seed_files()), st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=8),
       st.integers(0, 10**6))
@FUZZ
def test_fuzz_damaged_files_only_capture_errors(data, flips, cut):
    damaged = bytearray(data)
    for position, value in flips:
        damaged[position % len(damaged)] = value
    damaged = bytes(damaged[: max(1, len(damaged) - cut % len(damaged))])
    try:
        photo = load_photo(damaged)
    except CaptureError:
        return
    assert photo.linear.dtype == np.float32 and np.isfinite(photo.linear).all()


@pytest.mark.skipif(not heif_supported(), reason="pillow-heif not installed")
def test_heif_decodes_with_orientation(synth):
    image = quadrants(32, 48)
    data = synth.encode(image, "HEIF", exif=synth.make_exif(orientation=6, focal_35mm=24), quality=95)
    photo = load_photo(data)
    assert photo.format == "HEIF" and photo.size == (32, 48)
    assert photo.exif["orientation"] == 6 and photo.exif["focal_length_35mm"] == 24.0
    expected = corner_colours(np.rot90(image, -1).astype(float))
    assert np.abs(corner_colours(photo.srgb.astype(float)) - expected).max() < 25


def test_heif_without_pillow_heif_says_so(monkeypatch):
    monkeypatch.setattr(_decode, "heif_supported", lambda: False)
    fake = b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00mif1heic" + os.urandom(64)
    with pytest.raises(UnsupportedFormat, match="pillow-heif") as info:
        load_photo(fake, name="IMG_0001.HEIC")
    assert "IMG_0001.HEIC" in str(info.value)


def test_error_as_dict():
    error = CorruptImage("broken")
    assert error.as_dict() == {"code": "corrupt_image", "message": "broken"}
    assert isinstance(error, ValueError) and error.issue is None
