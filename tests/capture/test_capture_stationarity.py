"""The stationarity measure every method warns with: which tiles do not look like the rest."""

import numpy as np
import pytest

from server.capture import NOT_STATIONARY_AREA, stationarity_issue, stationarity_map


def _textured(shape=(128, 256), colour=(0.3, 0.2, 0.1), rng=0):
    noise = np.clip(1.0 + 0.2 * np.random.default_rng(rng).standard_normal(shape + (1,)), 0.2, None)
    return (noise * np.array(colour)).astype(np.float32)


def test_one_material_is_alike_everywhere_whatever_its_shading():
    image = _textured() * np.linspace(0.4, 1.2, 256, dtype=np.float32)[None, :, None]   # flash fall-off
    found = stationarity_map(image, 64)
    assert found.fraction == 0.0 and found.tiles == 8 and found.likeness.min() == 1.0
    assert stationarity_issue(found) is None


def test_unlike_colour_or_contrast_is_found_and_warned_about():
    image = _textured()
    image[:, 128:] = _textured(colour=(0.1, 0.2, 0.3))[:, 128:]        # another colour in half the photo
    found = stationarity_map(image, 64)
    assert found.fraction == pytest.approx(0.5)
    assert found.likeness[:, :128].all() != found.likeness[:, 128:].any()  # one half is the reference
    issue = stationarity_issue(found, photo="pair", where="The tint marks those parts.")
    assert issue.code == "not_stationary" and issue.severity == "warning" and issue.photo == "pair"
    assert issue.value == pytest.approx(0.5) and issue.threshold == NOT_STATIONARY_AREA
    assert "50% of the photo" in issue.message and "The tint marks" in issue.message
    flat = _textured()
    colour = np.array((0.3, 0.2, 0.1), np.float32)
    flat[:64, :64] = np.clip(colour + (flat[:64, :64] - colour) * 3.0, 0.0, None)   # much more contrast in one tile
    assert stationarity_map(flat, 64).fraction == pytest.approx(1 / 8)
    assert stationarity_issue(stationarity_map(flat, 64)) is None        # under NOT_STATIONARY_AREA


def test_the_reference_tile_and_the_valid_pixels():
    image = _textured()
    image[:, 192:] = _textured(colour=(0.1, 0.2, 0.3))[:, 192:]
    assert stationarity_map(image, 64).fraction == pytest.approx(0.25)
    assert stationarity_map(image, 64, reference=(10, 200)).fraction == pytest.approx(0.75)   # the odd one named
    valid = np.ones(image.shape[:2], bool)
    valid[:, 192:] = False
    assert stationarity_map(image, 64, valid=valid).fraction == 0.0


@pytest.mark.parametrize("image, tile, match", [(np.zeros((64, 64)), 16, "image must be"),
                                                (np.zeros((64, 64, 3)), 4, "tile must be")])
def test_bad_arguments(image, tile, match):
    with pytest.raises(ValueError, match=match):
        stationarity_map(image, tile)
