"""The method's own checks (server.multiflash.method): the flash highlight of every photo."""

import numpy as np
import pytest

from server.capture import CaptureError, Photo
from server.multiflash.method import _highlight_warnings


def _photo(highlight):
    rows, cols = np.mgrid[0:120, 0:160]
    texture = 0.2 + 0.02 * np.sin(cols / 3.0) * np.cos(rows / 4.0)
    spot = highlight * np.exp(-((rows - 60) ** 2 + (cols - 80) ** 2) / 300.0)
    return Photo.from_array(np.repeat((texture + spot)[..., None], 3, axis=2).astype(np.float32))


def test_a_later_photo_without_flash_is_a_warning_and_the_first_is_refused():
    warnings = _highlight_warnings([_photo(0.6), _photo(0.0)])
    assert [(w["code"], w["photo"]) for w in warnings] == [("no_highlight", 1)]
    assert "Flash photo 2 of 2" in warnings[0]["message"]
    with pytest.raises(CaptureError, match="Flash photo 1 of 2 shows no light from the flash") as error:
        _highlight_warnings([_photo(0.0), _photo(0.6)])
    assert error.value.code == "no_highlight"
