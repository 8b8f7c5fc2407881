"""measure_lattice, reduce_basis, supercell, square_tile: the 2-D lattice of a periodic texture."""

import json

import numpy as np
import pytest

from server.capture import (Lattice, Supercell, measure_lattice, reduce_basis, square_tile, supercell)
from tools.bench.lattice import lattice_cases, run_case, same_lattice

SHAPE = (192, 256)


def lattice_image(basis, shape=SHAPE, *, sharpness=2.0, noise=0.05, seed=0):
    """Blobs on the lattice of ``basis`` ((x, y) rows, pixels): exp of the sum of the reciprocal cosines, plus noise."""
    basis = np.asarray(basis, np.float64)
    reciprocal = np.linalg.inv(basis).T                        # g . v integer for every lattice vector v
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    waves = [reciprocal[0], reciprocal[1], reciprocal[0] - reciprocal[1]]
    field = sum(np.cos(2 * np.pi * (g[0] * cols + g[1] * rows)) for g in waves)
    image = np.exp(sharpness * field / 3.0)
    image = (image - image.mean()) / image.std()
    return image + noise * np.random.default_rng(seed).normal(size=shape)


def rotated(basis, degrees):
    t = np.radians(degrees)
    return np.asarray(basis, np.float64) @ np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])


def assert_found(structure, truth, valid=None):
    lattice = measure_lattice(structure, valid)
    assert lattice is not None
    ok, error = same_lattice(lattice.basis_px, truth)
    assert ok, (lattice.basis_px, reduce_basis(truth).tolist(), error)
    return lattice


@pytest.mark.parametrize("truth", [
    [[24.0, 0.0], [0.0, 24.0]],                                  # square
    [[36.0, 0.0], [0.0, 22.0]],                                  # rectangular
    [[40.0, 0.0], [20.0, 14.0]],                                 # staggered (running bond, 40 x 14 bricks)
    [[30.0, 0.0], [15.0, 15.0 * np.sqrt(3.0)]],                  # hexagonal
    rotated([[28.0, 0.0], [0.0, 28.0]], 27.0),                   # rotated square
    rotated([[30.0, 0.0], [15.0, 15.0 * np.sqrt(3.0)]], 20.0),   # rotated hexagonal
])
def test_lattices_are_found_within_five_percent(truth):
    lattice = assert_found(lattice_image(truth), truth)
    assert 0.0 < lattice.strength <= 1.0
    assert 0.0 < lattice.noise_floor < lattice.strength


def test_the_basis_is_reduced_and_oriented():
    lattice = measure_lattice(lattice_image([[40.0, 0.0], [20.0, 14.0]]))
    (x1, y1), (x2, y2) = lattice.basis_px
    assert np.hypot(x1, y1) <= np.hypot(x2, y2) + 1e-9
    assert y1 > 0 or (abs(y1) < 1 and x1 > 0)                   # y counts down the rows
    assert x1 * x2 + y1 * y2 >= 0


@pytest.mark.parametrize("sigma", [1.0, 4.0, 12.0])
def test_stochastic_textures_have_no_lattice(sigma):
    import cv2

    noise = cv2.GaussianBlur(np.random.default_rng(3).normal(size=SHAPE).astype(np.float32), (0, 0), sigma)
    assert measure_lattice(noise) is None


def test_stripes_are_not_a_2d_lattice():
    cols = np.arange(SHAPE[1])
    stripes = np.tile(np.sin(2 * np.pi * cols / 20.0), (SHAPE[0], 1))
    stripes = stripes + 0.05 * np.random.default_rng(1).normal(size=SHAPE)
    assert measure_lattice(stripes) is None


def test_a_lattice_repeating_less_than_twice_is_not_reported():
    assert measure_lattice(lattice_image([[150.0, 0.0], [0.0, 110.0]])) is None


def test_the_valid_mask_leaves_pixels_out():
    truth = [[24.0, 0.0], [0.0, 24.0]]
    structure = lattice_image(truth)
    valid = np.ones(SHAPE, bool)
    valid[40:110, 60:150] = False
    structure[~valid] = 50.0 * np.random.default_rng(2).normal(size=int((~valid).sum()))
    assert measure_lattice(structure) is None                    # the blotch swamps the lattice
    assert_found(structure, truth, valid)


def test_as_dict_is_json_ready_and_scaled_scales():
    lattice = Lattice(basis_px=((24.0, 0.0), (0.0, 24.0)), strength=0.8, noise_floor=0.02)
    described = lattice.as_dict()
    assert set(described) == {"basis_px", "strength"}
    assert described["basis_px"] == [[24.0, 0.0], [0.0, 24.0]]
    assert json.loads(json.dumps(described)) == described
    assert lattice.scaled(0.5).basis_px == ((12.0, 0.0), (0.0, 12.0))
    assert lattice.cell_area_px == pytest.approx(576.0)


def test_reduce_basis_finds_the_shortest_pair():
    reduced = reduce_basis([[40.0, 0.0], [60.0, 14.0]])          # (60, 14) = (40, 0) + (20, 14)
    assert reduced.tolist() == [[20.0, 14.0], [20.0, -14.0]]
    with pytest.raises(ValueError, match="parallel"):
        reduce_basis([[10.0, 5.0], [20.0, 10.0]])
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        reduce_basis([1.0, 2.0])


def test_supercell_of_a_square_lattice_is_its_cell():
    cell = supercell([[24.0, 0.0], [0.0, 24.0]])
    assert (cell.width_px, cell.height_px, cell.mismatch) == (24.0, 24.0, 0.0)


def test_supercell_of_a_staggered_lattice_is_two_rows():
    cell = supercell(Lattice(basis_px=((40.0, 0.0), (20.0, 14.0)), strength=1.0, noise_floor=0.0))
    assert cell.width_px == pytest.approx(40.0)
    assert cell.height_px == pytest.approx(28.0)
    basis = reduce_basis([[40.0, 0.0], [20.0, 14.0]])
    assert np.allclose(np.array(cell.height_coefficients) @ basis, [0.0, 28.0])


def test_supercell_of_a_rotated_lattice_within_tolerance_or_none():
    basis = rotated([[30.0, 0.0], [0.0, 30.0]], 27.0)
    cell = supercell(basis, max_side=400, tolerance=0.03)
    assert cell is not None and cell.mismatch <= 0.03
    for side, coefficients in ((np.array([cell.width_px, 0.0]), cell.width_coefficients),
                               (np.array([0.0, cell.height_px]), cell.height_coefficients)):
        vector = np.array(coefficients) @ reduce_basis(basis)
        assert np.hypot(*(vector - side)) <= 0.03 * np.hypot(*side) + 1e-9
    assert supercell(basis, max_side=40, tolerance=0.03) is None


def test_square_tile_holds_whole_supercells():
    cell = Supercell(40.0, 28.0, (1, 0), (1, -1), 0.0)
    exact = square_tile(cell, 100, 300, tolerance=0.0)
    assert exact.side_px == pytest.approx(280.0) and exact.counts == (7, 10) and exact.mismatch == 0.0
    close = square_tile(cell, 100, 300)                          # 5 x 40 = 200 and 7 x 28 = 196: within 3 %
    assert close.counts == (5, 7) and close.side_px == pytest.approx(198.0) and close.mismatch <= 0.03
    loose = square_tile(Supercell(40.0, 28.0 * 1.013, (1, 0), (1, -1), 0.0), 100, 130)
    assert loose.mismatch > 0.0                                  # incommensurate in range: the best pair, its mismatch
    assert square_tile(Supercell(400.0, 28.0, (1, 0), (0, 1), 0.0), 100, 300) is None
    with pytest.raises(ValueError, match="min_side <= max_side"):
        square_tile(Supercell(40.0, 28.0, (1, 0), (0, 1), 0.0), 300, 100)


@pytest.mark.parametrize("bad, message", [
    (np.zeros(64), "2-D image of at least 16 x 16"),
    (np.zeros((8, 64)), "2-D image of at least 16 x 16"),
])
def test_bad_structure_raises(bad, message):
    with pytest.raises(ValueError, match=message):
        measure_lattice(bad)


def test_bad_valid_raises():
    structure = lattice_image([[24.0, 0.0], [0.0, 24.0]])
    with pytest.raises(ValueError, match="valid must have the structure's shape"):
        measure_lattice(structure, np.ones((10, 10), bool))
    with pytest.raises(ValueError, match="at least 64 pixels"):
        measure_lattice(structure, np.zeros(SHAPE, bool))


def test_a_subset_of_the_benchmark_passes():
    cases = lattice_cases(0)
    chosen = [c for c in cases if c.periodic and c.cell_px == cases[2].cell_px][::2]
    chosen += [c for c in cases if not c.periodic][::5]
    results = [run_case(case) for case in chosen]
    assert len({r["family"] for r in results}) >= 6
    failed = [r["name"] for r in results if not r["passed"]]
    assert failed == []


def test_a_flash_photo_of_a_fish_scale_mosaic_gives_the_material_lattice():
    """Teal, gold-foil and grey scales, 72 px period: the gold's glint fades away from the flash, so the
    vertical repeat is weaker than the horizontal one and the scales' shape repeats at a finer lattice."""
    from server.capture import clear_of_highlight, scale_structure
    from server.synth import materials, synth_capture

    shape, period = (288, 384), 72.0
    mosaic = materials.periodic_mosaic(shape, rng=801, period_px=period, relief=3.0, bevel_px=3.0,
                                       anisotropy=(0.0, 0.4, 0.0))
    flash = np.asarray(synth_capture(mosaic, rng=801, n_heldout=0).flash, np.float32)
    assert_found(scale_structure(flash), [[period, 0.0], [0.0, period]], clear_of_highlight(flash))
