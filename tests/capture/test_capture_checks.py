import dataclasses

import cv2
import numpy as np
import pytest

from server.capture import (
    DEFAULT_LIMITS,
    Alignment,
    AlignmentError,
    Blurred,
    CaptureError,
    CheckLimits,
    ImageTooSmall,
    Issue,
    OverExposed,
    Photo,
    SizeMismatch,
    TooDark,
    align_pair,
    check_flash_photo,
    check_pair,
    load_photo,
    validate_capture,
)

SMALL = dataclasses.replace(DEFAULT_LIMITS, min_side_flash_only=64, min_side_pair=64)


def codes(issues):
    return [(issue.code, issue.severity) for issue in issues]


@pytest.fixture
def good(synth):
    return Photo.from_array(synth.flash_photo((128, 128)))


@pytest.fixture
def pair(synth):
    flash, noflash = synth.flash_pair((120, 160), synth.similarity((120, 160)), seed=1)
    return Photo.from_array(flash), Photo.from_array(noflash)


def test_good_flash_photo_has_no_issues(good):
    assert check_flash_photo(good) == []
    assert validate_capture(good) == []


def test_black_photo_is_too_dark():
    black = Photo.from_array(np.zeros((128, 128, 3), np.uint8), colorspace="srgb")
    issues = check_flash_photo(black)
    assert codes(issues) == [("too_dark", "error")]
    assert issues[0].value == 0.0 and issues[0].threshold == DEFAULT_LIMITS.dark_level
    with pytest.raises(TooDark, match="almost black") as info:
        validate_capture(black)
    assert info.value.code == "too_dark" and info.value.issue == issues[0]
    assert isinstance(info.value, CaptureError) and isinstance(info.value, ValueError)


def test_dim_photo_is_too_dark(synth):
    dim = Photo.from_array(synth.flash_photo((128, 128)) * 0.02)
    assert ("too_dark", "error") in codes(check_flash_photo(dim))


@pytest.mark.parametrize("sigma, severity", [(6.0, "warning"), (12.0, "error")])
def test_blurred_photo(synth, sigma, severity):
    blurred = Photo.from_array(cv2.GaussianBlur(synth.flash_photo((128, 128)), (0, 0), sigma))
    issues = check_flash_photo(blurred)
    assert codes(issues) == [("blurred", severity)]
    assert issues[0].value >= issues[0].threshold
    if severity == "error":
        with pytest.raises(Blurred, match="blurred"):
            validate_capture(blurred)
    else:
        assert codes(validate_capture(blurred)) == [("blurred", "warning")]


@pytest.mark.parametrize("gain, severity", [(5.0, "warning"), (12.0, "error")])
def test_clipped_highlight(synth, gain, severity):
    clipped = Photo.from_array(synth.flash_photo((128, 128), gain=gain))
    issues = [issue for issue in check_flash_photo(clipped) if issue.code == "clipped_highlight"]
    assert codes(issues) == [("clipped_highlight", severity)]
    assert 0 < issues[0].value <= 1
    if severity == "error":
        with pytest.raises(OverExposed, match="overexposed") as info:
            validate_capture(clipped)
        assert info.value.code == "clipped_highlight"


def test_clipped_8bit_file(synth):
    image = np.clip(synth.flash_photo((128, 128), gain=12.0) * 255, 0, 255).astype(np.uint8)
    photo = load_photo(synth.encode(image, "PNG"), colorspace="linear")
    assert ("clipped_highlight", "error") in codes(check_flash_photo(photo))


@pytest.mark.parametrize("centre, warned", [((0.1, 0.1), True), ((0.9, 0.85), True), ((0.5, 0.5), False),
                                            ((0.35, 0.6), False)])
def test_highlight_off_centre(synth, centre, warned):
    photo = Photo.from_array(synth.flash_photo((128, 128), centre=centre))
    issues = check_flash_photo(photo)
    assert (("highlight_off_centre", "warning") in codes(issues)) is warned


def test_flat_photo_is_blank_but_has_no_highlight_or_blur_finding():
    flat = Photo.from_array(np.full((128, 128, 3), 0.4, np.float32))
    assert codes(check_flash_photo(flat)) == [("no_texture", "warning")]


def test_too_small():
    tiny = Photo.from_array(np.full((100, 140, 3), 0.4, np.float32))
    issues = check_flash_photo(tiny)
    assert codes(issues) == [("too_small", "error")]
    assert (issues[0].value, issues[0].threshold) == (100.0, 128.0)
    assert codes(check_flash_photo(tiny, min_side=64)) == [("no_texture", "warning")]
    with pytest.raises(ImageTooSmall, match="100 pixels|140 x 100") as info:
        validate_capture(tiny)
    assert info.value.code == "too_small"


def test_pair_minimum_is_larger(pair):
    flash, noflash = pair
    with pytest.raises(ImageTooSmall):
        validate_capture(flash, noflash)  # 120 px < the two-shot minimum of 384
    assert validate_capture(flash, noflash, limits=SMALL) == []
    assert validate_capture(flash, noflash, min_side=100) == []


def test_good_pair(pair):
    flash, noflash = pair
    assert check_pair(flash, noflash, limits=SMALL) == []
    alignment = align_pair(flash, noflash)
    assert check_pair(flash, noflash, alignment=alignment, limits=SMALL) == []


def test_size_mismatch(synth):
    flash = Photo.from_array(synth.flash_photo((128, 160)))
    rotated = Photo.from_array(synth.flash_photo((160, 128), seed=1))
    issues = check_pair(flash, rotated, limits=SMALL)
    assert codes(issues) == [("size_mismatch", "error")]
    assert issues[0].photo == "pair"
    with pytest.raises(SizeMismatch, match="different shapes") as info:
        validate_capture(flash, rotated, limits=SMALL)
    assert info.value.code == "size_mismatch"


def test_same_aspect_different_size_is_fine(synth):
    flash, noflash = synth.flash_pair((160, 200), synth.similarity((160, 200)), seed=2)
    half = cv2.resize(noflash, (100, 80), interpolation=cv2.INTER_AREA)
    assert check_pair(Photo.from_array(flash), Photo.from_array(half), limits=SMALL) == []


def test_unrelated_pair_not_aligned(synth):
    flash = Photo.from_array(synth.flash_pair((120, 160), np.eye(3), seed=3)[0])
    other = Photo.from_array(synth.flash_pair((120, 160), np.eye(3), seed=4)[1])
    issues = check_pair(flash, other, limits=SMALL)
    assert codes(issues) == [("not_aligned", "error")]
    assert "Hold the phone still" in issues[0].message
    with pytest.raises(AlignmentError, match="same spot") as info:
        validate_capture(flash, other, limits=SMALL)
    assert info.value.code == "not_aligned" and info.value.issue is not None


def _alignment_like(alignment, **changes):
    return dataclasses.replace(alignment, **changes)


def test_residual_and_correlation_limits(pair):
    flash, noflash = pair
    alignment = align_pair(flash, noflash)
    sloppy = _alignment_like(alignment, residual_px=5.0)  # 5 px on a 160 px photo
    issues = check_pair(flash, noflash, alignment=sloppy, limits=SMALL)
    assert codes(issues) == [("not_aligned", "error")]
    assert issues[0].value == pytest.approx(5.0 / 160) and issues[0].threshold == SMALL.max_residual
    weak = _alignment_like(alignment, correlation=0.05)
    assert codes(check_pair(flash, noflash, alignment=weak, limits=SMALL)) == [("not_aligned", "error")]


def test_dark_noflash(pair):
    flash, noflash = pair
    black = Photo.from_array(np.zeros_like(noflash.linear))
    issues = check_pair(flash, black, limits=SMALL)
    assert codes(issues) == [("too_dark", "error")] and issues[0].photo == "noflash"


def test_exif_flash_tag_contradictions(pair):
    flash, noflash = pair
    unfired = Photo.from_array(flash.linear, exif={"flash_fired": False})
    fired = Photo.from_array(noflash.linear, exif={"flash_fired": True})
    assert codes(check_flash_photo(unfired, min_side=64)) == [("flash_not_fired", "warning")]
    issues = validate_capture(unfired, fired, limits=SMALL)
    assert [(issue.code, issue.photo) for issue in issues] == [("flash_not_fired", "flash"),
                                                               ("flash_not_fired", "noflash")]


def test_strict_false_returns_errors(synth):
    black = Photo.from_array(np.zeros((128, 128, 3), np.float32))
    rotated = Photo.from_array(synth.flash_photo((160, 128)))
    issues = validate_capture(black, rotated, strict=False, limits=SMALL)
    assert ("too_dark", "error") in codes(issues) and ("size_mismatch", "error") in codes(issues)


def test_issue_and_limits_validation():
    issue = Issue("blurred", "warning", "m", 0.7, 0.6)
    assert issue.as_dict() == {"code": "blurred", "severity": "warning", "message": "m", "value": 0.7,
                               "threshold": 0.6, "photo": "flash"}
    with pytest.raises(ValueError, match="severity"):
        Issue("blurred", "fatal", "m")
    with pytest.raises(ValueError, match="photo"):
        Issue("blurred", "error", "m", photo="both")
    with pytest.raises(ValueError, match="clip_level"):
        CheckLimits(clip_level=-1)
    with pytest.raises(ValueError, match="warning thresholds"):
        CheckLimits(blur_warning=0.9, blur_error=0.8)


def test_arguments_checked(good, pair):
    with pytest.raises(ValueError, match="photo"):
        check_flash_photo(np.zeros((8, 8, 3)))
    with pytest.raises(ValueError, match="limits"):
        check_flash_photo(good, limits={"dark_level": 0.1})
    with pytest.raises(ValueError, match="alignment"):
        check_pair(*pair, alignment="yes")
    with pytest.raises(ValueError, match="alignment"):
        validate_capture(good, alignment=object())


def test_alignment_type_exported():
    assert dataclasses.is_dataclass(Alignment)


def test_real_flash_photos_pass(real_data):
    paths = sorted((real_data / "flash_single").glob("*.png"))
    assert paths
    for path in paths:
        photo = load_photo(path, colorspace="linear")
        issues = validate_capture(photo)  # raises on any error
        assert all(issue.severity == "warning" for issue in issues), (path.name, issues)


def test_real_towel_pair_passes(real_data):
    folder = real_data / "flash_pair_towel"
    flash, noflash = load_photo(folder / "point.jpg"), load_photo(folder / "ambient.jpg")
    assert validate_capture(flash, noflash) == []
    swapped = validate_capture(noflash, flash)  # EXIF says which one had the flash
    assert ("flash_not_fired", "warning") in codes(swapped)
