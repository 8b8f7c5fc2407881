"""Shared fixtures for the material tests: small random materials and geometries."""

import numpy as np
import pytest

from server.material import SVBRDF, Camera, PointLight

SHAPE = (6, 7)


def random_svbrdf(rng, model, *, anisotropic=True, shape=SHAPE, exponent=None):
    """A random material with tilted, non-unit normals (within ~35 degrees of +z)."""
    rows, cols = shape
    tilt = rng.uniform(-0.7, 0.7, (rows, cols, 2))
    normal = np.concatenate([tilt, np.ones((rows, cols, 1))], -1)
    normal *= rng.uniform(0.8, 1.2, (rows, cols, 1))
    m = SVBRDF(diffuse=rng.uniform(0.05, 0.9, (rows, cols, 3)),
               specular=rng.uniform(0.02, 0.9, (rows, cols, 3)),
               roughness=rng.uniform(0.25, 0.9, (rows, cols)),
               normal=normal,
               anisotropy=rng.uniform(0.0, 0.9, (rows, cols)) if anisotropic else None,
               anisotropy_rotation=rng.uniform(-np.pi, np.pi, (rows, cols)) if anisotropic else None,
               model=model)
    if exponent is not None:
        m.metadata["model_a_exponent"] = exponent
    return m


def random_geometry(rng, shape=SHAPE, n_lights=3):
    """Texel points of a 60-degree camera, an off-centre eye and random lights above the sample."""
    cam = Camera.from_fov(shape[1], shape[0], 60.0)
    eye = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(0.8, 1.5)])
    lights = [PointLight((rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(0.5, 1.5)),
                         tuple(rng.uniform(0.5, 2.0, 3))) for _ in range(n_lights)]
    return cam.surface_points(), eye, lights


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)
