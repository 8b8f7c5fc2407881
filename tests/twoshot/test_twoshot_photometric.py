"""Step 6, the per-pixel photometric refinement, and the fitted flash (server.twoshot.photometric, .flash)."""

import numpy as np
import pytest

from server import metrics
from server.material import SVBRDF, Camera, flash_light, render
from server.synth import MATERIALS, synth_capture
from server.synth.capture import DomeLight
from conftest import FAST
from server.material.uncertainty import Noise
from server.twoshot.flash import fit_flash
from server.twoshot.photometric import N_PARAMS, PixelPriors, _PixelProblem, photometric_refine

SHAPE = (48, 64)


def _flat(shape):
    return np.dstack([np.zeros(shape), np.zeros(shape), np.ones(shape)])


def _two_materials(shape=SHAPE):
    """Teal card on the left, gold foil on the right, flat."""
    gold = np.zeros(shape, bool)
    gold[:, shape[1] // 2:] = True
    return SVBRDF(diffuse=np.where(gold[..., None], 0.01, np.array([0.05, 0.30, 0.28])),
                  specular=np.where(gold[..., None], np.array([1.0, 0.71, 0.29]), 0.04),
                  roughness=np.where(gold, 0.2, 0.5), normal=_flat(shape)), gold


@pytest.mark.parametrize("anisotropic, metal", [(False, False), (True, False), (True, True)])
def test_pixel_jacobian_matches_finite_differences(anisotropic, metal):
    rng = np.random.default_rng(3)
    n = 40
    camera = Camera.from_focal_35mm(8, 5)
    points = camera.surface_points().reshape(-1, 3).astype(np.float64)
    target = np.log(rng.uniform(0.1, 0.8, (n, 3)))
    colour = rng.uniform(0.3, 1.0, (n, 3))
    colour /= colour.max(axis=1, keepdims=True)
    fixed = (rng.uniform(0.0, 0.6, n), rng.uniform(-1.5, 1.5, n)) if anisotropic else None
    problem = _PixelProblem(rng.uniform(0.05, 0.5, (n, 3)), np.ones(n), points, target, colour,
                            np.full(n, metal), fixed, camera.position, flash_light(camera, offset=(0.1, 0.2, 0.0)),
                            "ggx", {}, Noise())
    x = np.column_stack([rng.normal(0, 0.1, n), np.log(rng.uniform(0.02, 0.05, n)), rng.normal(0, 0.5, n),
                         rng.normal(0, 0.2, n), rng.normal(0, 0.2, n)])
    x = problem.project(x)
    (_, e, jac), = problem.residuals(x, True)
    step = 1e-3          # the maps are float32 (SVBRDF): a smaller step measures their rounding
    for k in range(N_PARAMS):
        up, down = x.copy(), x.copy()
        up[:, k] += step
        down[:, k] -= step
        (_, e_up, _), = problem.residuals(up, False)
        (_, e_down, _), = problem.residuals(down, False)
        numeric = (e_up - e_down) / (2 * step)
        assert np.abs(jac[:, :, k] - numeric).max() < 1e-3 * np.abs(numeric).max() + 1e-9


def test_refinement_lowers_the_relighting_error(capture, photos, run):
    """The whole method with and without step 6, on the shared degraded leather pair."""
    from server.capture import Capture
    from server.twoshot import fit

    without = fit(Capture(*photos, camera=capture.camera), **dict(FAST, photometric=False))
    points = capture.camera.surface_points()
    geometries = [(np.asarray(s.eye, np.float32), s.light) for s in capture.heldout]
    relit = lambda maps: metrics.relighting_errors(maps, capture.material, points, geometries)["relative_rmse_scaled"]
    before, after = relit(without.svbrdf), relit(run[0].svbrdf)
    print(before, after)
    assert after < before
    report = run[0].info["photometric"]
    assert report["rounds"] == 2 and len(report["objective_per_round"]) == 2 and report["resolution"] == [192, 256]


def test_a_gold_foil_is_found_and_keeps_its_colour():
    truth, gold = _two_materials()
    camera = Camera.from_focal_35mm(SHAPE[1], SHAPE[0])
    points = camera.surface_points()
    flash = render(truth, points, camera.position, flash_light(camera))
    guide = DomeLight().render(truth, points, camera.position)
    start = SVBRDF(diffuse=guide / guide.max() * 0.8, specular=np.full(SHAPE + (3,), 0.04),
                   roughness=np.full(SHAPE, 0.5), normal=_flat(SHAPE))   # every pixel a dielectric
    refined, confidence, report = photometric_refine(flash, guide, start, points=points, eye=camera.position,
                                                     light=flash_light(camera), usable=np.ones(SHAPE, bool))
    assert confidence.shape == SHAPE and 0 <= confidence.min() and confidence.max() <= 1
    assert 0.4 < report["metal_fraction"] < 0.6
    f0 = refined.specular[gold].mean(axis=0)
    assert f0.mean() > 10 * np.median(refined.diffuse[gold])
    assert abs(f0[0] / f0[2] / (1.0 / 0.29) - 1.0) < 0.2             # F0 chroma within 20 %
    assert refined.specular[~gold].mean() < 0.3 * refined.diffuse[~gold].mean()


def test_priors_are_reported():
    assert PixelPriors().as_dict()["brightness"] == 0.15


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.05, 0.2)])
def test_flash_offset_is_fitted_from_the_highlight(offset):
    shape = (96, 128)
    camera = Camera.from_focal_35mm(shape[1], shape[0])
    rng = np.random.default_rng(1)
    albedo = np.clip(0.4 + 0.1 * rng.standard_normal(shape + (3,)), 0.05, 1.0)
    material = SVBRDF(diffuse=albedo, specular=np.full(shape + (3,), 0.05), roughness=np.full(shape, 0.3),
                      normal=_flat(shape))
    light = flash_light(camera, offset=(offset[0], offset[1], 0.0))
    flash = render(material, camera.surface_points(), camera.position, light)
    found = fit_flash(flash, 0.3 * albedo, camera, np.ones(shape, bool))
    np.testing.assert_allclose(found.offset, offset, atol=0.04)
    assert found.as_dict()["light_position"][2] == camera.distance
    at_lens = fit_flash(flash, 0.3 * albedo, camera, np.ones(shape, bool), fit_offset=False)
    assert at_lens.offset == (0.0, 0.0) or np.allclose(at_lens.offset, 0.0, atol=1e-6)
