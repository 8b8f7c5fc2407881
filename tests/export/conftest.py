"""Shared fixtures for the export tests: small random materials (24 x 32) and tolerances."""

import numpy as np
import pytest

from server.material import SVBRDF, Camera

SHAPE = (24, 32)


def random_svbrdf(rng, *, anisotropic, shape=SHAPE):
    """A random GGX material with unit normals tilted up to ~40 degrees; rotations span (-2 pi, 2 pi)."""
    rows, cols = shape
    normal = np.concatenate([rng.uniform(-0.8, 0.8, (rows, cols, 2)), np.ones((rows, cols, 1))], -1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return SVBRDF(diffuse=rng.uniform(0.0, 1.0, (rows, cols, 3)),
                  specular=rng.uniform(0.0, 1.0, (rows, cols, 3)),
                  roughness=rng.uniform(0.05, 1.0, (rows, cols)),
                  normal=normal,
                  anisotropy=rng.uniform(0.0, 1.0, (rows, cols)) if anisotropic else None,
                  anisotropy_rotation=rng.uniform(-2 * np.pi, 2 * np.pi, (rows, cols)) if anisotropic else None,
                  metadata={"method": {"name": "test", "iterations": 3}, "quality": {"rmse": 0.01}})


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(params=[False, True], ids=["isotropic", "anisotropic"])
def maps(request, rng):
    return random_svbrdf(rng, anisotropic=request.param)


@pytest.fixture
def aniso(rng):
    return random_svbrdf(rng, anisotropic=True)


@pytest.fixture
def camera():
    return Camera.from_focal_35mm(SHAPE[1], SHAPE[0])


def step(bits):
    """Half a code step of a ``bits``-bit image."""
    return 0.5 / (2**bits - 1)


def tolerances(bits):
    """Worst-case read-back error per map of a ``bits``-bit PNG.

    Colour maps: half a step times the largest slope of the sRGB decoding curve
    (2.4 / 1.055 at 1) plus float32 rounding. Normals: a step per component before renormalising.
    Rotation: the angle error of a direction whose components are off by a step.
    """
    h = step(bits)
    return {"diffuse": 2.28 * h + 1e-6, "specular": 2.28 * h + 1e-6, "roughness": h + 1e-7,
            "normal": 4 * h, "anisotropy": h + 1e-7, "anisotropy_rotation": 4 * h}


def angle_difference(a, b):
    """Wrapped difference of two angle arrays, in [0, pi]."""
    return np.abs(np.angle(np.exp(1j * (np.asarray(a, np.float64) - np.asarray(b, np.float64)))))


def assert_maps_close(got, want, bits):
    """Every map of ``got`` within the ``bits``-bit tolerance of ``want`` (bits=None: exact)."""
    assert got.shape == want.shape
    assert got.is_anisotropic == want.is_anisotropic
    tol = tolerances(bits) if bits else None
    for name, expected in want.maps().items():
        actual = getattr(got, name)
        assert actual.dtype == np.float32, name
        if name == "anisotropy_rotation" and bits:
            err = angle_difference(actual, expected).max()
        else:
            err = np.abs(actual.astype(np.float64) - expected).max()
        limit = tol[name] if tol else (2e-7 if name == "normal" else 0.0)
        assert err <= limit, f"{name}: max error {err:.3g} > {limit:.3g}"
