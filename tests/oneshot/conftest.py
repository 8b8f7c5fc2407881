"""Fixtures: small synthetic captures and a real flash photo (the descriptor's models: tests/conftest.py)."""

import numpy as np
import pytest

from server.material import Camera


@pytest.fixture(scope="session")
def synthetic_capture():
    """A small synthetic flash photo of a stationary material: (photo (H, W, 3) linear, camera, truth)."""
    from server.synth import MATERIALS, synth_capture

    material = MATERIALS["leather"]((128, 128), rng=3)
    camera = Camera.from_fov(128, 128, 50.0)
    capture = synth_capture(material, camera=camera, rng=3, degrade=False, n_heldout=2)
    return np.asarray(capture.flash, np.float32), camera, capture


@pytest.fixture
def real_photo(real_data):
    """(photo, camera) of a real flash_single photo (linear, 45-degree field of view)."""
    from server.capture import load_photo

    photo = load_photo(real_data / "flash_single" / "IMG_20180115_135508.png", colorspace="linear")
    return photo, Camera.from_fov(photo.width, photo.height, 45.0)
