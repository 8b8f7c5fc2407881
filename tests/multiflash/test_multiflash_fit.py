"""The multi-flash photometric fit end to end (server.multiflash._fit.fit_maps) on rendered observations."""

import numpy as np
import pytest

from server.material import SVBRDF, PointLight, render
from server.multiflash._fit import FitMaps, fit_maps
from server.multiflash._observations import Observations, texel_points

SHAPE = (48, 64)
TEXEL = 0.8 / 64
ANGLES = (10.0, 15.0, 22.0, 30.0, 40.0)
AZIMUTHS = (0.0, 150.0, 260.0, 60.0, 200.0)
DISTANCES = (1.0, 0.95, 1.05, 1.1, 0.9)
EXPOSURES = (1.0, 0.7, 1.2, 1.4, 0.85)
OFFSET = np.array([0.02, 0.01, 0.0])
BORDER = 6
"""Columns on the left seen by the first photo only."""
CLIP_PHOTO = 0


def look_at(eye):
    """World-to-camera rotation (OpenCV axes) of a camera at ``eye`` looking at the origin, image x along world x."""
    z = -np.asarray(eye, np.float64) / np.linalg.norm(eye)
    y = np.array([0.0, -1.0, 0.0]) - np.dot([0.0, -1.0, 0.0], z) * z
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z])


def truth_maps(shape=SHAPE):
    """Two materials (a warm glossy left-and-top part, a cool rougher rest) with fine integrable bumps."""
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    second = (cols + 0.6 * rows) > 0.55 * shape[1] + 10
    diffuse = np.where(second[..., None], [0.12, 0.25, 0.45], [0.55, 0.32, 0.18])
    diffuse = diffuse * (1.0 + 0.15 * np.sin(rows / 2.3)[..., None] * np.cos(cols / 3.1)[..., None])
    height = 0.25 * np.sin(2 * np.pi * rows / 9.0) * np.cos(2 * np.pi * cols / 7.0)
    p, q = -np.gradient(height, axis=1), np.gradient(height, axis=0)
    normal = np.dstack([p, q, np.ones(shape)])
    return SVBRDF(diffuse=diffuse, specular=np.where(second[..., None], 0.05, 0.04) * np.ones(3),
                  roughness=np.where(second, 0.5, 0.3), normal=normal / np.linalg.norm(normal, axis=-1, keepdims=True))


def synthetic(count=5, *, truth=None, noise=0.01, rng=0, clip=True, border=True, guide=False):
    """Observations of ``truth`` from ``count`` of the cameras above, with the flash offset and exposures.

    Returns the Observations (nominal flash at the camera, exposures unknown) and the truth.
    """
    rng = np.random.default_rng(rng)
    truth = truth_maps() if truth is None else truth
    shape = truth.shape
    points = texel_points(shape, TEXEL)
    eyes, rotations, lights, images = [], [], [], []
    for i in range(count):
        theta, phi = np.radians(ANGLES[i]), np.radians(AZIMUTHS[i])
        eye = DISTANCES[i] * np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
        rotation = look_at(eye)
        light = eye + rotation.T @ OFFSET
        image = EXPOSURES[i] * render(truth, points, eye, PointLight(light), dtype=np.float64)
        image *= 1.0 + noise * rng.standard_normal(image.shape)
        image += 0.2 * noise * rng.standard_normal(image.shape)
        eyes.append(eye), rotations.append(rotation), lights.append(light), images.append(image)
    images = np.asarray(images, np.float32)
    seen = np.ones((count,) + shape, np.float32)
    if border:
        seen[1:, :, :BORDER] = 0.0
    clipped = np.zeros((count,) + shape, bool)
    if clip:
        level = np.float32(0.75 * images[CLIP_PHOTO].max())
        clipped[CLIP_PHOTO] = np.any(images[CLIP_PHOTO] >= level, axis=-1)
        images[CLIP_PHOTO][clipped[CLIP_PHOTO]] = np.minimum(images[CLIP_PHOTO][clipped[CLIP_PHOTO]], level)
    room = None
    if guide:
        room = (0.5 * (truth.diffuse + truth.specular) * np.array([1.0, 0.85, 0.6])).astype(np.float32)
    obs = Observations(images=images, seen=seen, clipped=clipped, texel_size=TEXEL, eyes=np.asarray(eyes),
                       lights=np.asarray(eyes), rotations=np.asarray(rotations), guide=room,
                       guide_seen=None if room is None else np.ones(shape, np.float32))
    return obs, truth
