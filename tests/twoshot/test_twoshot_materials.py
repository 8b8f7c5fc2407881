"""The guide's lattice, tiles of whole lattice cells, and the master tile's metalness decided per material.

Lengths are pixels; lattice vectors (x, y), x along the columns, y down the rows.
"""

import numpy as np
import pytest
from conftest import FAST, make_capture

from server.capture import Capture, Lattice, Photo, align_pair, is_metal, scale_structure, texture_scale
from server.twoshot import _materials as materials_module
from server.twoshot._tile_size import choose_tile, guide_lattice, whole_cell_tile
from server.twoshot.method import _working_images
from tools.bench.lattice import same_lattice

GOLD = 1
"""Material index of the gold foil among periodic_mosaic's default materials (teal, gold, grey)."""


def _working_guide(capture):
    flash = Photo.from_array(capture.flash)
    return _working_images(flash, align_pair(flash, Photo.from_array(capture.noflash)), capture.camera, 1024)


@pytest.fixture(scope="module")
def mosaic():
    """A gold-foil fish-scale mosaic (period 64 px, 192 x 256) and one quick two-shot run on it (tile = one cell)."""
    from server import twoshot

    capture = make_capture("periodic_mosaic", seed=3, period_px=64.0)
    photos = Photo.from_array(capture.flash), Photo.from_array(capture.noflash)
    return capture, twoshot.fit(Capture(*photos, camera=capture.camera), **FAST)


def test_a_tile_of_whole_cells_for_square_and_staggered_lattices():
    square = choose_tile((768, 1024), None, lattice=Lattice(((150.0, 0.0), (0.0, 150.0)), 0.9, 0.01))
    assert square.tile == 300 and square.cells["counts"] == [2, 2] and "whole lattice cells" in square.reason
    staggered = whole_cell_tile(Lattice(((48.0, 0.0), (24.0, 40.0)), 0.6, 0.02), 192, 384)   # rows 40 px apart
    (m, n), (width, height) = staggered.cells["counts"], staggered.cells["supercell_px"]
    assert (width, height) == (48.0, 80.0) and abs(m * width - staggered.tile) <= 1 >= abs(n * height - staggered.tile)
    coarse = choose_tile((768, 1024), None, lattice=Lattice(((500.0, 0.0), (0.0, 500.0)), 0.9, 0.01))
    assert coarse.cells is None and coarse.tile == 192 and coarse.reason.startswith("no tile of 192 to 384 px")
    assert choose_tile((768, 1024), None).as_dict()["cells"] is None


def test_the_master_tile_of_a_periodic_guide_holds_whole_cells():
    pitch = 48.0
    capture = make_capture("ceramic_tiles", shape=(384, 512), seed=2, feature_px=pitch)
    working = _working_guide(capture)
    lattice = guide_lattice(working.guide, working.covered, 0.98)
    assert lattice is not None and same_lattice(lattice.basis_px, [[pitch, 0], [0, pitch]])[0]
    texture = texture_scale(scale_structure(working.guide), working.covered)
    choice = choose_tile(working.guide.shape[:2], texture, lattice=lattice)
    cells = round(choice.tile / pitch)
    assert choice.cells is not None and choice.tile >= 192 and choice.cells["counts"] == [cells, cells]
    assert abs(choice.tile - cells * pitch) <= 0.03 * choice.tile                 # whole cells both ways


def test_no_lattice_for_a_stochastic_pair(run):
    assert run[0].info["lattice"] is None and run[0].info["tile_choice"]["cells"] is None


def test_a_lattice_is_reported_for_a_periodic_pair(mosaic):
    capture, out = mosaic
    lattice = out.info["lattice"]
    assert set(lattice) == {"basis_px", "strength"} and 0 < lattice["strength"] <= 1
    lengths = np.hypot(*np.array(lattice["basis_px"]).T)
    assert np.all(lengths > 40) and np.all(lengths < 100)             # cells of the 64 px pattern, not pixel noise


def test_the_master_tile_metal_fraction_is_decided_per_material(mosaic):
    capture, out = mosaic
    report = out.info["materials"]
    truth = capture.material.metadata["material_fractions"][GOLD]
    assert abs(report["metal_fraction"] - truth) < 0.10
    metals = [c for c in report["clusters"] if c["metal"]]
    assert len(metals) == 1 and abs(metals[0]["tile_share"] - truth) < 0.10
    red, green, blue = metals[0]["rgb"]
    assert red > green > blue                                         # the gold foil, as the room sees it
    assert abs(sum(c["tile_share"] for c in report["clusters"]) - 1) < 1e-3
    tile, scale = out.extra_results["master_tile"], report["albedo_scale"]
    metal = is_metal(scale * np.asarray(tile.diffuse), scale * np.asarray(tile.specular))
    assert abs(metal.mean() - report["metal_fraction"]) < 1e-3


def test_dielectric_clusters_get_no_metal_texels():
    """A tile whose fit spread a metal's F0 over a dielectric keeps the metal only where the guide sees it."""
    from server.material import SVBRDF

    shape = (8, 8)
    gold = np.zeros(shape, bool)
    gold[:, :4] = True
    guide = np.where(gold[..., None], np.array([0.6, 0.42, 0.17]), np.array([0.04, 0.25, 0.23]))
    leaked = SVBRDF(diffuse=np.where(gold[..., None], 0.01, np.array([0.05, 0.3, 0.28])),
                    specular=np.full(shape + (3,), 0.6), roughness=np.full(shape, 0.3),
                    normal=np.dstack([np.zeros(shape + (2,)), np.ones(shape)]))
    clusters = materials_module.colour_clusters(guide)
    labels = clusters.assign(guide)
    materials = materials_module.TileMaterials(
        clusters, np.array([bool(gold[labels == k].all()) for k in range(2)]), np.zeros((2, 3)),
        np.where(np.array([gold[labels == k].all() for k in range(2)])[:, None], 0.8, 0.04), 1.0, labels,
        clusters.shares)
    a, b = np.full(shape + (3,), 0.2), np.full(shape + (3,), 0.1)
    fixed, done = materials_module.material_texels(leaked, materials, a, b)
    metal = is_metal(fixed.diffuse, fixed.specular)
    assert metal[gold].all() and not metal[~gold].any() and done.metal_fraction == 0.5
    np.testing.assert_allclose(fixed.specular[~gold], 0.04)                 # the cluster's grey F0
    np.testing.assert_allclose(fixed.diffuse[~gold], 0.2 - 0.1 * 0.04, rtol=1e-5)   # refit for it: a - F0 b
