"""The blur measure on the repository's real photos blurred at several sigmas: monotone, and the verdicts.

Each photo (tests/data/real, all at most 1024 px long, so the analysis size is the photo's own size and
sigma is in its pixels) is blurred in sRGB by a Gaussian of sigma 0, 2, 4, 8 and 16 px and saved as JPEG
(quality 90, as a phone would) or PNG, then loaded and checked as an upload is.
"""

from pathlib import Path

import cv2
import numpy as np
import pytest

from server.capture import DEFAULT_LIMITS, blur_px, check_photo, load_photo

REAL = Path(__file__).resolve().parents[1] / "data" / "real"
PHOTOS = sorted([*REAL.glob("*/*.jpg"), *REAL.glob("*/*.png")])
SIGMAS = (0, 2, 4, 8, 16)


def _blurred_upload(path, sigma, fmt):
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if sigma:
        image = cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    ok, data = cv2.imencode(f".{fmt}", image, [cv2.IMWRITE_JPEG_QUALITY, 90] if fmt == "jpg" else [])
    assert ok
    return load_photo(data.tobytes(), name=path.name)


def test_there_are_real_photos():
    assert len(PHOTOS) == 15 and all(max(cv2.imread(str(p)).shape[:2]) <= DEFAULT_LIMITS.analysis_side
                                     for p in PHOTOS)


@pytest.mark.parametrize("fmt", ["jpg", "png"])
@pytest.mark.parametrize("path", PHOTOS, ids=lambda p: p.name)
def test_blur_rises_with_sigma_and_sigma_8_is_refused_or_warned(path, fmt):
    checks = [check_photo(_blurred_upload(path, sigma, fmt), "flash") for sigma in SIGMAS]
    values = [check.measures["blur_px"] for check in checks]
    assert all(b > a or b == a == 0 for a, b in zip(values, values[1:])), values     # 0: sharper than measurable
    verdicts = [{i.severity for i in check.issues if i.code == "blurred"} for check in checks]
    assert verdicts[0] == set(), f"sharp photo measured {values[0]} px"
    assert verdicts[3] and verdicts[4], values         # sigma 8 and 16: a warning or an error
    assert "error" in verdicts[4] or values[4] >= 2 * values[0]


def test_blur_px_of_a_step_edge_follows_the_blur():
    edge = np.zeros((256, 256), np.float32)
    edge[:, 128:] = 1.0
    noise = np.random.default_rng(0).uniform(0, 1, (256, 256)).astype(np.float32)
    scene = 0.5 * edge + 0.5 * cv2.GaussianBlur(noise, (0, 0), 1.0)
    values = [blur_px(cv2.GaussianBlur(scene, (0, 0), s)) for s in (1.0, 3.0, 6.0, 12.0)]
    assert values == sorted(values) and values[-1] > 8


def test_no_content_is_not_judged():
    flat = load_photo(cv2.imencode(".png", np.full((200, 200, 3), 128, np.uint8))[1].tobytes())
    check = check_photo(flat)
    assert check.measures["blur_px"] is None and not [i for i in check.issues if i.code == "blurred"]
