"""The multi-flash photometric fit end to end (server.multiflash._fit.fit_maps) on rendered observations."""

import dataclasses
import json

import numpy as np
import pytest

from server.material import SVBRDF, PointLight, render
from server.multiflash._fit import FitMaps, fit_maps
from server.multiflash._fit_model import CHROMA_BASIS
from server.multiflash._fit_start import flat_geometry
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
HALF_DIAGONAL = 21.6 / 26.0
"""Tangent of a 26 mm-equivalent lens's half-diagonal field of view: a radius of 1 in the photo."""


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


def synthetic(count=5, *, truth=None, noise=0.01, rng=0, clip=True, border=True, guide=False, vignetting=None):
    """Observations of ``truth`` from ``count`` of the cameras above, with the flash offset and exposures.

    With ``vignetting`` k, every photo is darkened by ``1 - k rho**2`` and the
    observations carry the radii ``rho`` (a 26 mm-equivalent lens).
    Returns the Observations (nominal flash at the camera, exposures unknown) and the truth.
    """
    rng = np.random.default_rng(rng)
    truth = truth_maps() if truth is None else truth
    shape = truth.shape
    points = texel_points(shape, TEXEL)
    eyes, rotations, lights, images, radii = [], [], [], [], []
    for i in range(count):
        theta, phi = np.radians(ANGLES[i]), np.radians(AZIMUTHS[i])
        eye = DISTANCES[i] * np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
        rotation = look_at(eye)
        light = eye + rotation.T @ OFFSET
        image = EXPOSURES[i] * render(truth, points, eye, PointLight(light), dtype=np.float64)
        camera = np.einsum("ij,hwj->hwi", rotation, points - eye)
        radii.append(np.hypot(camera[..., 0], camera[..., 1]) / camera[..., 2] / HALF_DIAGONAL)
        if vignetting is not None:
            image *= (1.0 - vignetting * radii[-1] ** 2)[..., None]
        image *= 1.0 + noise * rng.standard_normal(image.shape)
        image += 0.2 * noise * rng.standard_normal(image.shape)
        eyes.append(eye), rotations.append(rotation), lights.append(light), images.append(image)
    images = np.asarray(images, np.float32)
    seen = np.ones((count,) + shape, np.float32)
    if border:
        seen[1:, :, :BORDER] = 0.0
    clipped = np.zeros((count,) + shape, bool)
    if clip:
        level = np.float32(0.5 * images[CLIP_PHOTO].max())
        clipped[CLIP_PHOTO] = np.any(images[CLIP_PHOTO] >= level, axis=-1)
        images[CLIP_PHOTO][clipped[CLIP_PHOTO]] = np.minimum(images[CLIP_PHOTO][clipped[CLIP_PHOTO]], level)
    room = None
    if guide:
        room = (0.5 * (truth.diffuse + truth.specular) * np.array([1.0, 0.85, 0.6])).astype(np.float32)
    obs = Observations(images=images, seen=seen, clipped=clipped, texel_size=TEXEL, eyes=np.asarray(eyes),
                       lights=np.asarray(eyes), rotations=np.asarray(rotations), guide=room,
                       guide_seen=None if room is None else np.ones(shape, np.float32),
                       radii=None if vignetting is None else np.asarray(radii, np.float32))
    return obs, truth


INNER = (slice(None), slice(BORDER, None))
"""Texels every photo sees."""


def angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


@pytest.fixture(scope="module")
def five():
    """The 5-photo fit of the synthetic capture, and its progress calls."""
    obs, truth = synthetic()
    calls = []
    return obs, truth, fit_maps(obs, progress=calls.append), calls


def test_maps_recover_the_truth(five):
    obs, truth, fit, _ = five
    est = fit.svbrdf
    assert isinstance(fit, FitMaps) and est.shape == obs.shape and est.model == "ggx" and not est.is_anisotropic
    # what a naive answer gets: the mean photo as a Lambertian albedo under the nominal flash, flat, mid-rough
    n = obs.shape[0] * obs.shape[1]
    gain, _ = flat_geometry(obs.points().reshape(n, 3).astype(np.float64), obs.eyes, obs.lights)
    seen = obs.seen.reshape(obs.count, n)
    naive = np.sum(obs.images.reshape(obs.count, n, 3) / gain[..., None] * seen[..., None], 0) / seen.sum(0)[:, None]
    relative = lambda a, b: float(np.abs(a - b)[INNER].mean() / b[INNER].mean())
    diffuse = relative(est.diffuse, truth.diffuse)
    assert diffuse < 0.025 and diffuse < 0.2 * relative(naive.reshape(truth.diffuse.shape), truth.diffuse)
    roughness = float(np.abs(est.roughness - truth.roughness)[INNER].mean())
    assert roughness < 0.02 and roughness < 0.2 * float(np.abs(0.4 - truth.roughness).mean())
    assert relative(est.specular, truth.specular) < 0.08
    angle = angle_deg(est.normal, truth.normal)[INNER].mean()
    flat = angle_deg(np.array([0.0, 0.0, 1.0]), truth.normal)[INNER].mean()
    assert angle < 1.6 and angle < 0.25 * flat


def test_exposures_and_the_flash_offset_are_recovered(five):
    _, _, fit, _ = five
    report = fit.report
    assert report["exposures"][0] == 1.0 and np.allclose(report["exposures"], EXPOSURES, rtol=0.02)
    offset = np.array(report["flash_offset"])
    assert report["flash_offset_fitted"] and offset[2] == 0.0
    assert np.linalg.norm(offset[:2] - OFFSET[:2]) < 0.25 * np.linalg.norm(OFFSET[:2])   # the start is (0, 0)


def test_a_clipped_observation_is_a_lower_bound(five):
    obs, _, fit, _ = five
    report = fit.report
    rotation = obs.rotations[CLIP_PHOTO]
    light = obs.eyes[CLIP_PHOTO] + rotation.T @ np.array(report["flash_offset"])
    rendered = report["exposures"][CLIP_PHOTO] * render(fit.svbrdf, obs.points(), obs.eyes[CLIP_PHOTO],
                                                         PointLight(light), dtype=np.float64)
    clipped = obs.clipped[CLIP_PHOTO]
    assert 20 < np.count_nonzero(clipped) < 0.2 * clipped.size
    ratio = rendered[clipped].mean(axis=-1) / obs.images[CLIP_PHOTO][clipped].mean(axis=-1)
    assert np.median(ratio) > 0.99 and np.mean(ratio < 0.93) < 0.1


def test_a_texel_one_photo_sees_takes_its_clusters_specular_and_roughness(five):
    _, truth, fit, _ = five
    border = (slice(None), slice(0, BORDER))
    clusters = fit.report["clusters"]
    assert len(clusters) == 2
    own = min(clusters, key=lambda c: np.abs(np.array(c["diffuse"]) - truth.diffuse[border].mean(axis=(0, 1))).sum())
    assert abs(own["roughness"] - 0.3) < 0.03 and abs(own["specular"] - 0.04) < 0.008
    assert np.abs(fit.svbrdf.roughness[border] - own["roughness"]).max() < 0.03
    assert np.abs(fit.svbrdf.specular[border] - own["specular"]).max() < 0.15 * own["specular"]


def test_confidence_is_lower_where_fewer_photos_see(five):
    obs, _, fit, _ = five
    confidence = fit.confidence
    assert confidence.dtype == np.float32 and confidence.shape == obs.shape
    assert confidence.min() >= 0 and confidence.max() <= 1
    inner, border = confidence[INNER].mean(), confidence[:, :BORDER].mean()
    assert inner > 0.2 and border < 0.5 * inner


def test_progress_is_monotone_and_ends_at_one(five):
    *_, calls = five
    assert len(calls) >= 10 and calls[0] == 0.0 and calls[-1] == 1.0
    assert all(0.0 <= a <= b <= 1.0 for a, b in zip(calls, calls[1:]))


def test_the_report_is_json(five):
    _, _, fit, _ = five
    report = json.loads(json.dumps(fit.report))
    assert [level["level"] for level in report["levels"]] == ["coarse", "fine"]
    for level in report["levels"]:
        assert level["iterations"] >= 2 and level["seconds"] >= 0 and len(level["cost"]) >= 2
        assert level["cost"][-1] < level["cost"][0]
    assert len(report["exposures"]) == 5 and report["lights_known"] is False and isinstance(report["warnings"], list)
    assert report["fit_shape"] == list(SHAPE)


def test_the_lens_vignetting_is_fitted_not_read_as_a_lobe():
    obs, truth = synthetic(vignetting=0.4)
    assert obs.radii.max() > 0.5                                     # the texels reach well off the photos' centres
    fit = fit_maps(obs)
    assert abs(fit.report["vignetting"] - 0.4) < 0.03
    assert np.abs(fit.svbrdf.roughness - truth.roughness)[INNER].mean() < 0.03
    assert np.allclose(fit.report["exposures"], EXPOSURES, rtol=0.03)
    assert fit_maps(obs, fit_vignetting=False, iterations=2).report["vignetting"] is None


def test_albedos_above_one_on_the_first_photos_scale_are_scaled_into_range():
    obs, truth = synthetic(noise=0.0, clip=False, border=False)
    obs.images *= 4.0                        # exposed 4 x brighter: on the first photo's scale the diffuse is 2.2
    fit = fit_maps(obs)
    est, scale = fit.svbrdf, fit.report["albedo_scale"]
    assert 0.3 < scale < 0.6 and est.diffuse.max() <= 1.0 and est.specular.max() <= 1.0
    assert np.abs(est.diffuse / (4.0 * scale) - truth.diffuse)[INNER].mean() < 0.05 * truth.diffuse.mean()
    assert abs(fit.report["clusters"][0]["diffuse"][0] / est.diffuse[..., 0].max() - 1) < 0.5    # the maps' units


def test_auto_anisotropy_follows_the_highlights():
    brushed = SVBRDF.constant(SHAPE, diffuse=(0.03, 0.03, 0.03), specular=0.6, roughness=0.3, anisotropy=0.8,
                              anisotropy_rotation=0.5)
    obs, _ = synthetic(truth=brushed, clip=False, border=False)
    fit = fit_maps(obs, anisotropic="auto", iterations=4)
    assert fit.report["anisotropic"] and fit.report["levels"][0]["anisotropic_share"] > 0.5
    assert np.median(fit.svbrdf.anisotropy) > 0.5
    axis = np.median(np.mod(fit.svbrdf.anisotropy_rotation, np.pi))
    assert abs(axis - 0.5) < np.radians(10)
    plain, _ = synthetic(3, clip=False, border=False)
    assert not fit_maps(plain, anisotropic="auto", iterations=2).report["anisotropic"]
    with pytest.raises(ValueError, match="anisotropic"):
        fit_maps(plain, anisotropic="sometimes")


def test_two_photos_still_give_finite_maps():
    obs, _ = synthetic(2)
    fit = fit_maps(obs, iterations=4)
    for name in fit.svbrdf.maps():
        assert np.all(np.isfinite(getattr(fit.svbrdf, name))), name
    assert np.all(np.isfinite(fit.confidence)) and len(fit.report["exposures"]) == 2


def test_known_lights_grey_anisotropic_and_a_smaller_fit_grid():
    obs, truth = synthetic(3, clip=False, border=False)
    obs.lights = obs.eyes + np.einsum("nki,k->ni", obs.rotations, OFFSET)
    obs.lights_known = True
    fit = fit_maps(obs, specular="grey", anisotropic=True, fit_texels=800, iterations=2)
    est = fit.svbrdf
    assert est.shape == SHAPE and est.is_anisotropic and fit.report["flash_offset"] is None
    assert fit.report["fit_shape"] == [24, 32] and any("upsampled" in w for w in fit.report["warnings"])
    assert np.allclose(est.specular[..., 0], est.specular[..., 2])                         # grey F0
    assert np.abs(est.diffuse - truth.diffuse).mean() < 0.1 * truth.diffuse.mean()
    assert fit.report["exposures"][0] == 1.0 and np.allclose(fit.report["exposures"], EXPOSURES[:3], rtol=0.03)


def test_the_guide_sets_the_colour_the_photos_cannot_see():
    obs, truth = synthetic(2, clip=False, border=False, guide=True)
    patch = (slice(30, 44), slice(44, 60))                                # the blue material
    obs.clipped[:, patch[0], patch[1]] = True                             # every photo clipped there, at a level
    obs.images[:, patch[0], patch[1]] = 0.01                              # that says nothing about the colour
    chroma = lambda d: np.log(np.maximum(d[patch], 1e-4)) @ CHROMA_BASIS
    error = {}
    for guide in (False, True):
        run = obs if guide else dataclasses.replace(obs, guide=None, guide_seen=None)
        error[guide] = np.abs(chroma(fit_maps(run, iterations=4).svbrdf.diffuse) - chroma(truth.diffuse)).mean()
    assert error[True] < 0.1 and error[True] < 0.5 * error[False]


def test_bad_arguments():
    obs, _ = synthetic(2, clip=False, border=False)
    for kwargs, match in (({"specular": "gold"}, "specular"), ({"iterations": 0}, "iterations"),
                          ({"priors": -1.0}, "priors"), ({"fit_texels": 2.5}, "fit_texels"),
                          ({"coarse_side": 4}, "coarse_side")):
        with pytest.raises(ValueError, match=match):
            fit_maps(obs, **kwargs)
    with pytest.raises(ValueError, match="Observations"):
        fit_maps(obs.images)
    single = dataclasses.replace(obs, images=obs.images[:1], seen=obs.seen[:1], clipped=obs.clipped[:1],
                                 eyes=obs.eyes[:1], lights=obs.lights[:1], rotations=obs.rotations[:1],
                                 exposures=None, names=())
    with pytest.raises(ValueError, match="at least 2"):
        fit_maps(single)
