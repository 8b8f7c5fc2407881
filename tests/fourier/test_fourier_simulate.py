"""The simulator: brute-force integration of the renderer's BRDF, checked against the renderer itself."""

import numpy as np
import pytest

from server.fourier import FREQUENCIES, Emission, Rig, capture, default_rig, sample_points, simulate
from server.fourier._samples import SAMPLES
from server.material import SVBRDF, PointLight, render

FEW = FREQUENCIES[[0, 1, 4, 8, 19, 27, 36]]


def _material(shape=(3, 3), **kwargs):
    m = SVBRDF.constant(shape, **kwargs)
    return m


def test_fast_ggx_path_equals_the_renderer_brdf():
    """Isotropic GGX is integrated inline; the generic path calls server.material.brdf (anisotropy 0 forces it)."""
    rig = default_rig()
    pts = sample_points((3, 3), 0.05)
    rng = np.random.default_rng(0)
    n = np.concatenate([rng.normal(0, 0.1, (3, 3, 2)), np.ones((3, 3, 1))], -1)
    fast = SVBRDF(diffuse=rng.random((3, 3, 3)), specular=rng.random((3, 3, 3)) * 0.5,
                  roughness=rng.uniform(0.1, 0.6, (3, 3)), normal=n / np.linalg.norm(n, axis=-1, keepdims=True))
    generic = fast.replace(anisotropy=np.zeros((3, 3)), anisotropy_rotation=np.zeros((3, 3)))
    z_fast, dc_fast = simulate(fast, rig, pts, frequencies=FEW, cell_m=0.02, fine_cells=3, fine_sub=3)
    z_gen, dc_gen = simulate(generic, rig, pts, frequencies=FEW, cell_m=0.02, fine_cells=3, fine_sub=3)
    # equal to the float32 precision of the quadrature's sums (a formula difference would show at >= 1e-3)
    scale = np.abs(dc_gen).max()
    np.testing.assert_allclose(z_fast, z_gen, rtol=2e-6, atol=2e-6 * scale)
    np.testing.assert_allclose(dc_fast, dc_gen, rtol=2e-6)


def test_a_small_monitor_is_a_point_light():
    """Shrink the monitor to 1 cm: the DC measurement is the renderer's point-light radiance."""
    size = 0.01
    rig = Rig(eye=(0.0, -0.35, 0.35), monitor_centre=(0.0, 0.3, 0.3), monitor_u=(1.0, 0.0, 0.0),
              monitor_v=(0.0, -np.sqrt(0.5), np.sqrt(0.5)), monitor_size_m=(size, size), monitor_px=(64, 64),
              emission=Emission.cosine_power(1.0), window_fraction=1.0)
    pts = sample_points((2, 2), 0.02)
    mat = _material((2, 2), diffuse=0.6, specular=0.04, roughness=0.5)
    _, dc = simulate(mat, rig, pts, frequencies=FREQUENCIES[:1], cell_m=size / 8, fine_cells=2, fine_sub=2)
    # a point light of intensity R * E(theta) * cos(theta) * (windowed area) toward each texel
    sig = rig.window_sigma / rig.scale
    half = np.array(rig.monitor_size_m) / 2
    from scipy.special import erf
    area = np.prod(np.sqrt(2 * np.pi) * sig * erf(half / (np.sqrt(2) * sig)))
    centre = np.asarray(rig.monitor_centre)
    for (r, c) in [(0, 0), (1, 1)]:
        d = pts[r, c] - centre
        cos_m = (d / np.linalg.norm(d)) @ rig.normal
        light = PointLight(tuple(centre), float(area * rig.emission(cos_m) * cos_m))
        want = render(mat.crop(slice(r, r + 1), slice(c, c + 1)), pts[r:r + 1, c:c + 1], rig.eye, light,
                      dtype=np.float64)[0, 0]
        np.testing.assert_allclose(dc[r, c], want, rtol=5e-3)   # finite size: r^2 varies 0.5% over the panel


def per_coefficient_error(z, reference, *, floor=0.01):
    """Largest |z - reference| relative to each coefficient, floored at ``floor`` times the DC (index 0)."""
    dc = np.abs(reference[..., :1, :])
    return float(np.max(np.abs(z - reference) / np.maximum(np.abs(reference), floor * dc)))


@pytest.mark.parametrize("roughness, tilt, f0", [(0.1, (0.0, 0.0), 0.9), (0.1, (0.15, 0.1), 0.04),
                                                  (0.3, (-0.3, 0.2), 0.5), (0.7, (0.0, 0.0), 0.04)])
def test_default_quadrature_is_within_half_a_percent_per_coefficient(roughness, tilt, f0):
    """Every coefficient (of at least 1% of DC) within 0.5% of a grid twice as fine, graded 4 times finer."""
    rig = default_rig()
    pts = sample_points((2, 2), 0.05)[[0, 1], [0, 1]][None]
    n = np.array([tilt[0], tilt[1], 1.0])
    mat = SVBRDF(diffuse=np.full((1, 2, 3), 0.3), specular=np.full((1, 2, 3), f0), roughness=np.full((1, 2), roughness),
                 normal=np.broadcast_to(n / np.linalg.norm(n), (1, 2, 3)).copy())
    z0, _ = simulate(mat, rig, pts)
    z1, _ = simulate(mat, rig, pts, cell_m=0.003, fine_cells=32, fine_sub=32)
    assert per_coefficient_error(z0, z1) < 0.005


def test_capture_recombines_and_cancels_ambient():
    rig = default_rig()
    pts = sample_points((3, 3), 0.05)
    z, dc = simulate(SAMPLES["tape_on_paper"]((8, 8), rng=0).crop(slice(0, 3), slice(0, 3)), rig, pts,
                     frequencies=FEW, cell_m=0.02, fine_cells=3, fine_sub=3)
    clean, sigma, valid = capture(z, dc, ambient=0.0)
    np.testing.assert_allclose(clean, z, atol=1e-6)
    with_ambient, _, _ = capture(z, dc, ambient=0.2)
    np.testing.assert_allclose(with_ambient, z, atol=1e-6)
    noisy, sigma, valid = capture(z, dc, rng=1, read_noise=1e-3, shot_noise=1e-4, ambient=0.05)
    assert valid.all() and sigma.shape == (3, 3, 3)
    resid = (noisy - z) / sigma[:, :, None, :]
    assert 0.5 < np.std(np.concatenate([resid.real.ravel(), resid.imag.ravel()])) < 1.5
    _, _, valid, photos = capture(z, dc, white_level=float(np.quantile(dc, 0.5)), return_photos=True)
    assert photos.shape == (len(FEW), 4, 3, 3, 3) and not valid.all()


def test_simulate_rejects_bad_input():
    rig = default_rig()
    with pytest.raises(ValueError, match="points"):
        simulate(_material((3, 3)), rig, sample_points((2, 2), 0.05))
    with pytest.raises(ValueError, match="material"):
        simulate(np.zeros((3, 3)), rig, sample_points((3, 3), 0.05))
    with pytest.raises(ValueError, match="monitor must face"):
        Rig(eye=(0, -1, 1), monitor_centre=(0, 1, 1), monitor_u=(1, 0, 0), monitor_v=(0, np.sqrt(0.5), -np.sqrt(0.5)),
            monitor_size_m=(0.5, 0.3))
