"""Shared helpers of the photometric fits: height-field normals, the guide's room light, the confidence."""

import numpy as np

from server.material.ambient import ambient_field
from server.material.heights import integrable_slopes
from server.material.uncertainty import (TOLERANCES, Noise, diffuse_relative_std, normal_angle_std_deg,
                                         summary_confidence)

SHAPE = (48, 64)


def test_integrable_slopes_keep_a_height_field_and_drop_a_curl():
    rows, cols = np.mgrid[0:64, 0:80].astype(np.float64)
    height = np.sin(rows / 5.0) * np.cos(cols / 7.0)
    p, q = -np.gradient(height, axis=1), np.gradient(height, axis=0)
    p2, q2 = integrable_slopes(p, q)
    inner = (slice(4, -4), slice(4, -4))
    assert np.abs(p2 - p)[inner].max() < 0.05 * np.abs(p).max()
    assert np.abs(q2 - q)[inner].max() < 0.05 * np.abs(q).max()
    # a rotational field is not the gradient of anything: its curl (dq/dcol + dp/drow) goes
    curl = lambda a, b: np.gradient(b, axis=1) + np.gradient(a, axis=0)
    cp, cq = p - (rows - 32.0) / 32.0, q - (cols - 40.0) / 40.0
    cp2, cq2 = integrable_slopes(cp, cq)
    assert np.abs(curl(cp, cq)[inner]).mean() > 0.05
    assert np.abs(curl(cp2, cq2)[inner]).mean() < 0.05 * np.abs(curl(cp, cq)[inner]).mean()
    # the sample is flat: most of a tilt goes, a texture finer than the cut-off stays
    fine = np.sin(rows / 3.0) * np.cos(cols / 4.0)
    fp, fq = -np.gradient(fine, axis=1), np.gradient(fine, axis=0)
    tilt_p, _ = integrable_slopes(fp + 0.3, fq, flat_beyond_px=30.0)
    assert abs(tilt_p.mean()) < 0.2 * 0.3
    assert np.corrcoef(tilt_p[inner].ravel(), fp[inner].ravel())[0, 1] > 0.9


def test_ambient_field_recovers_a_smooth_light():
    rng = np.random.default_rng(0)
    albedo = rng.uniform(0.1, 0.8, SHAPE + (3,))
    cols = np.linspace(-1, 1, SHAPE[1])[None, :, None]
    light = np.exp(0.3 * cols) * np.array([1.0, 0.9, 0.7])
    field = ambient_field(albedo * light, np.log(albedo), np.ones(SHAPE))
    inner = (slice(6, -6), slice(6, -6))
    np.testing.assert_allclose(field[inner], (np.log(light) + np.zeros_like(albedo))[inner], atol=0.05)


def test_normal_angle_std_matches_sampling():
    rng = np.random.default_rng(1)
    p, q = np.array(0.3), np.array(-0.2)
    cov = np.array([[4e-4, 1e-4], [1e-4, 2e-4]])
    samples = rng.multivariate_normal([0.3, -0.2], cov, 20000)
    m = np.column_stack([samples, np.ones(len(samples))])
    n = m / np.linalg.norm(m, axis=1, keepdims=True)
    n0 = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    sampled = np.degrees(np.sqrt(np.mean(np.sum((n - n0) ** 2, axis=1))))
    assert abs(float(normal_angle_std_deg(p, q, cov)) - sampled) < 0.03 * sampled


def test_diffuse_relative_std_and_summary():
    diffuse, specular = np.array([0.4, 0.4, 0.4]), np.array([0.04, 0.04, 0.04])
    cov = np.diag([0.01, 0.01, 0.01])                       # 10 % in every channel
    assert np.isclose(diffuse_relative_std(diffuse, specular, cov), 0.1 * 0.4 / 0.44)
    assert summary_confidence(np.zeros(2), np.zeros(2), np.zeros(2)).tolist() == [1.0, 1.0]
    tau = TOLERANCES
    assert np.isclose(summary_confidence(tau["normal_deg"], tau["diffuse_rel"], tau["roughness"]), np.exp(-1.5))
    assert Noise().as_dict() == {"sigma0": 0.01, "kappa": 0.1, "cauchy": 2.5}
