"""Small synthetic captures shared by the two-shot tests (192 x 256 photos, 64-pixel tiles)."""

import numpy as np
import pytest

from server.capture import Capture, Photo
from server.material import Camera
from server.synth import MATERIALS, synth_capture

SHAPE = (192, 256)
TILE = 64
FAST = {"tile_px": TILE, "initial_iterations": 4, "final_iterations": 3, "match_iterations": 3,
        "refine_iterations": 2}
"""Options of a quick two-shot run on the small captures."""


def make_capture(family="leather", *, shape=SHAPE, seed=1, **params):
    material = MATERIALS[family](shape, rng=seed, **params)
    camera = Camera.from_focal_35mm(shape[1], shape[0])
    return synth_capture(material, camera=camera, rng=seed, n_heldout=2)


@pytest.fixture(scope="session")
def capture():
    """A degraded leather capture: misaligned JPEG pair with noise and vignetting."""
    return make_capture("leather", feature_px=12.0)


@pytest.fixture(scope="session")
def photos(capture):
    return Photo.from_array(capture.flash), Photo.from_array(capture.noflash)


@pytest.fixture(scope="session")
def run(capture, photos):
    """One quick two-shot run on the capture: ``(FitResult, [(stage, fraction), ...])``."""
    from server import twoshot

    stages = []
    out = twoshot.fit(Capture(*photos, camera=capture.camera),
                      progress=lambda stage, fraction: stages.append((stage, fraction)), **FAST)
    return out, stages


def periodic_image(shape, period, *, seed=0):
    """A smooth random grey texture repeating every ``period`` pixels in both directions."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    base = gaussian_filter(rng.random((period, period)), 1.5, mode="wrap")
    reps = (-(-shape[0] // period), -(-shape[1] // period))
    return np.tile(base, reps)[: shape[0], : shape[1]]
