"""Simulated sessions take the paths a real one takes: display dither and pixel hold, noise, off-axis photos."""

import json

import numpy as np
import pytest

from server import cli
from server.fourier import FREQUENCIES, default_rig, sample_points, simulate
from server.fourier.session import read_session
from server.fourier.simulate import display_error, off_axis_view, photograph
from server.fourier.simulate._display import _held_level
from server.material import SVBRDF
from server.reconstruct import reconstruct

FEW = FREQUENCIES[[0, 4, 19]]


def _frame_by_frame(on, n, start, rise, fall):
    """The pixel response of _held_level, one frame at a time."""
    level, total = start.astype(np.float64), np.zeros(on.shape)
    for t in range(n):
        target = (t < on).astype(np.float64)
        q = np.where(target > level, np.exp(-1 / rise) if rise else 0.0, np.exp(-1 / fall) if fall else 0.0)
        level = target + (level - target) * q
        total += level
    return total / n


@pytest.mark.parametrize("rise, fall", [(0.0, 0.0), (1.5, 0.0), (0.7, 2.0)])
def test_held_level_is_the_frame_by_frame_response(rise, fall):
    rng = np.random.default_rng(0)
    on, start = rng.integers(0, 13, 50), rng.integers(0, 2, 50).astype(np.float64)
    np.testing.assert_allclose(_held_level(on, 12, start, rise, fall), _frame_by_frame(on, 12, start, rise, fall),
                               rtol=1e-12, atol=1e-12)


def test_display_error_dither_and_hold():
    rig = default_rig(monitor_px=(192, 108))
    pts = sample_points((2, 2), 0.05)
    mat = SVBRDF.constant((2, 2), diffuse=0.5, specular=0.04, roughness=0.3)
    _, dc = simulate(mat, rig, pts, frequencies=FEW, cell_m=0.02, fine_cells=3, fine_sub=3)
    fine = display_error(mat, rig, pts, n_frames=100_000, frequencies=FEW)
    coarse = display_error(mat, rig, pts, n_frames=8, frequencies=FEW)
    assert fine.shape == (len(FEW), 4, 2, 2, 3)
    assert np.abs(fine).max() < 1e-4 * dc.max() < np.abs(coarse).max() < dc.max() / 8
    slow_rise = display_error(mat, rig, pts, n_frames=8, frequencies=FEW, pixel_hold=(2.0, 0.0))
    assert np.all(slow_rise[0, 0] - coarse[0, 0] < 0)           # lit pixels lose light while rising
    assert np.abs(slow_rise - coarse).max() > 0.05 * dc.max()
    with pytest.raises(ValueError, match="pixel_hold"):
        display_error(mat, rig, pts, n_frames=8, pixel_hold=(-1, 0))


def test_off_axis_view_is_a_perspective_that_oversamples():
    rig = default_rig()
    hom, (width, height) = off_axis_view(rig, (12, 16), 0.05, oversample=3)
    assert np.abs(hom[2, :2]).max() > 1e-4                      # perspective, not affine
    corners = np.array([[c, r, 1.0] for c in (-0.5, 15.5) for r in (-0.5, 11.5)]) @ hom.T
    xy = corners[:, :2] / corners[:, 2:]
    assert np.all(xy > 0) and np.all(xy < [width, height])
    photos = np.arange(12 * 16 * 3, dtype=np.float32).reshape(12, 16, 3)
    shot = photograph(photos, hom, (width, height))
    centre = hom @ [7.0, 5.0, 1.0]
    x, y = np.round(centre[:2] / centre[2]).astype(int)
    np.testing.assert_array_equal(shot[y, x], photos[5, 7])


def _simulated(tmp_path, name, *options):
    folder = tmp_path / name
    args = ["rig", "simulate", str(folder), "--session", "--size", "8", "--sample", "printed_label", "--read-noise", "0",
            "--shot-noise", "0", *options]
    assert cli.main(args) == 0
    return folder


def test_simulate_options_change_the_photos(tmp_path):
    plain = read_session(_simulated(tmp_path, "plain"))[0]
    dithered = _simulated(tmp_path, "dithered", "--frames", "8", "--pixel-hold", "1", "0.5")
    manifest = json.loads((dithered / "session.json").read_text())
    assert manifest["camera"]["n_frames"] == 8 and manifest["camera"]["pixel_hold"] == [1.0, 0.5]
    change = np.abs(read_session(dithered)[0].z - plain.z)
    assert 1e-3 < change.max() / np.abs(plain.z).max() < 0.2
    noisy = read_session(_simulated(tmp_path, "noisy", "--read-noise", "1e-3", "--shot-noise", "1e-4"))[0]
    residual = (noisy.z - plain.z) / noisy.sigma[:, :, None, :]
    assert 0.7 < np.std(np.concatenate([residual.real.ravel(), residual.imag.ravel()])) < 1.3
    assert cli.main(["rig", "simulate", str(tmp_path / "x.npz"), "--off-axis"]) == 2
    assert cli.main(["rig", "simulate", str(tmp_path / "y"), "--session", "--pixel-hold", "1", "1"]) == 2


def test_an_off_axis_session_rectifies_and_solves_like_the_rectified_one(tmp_path):
    rectified, off_axis = _simulated(tmp_path, "rectified"), _simulated(tmp_path, "off_axis", "--off-axis")
    manifest = json.loads((off_axis / "session.json").read_text())
    assert not np.allclose(manifest["homography"], np.eye(3))
    meas_r, meas_o = read_session(rectified)[0], read_session(off_axis)[0]
    np.testing.assert_allclose(meas_o.z, meas_r.z, atol=4 / 64511)   # PNG rounding only
    options = {"coarse_size": 4, "stages": [[None, 3]]}
    maps_r = reconstruct("fourier", rectified, options=options)[0].svbrdf
    maps_o = reconstruct("fourier", off_axis, options=options)[0].svbrdf
    for name in ("diffuse", "specular", "roughness", "normal"):
        np.testing.assert_allclose(getattr(maps_o, name), getattr(maps_r, name), atol=0.01, err_msg=name)


def test_photo_helpers_reject_bad_input():
    from server.fourier.simulate import expose, part_photos

    z, dc = np.zeros((2, 2, 3, 3), complex), np.ones((2, 2, 3))
    with pytest.raises(ValueError, match="photo_error"):
        part_photos(z, dc, photo_error=np.zeros((3, 4, 2, 2)))
    with pytest.raises(ValueError, match="read_noise"):
        expose(np.ones(3), read_noise=-1)
    with pytest.raises(ValueError, match="cell_m"):
        simulate(SVBRDF.constant((1, 1)), default_rig(), sample_points((1, 1), 0.05), cell_m=0)
    noisy, saturated = expose(np.array([0.5, 2.0]), white_level=1.0)
    np.testing.assert_array_equal(noisy, [0.5, 1.0])
    np.testing.assert_array_equal(saturated, [False, True])
