"""The one-shot start tile: cut from the photo, every material kept, metals decided per material; whole lattice cells."""

import numpy as np
import pytest

from server.material import SVBRDF
from server.oneshot._problem import build_problem
from server.oneshot._start_tile import _periodic_component

SETUP = dict(n_tiles=15, spacing=0.75, model="ggx", highlight="fit", specular="auto", step=32)


@pytest.fixture(scope="module")
def gold_mosaic():
    """A small flash photo of fish scales of teal card, gold foil and grey card (96 px period), and its truth."""
    from server.synth import periodic_mosaic, synth_capture

    truth = periodic_mosaic((384, 512), rng=1, pattern="scales", period_px=96.0, relief=2.0, bevel_px=3.0)
    capture = synth_capture(truth, rng=1)
    return np.asarray(capture.flash, np.float32), capture.camera, truth


def test_gold_foil_is_a_metal_and_every_material_keeps_its_share(gold_mosaic):
    photo, camera, _ = gold_mosaic
    problem = build_problem(photo, camera, **SETUP)
    materials = problem.materials
    assert problem.specular == "rgb" and materials.has_metal
    (f0,) = materials.metal_f0.values()
    assert f0[0] >= f0[1] >= f0[2] and 1 - f0[2] / f0[0] > 0.5          # gold: warm and saturated
    shares = materials.tile_shares(problem.start)
    for photo_share, tile_share in zip(materials.clusters.shares, shares):
        if photo_share >= 0.1:
            assert abs(tile_share - photo_share) <= 0.3 * photo_share
    specular = problem.start.specular
    assert materials.metal_texels.any()
    np.testing.assert_allclose(specular[materials.metal_texels], np.broadcast_to(f0, specular.shape)[
        materials.metal_texels], rtol=1e-5)
    dielectric = specular[~materials.metal_texels]
    np.testing.assert_allclose(dielectric, dielectric[:, :1].repeat(3, axis=1))     # grey F0
    described = materials.as_dict(shares)
    assert [c["metal"] for c in described["clusters"]].count(True) == 1


def test_a_plastic_has_no_metal():
    from server.synth import MATERIALS, synth_capture

    capture = synth_capture(MATERIALS["bumpy_plastic"]((384, 512), rng=4), rng=4)
    problem = build_problem(np.asarray(capture.flash, np.float32), capture.camera, **SETUP)
    assert not problem.materials.has_metal and problem.specular == "grey"
    assert len(problem.materials.clusters.shares) == 1
    assert problem.start.shape == (problem.tile, problem.tile)


def test_square_mosaic_tile_holds_whole_lattice_cells():
    from server.synth import periodic_mosaic, synth_capture

    truth = periodic_mosaic((384, 512), rng=2, pattern="squares", period_px=64.0, grout_px=3.0,
                            diffuse=((0.02, 0.02, 0.02), (0.35, 0.35, 0.34), (0.40, 0.17, 0.02), (0.5, 0.5, 0.1)),
                            specular=(0.04, 0.04, 0.045, 0.04), roughness=(0.3, 0.3, 0.3, 0.3))
    capture = synth_capture(truth, rng=2)
    problem = build_problem(np.asarray(capture.flash, np.float32), capture.camera, **SETUP)
    lattice = problem.choices["lattice"]
    assert lattice is not None
    lengths = sorted(np.hypot(*np.asarray(lattice["basis_px"]).T))
    np.testing.assert_allclose(lengths, [64.0, 64.0], rtol=0.05)
    cells = problem.choices["scale"]["cells"]
    assert cells is not None
    np.testing.assert_allclose(problem.tile / problem.scale, np.array(cells) * 64.0, rtol=0.05)


def test_periodic_component_removes_a_seam():
    ramp = np.dstack([np.tile(np.linspace(0.0, 1.0, 32), (32, 1))] * 3)
    smooth = _periodic_component(ramp)
    assert np.abs(smooth[:, 0] - smooth[:, -1]).max() < 0.1 * np.abs(ramp[:, 0] - ramp[:, -1]).max()


def test_tile_shares_sum_to_one(gold_mosaic):
    photo, camera, _ = gold_mosaic
    problem = build_problem(photo, camera, **SETUP)
    flat = SVBRDF.constant((8, 8), diffuse=problem.materials.clusters.centres[0], specular=0.04)
    shares = problem.materials.tile_shares(flat)
    assert shares.sum() == pytest.approx(1.0) and shares[0] == pytest.approx(1.0)
