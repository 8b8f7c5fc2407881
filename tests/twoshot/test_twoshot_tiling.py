"""Step 1a: tile grid, master tile, working scale and the method's own input checks."""

import numpy as np
import pytest

from server.capture import CaptureError
from server.twoshot._checks import NoHighlight, check_highlight, highlight_contrast
from server.twoshot.tiling import MIN_TILES, TooFewTiles, plan_tiles, working_scale


def test_grid_is_centred_and_master_is_nearest_the_centre():
    t = plan_tiles((200, 270), tile=64)
    assert t.grid == (3, 4) and t.n_tiles == 12
    assert tuple(t.origins[0]) == (4, 7)                      # (200 - 192) / 2, (270 - 256) / 2
    r, c = t.master_origin
    assert abs(r + 31.5 - 99.5) <= 32 and abs(c + 31.5 - 134.5) <= 32
    rows, cols = t.window(t.master)
    assert (rows.stop - rows.start, cols.stop - cols.start) == (64, 64)


def test_explicit_master_and_record():
    t = plan_tiles((256, 256), tile=64, master=(0, 3), scale=0.5)
    assert t.master == 3 and t.master_origin == (0, 192)
    assert t.as_dict()["scale"] == 0.5 and t.as_dict()["grid"] == [4, 4]


@pytest.mark.parametrize("tile", [8, 64.0, True])
def test_bad_tile(tile):
    with pytest.raises(ValueError, match="tile"):
        plan_tiles((256, 256), tile=tile)


@pytest.mark.parametrize("master", [(4, 0), (0, -1), "centre"])
def test_bad_master(master):
    with pytest.raises(ValueError, match="master"):
        plan_tiles((256, 256), tile=64, master=master)


def test_too_few_tiles_is_a_capture_error():
    with pytest.raises(TooFewTiles, match=f"at least {MIN_TILES}") as info:
        plan_tiles((100, 200), tile=64)
    assert isinstance(info.value, CaptureError) and info.value.code == "too_few_tiles"


def test_working_scale():
    assert working_scale((768, 1024), 1024) == 1.0
    assert working_scale((1224, 1632), 1024) == pytest.approx(1024 / 1632)
    with pytest.raises(ValueError, match="working_side"):
        working_scale((10, 10), 4)


def test_highlight_seen_in_a_flash_pair(capture):
    info = check_highlight(capture.flash, capture.noflash)
    assert info["contrast"] > 0.5
    assert abs(info["peak"][0] - 0.5) < 0.25 and abs(info["peak"][1] - 0.5) < 0.25


def test_photo_without_the_flash_is_refused(capture):
    # a "flash" photo that is just the no-flash photo brighter: no flash light in it
    fake = np.clip(capture.noflash * 1.7, 0, 1)
    contrast, _ = highlight_contrast(fake, capture.noflash)
    assert contrast < 0.1
    with pytest.raises(NoHighlight, match="no light from the flash") as info:
        check_highlight(fake, capture.noflash)
    assert info.value.code == "no_highlight" and info.value.issue.value == pytest.approx(contrast)


