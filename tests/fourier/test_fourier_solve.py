"""The solver on simulated measurements (never its own model), the session folder and the bad-input paths."""

import json

import numpy as np
import pytest

from server.fourier import (FREQUENCIES, Measurements, Priors, RigDataError, SAMPLES, default_rig, sample_points,
                            simulate, simulate_measurements, solve)
from server.fourier import _samples
from server.fourier.bench import round_trip
from server.fourier import Session
from server.fourier.session import read_session, write_session
from server.reconstruct import reconstruct
from server.fourier.simulate import capture
from server.fourier.solve import _albedo_fit
from server.material import SVBRDF

NOISE = {"read_noise": 2.5e-4, "shot_noise": 2.5e-5}


@pytest.fixture(scope="module")
def rig():
    return default_rig()


@pytest.fixture(scope="module")
def glossy_grid(rig):
    """6 x 6 independent texels: dielectric and metallic speculars, roughness 0.08-0.3, normals within ~8 deg."""
    rng = np.random.default_rng(0)
    shape = (6, 6)
    n = np.concatenate([rng.normal(0, 0.07, shape + (2,)), np.ones(shape + (1,))], -1)
    metal = rng.random(shape) < 0.3
    f0 = np.where(metal, 0.8, 0.05)[..., None] * np.ones(3)
    truth = SVBRDF(diffuse=np.where(metal[..., None], 0.02, rng.uniform(0.1, 0.7, shape + (3,))), specular=f0,
                   roughness=rng.uniform(0.08, 0.3, shape), normal=n / np.linalg.norm(n, axis=-1, keepdims=True))
    meas = simulate_measurements(truth, rig, sample_points(shape, 0.05), rng=1, **NOISE)
    return truth, meas


def _angles(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


def test_recovers_glossy_texels(rig, glossy_grid):
    truth, meas = glossy_grid
    res = solve(meas, rig, priors=Priors(smoothness=0.0), coarse_size=8)
    assert res.info["status"] in (0, 1, 2) and res.info["message"]
    assert np.median(_angles(res.svbrdf.normal, truth.normal)) < 1.0
    assert np.median(np.abs(res.svbrdf.roughness - truth.roughness)) < 0.03
    assert np.median(np.abs(res.svbrdf.specular - truth.specular)) < 0.05
    confidence = res.extra_images["confidence"]
    assert confidence.shape == truth.shape and 0 <= confidence.min() <= confidence.max() <= 1
    assert set(res.extra_images) == {"confidence"}


def test_rough_dielectric_single_texels(rig):
    """Rough (0.6) dielectric texels, tilted 0.12 four ways and 0.08 x 0.08, no priors, noise-free, one level.

    The affine slope-to-screen map leaves the tilts 10-33% short and F0 at 0.018-0.054 for
    0.04 (docs/fourier.md); the exact map 1-5.3% short and F0 0.032-0.037 (the goal, 5% and
    0.005, is missed by the model's remaining ~0.5% shape error at frequencies 2-4).
    The model-error floor is the model's accuracy (0.2%): at the default 2% the data's
    weight cannot tell F0 from the diffuse for so wide a lobe.
    """
    slopes = np.array([[(0.12, 0), (-0.12, 0), (0, 0.12)], [(0, -0.12), (0.08, 0.08), (0, 0)]])
    truth = SVBRDF.constant((2, 3), diffuse=0.25, specular=0.04, roughness=0.6)
    n = np.concatenate([slopes, np.ones((2, 3, 1))], -1)
    truth.normal[:] = n / np.linalg.norm(n, axis=-1, keepdims=True)
    meas = simulate_measurements(truth, rig, sample_points(truth.shape, 0.05))
    res = solve(meas, rig, priors=Priors(roughness=None, slope=None, log_kurtosis=None, smoothness=0.0),
                coarse_size=8, model_error=0.002)
    est = res.svbrdf.normal[..., :2] / res.svbrdf.normal[..., 2:]
    tilt = np.linalg.norm(slopes, axis=-1)
    gain = np.sum(est * slopes, axis=-1) / np.maximum(tilt, 1e-9) ** 2
    assert np.all(np.abs(gain - 1)[tilt > 0] < 0.06)
    assert np.all(np.linalg.norm(est - slopes, axis=-1) < 0.012)
    assert np.all(np.abs(res.svbrdf.specular - 0.04) < 0.01)
    assert np.all(np.abs(res.svbrdf.roughness - 0.6) < 0.04)


def test_albedos_are_unbiased_where_the_data_barely_separates_them(rig):
    """Noise-free foil (0.02 diffuse under an F0 0.9 lobe) and bumpy paper (0.8 under a dull lobe, 0.12 slopes).

    The data hardly tells these albedos from the specular or the normal's tilt
    (docs/fourier.md, "Where the diffuse error came from"): the former priors
    (pointwise albedo priors, slope smoothness) moved the foil's diffuse by
    +0.05 (red) and the paper's by -0.03, and its normals to 3 degrees.
    """
    foil = SVBRDF.constant((8, 8), diffuse=(0.02, 0.02, 0.015), specular=(0.9, 0.68, 0.3), roughness=0.22)
    res = solve(simulate_measurements(foil, rig, sample_points(foil.shape, 0.05)), rig)
    assert np.all(np.abs((res.svbrdf.diffuse - foil.diffuse).mean(axis=(0, 1))) < 0.01)
    paper = _samples._assemble(*_samples._paper((16, 16), np.random.default_rng(1)))
    res = solve(simulate_measurements(paper, rig, sample_points(paper.shape, 0.05)), rig, coarse_size=8)
    assert abs(float((res.svbrdf.diffuse - paper.diffuse).mean())) < 0.02
    assert _angles(res.svbrdf.normal, paper.normal).mean() < 2.0


def test_albedo_fit_anchor():
    """No anchor: the non-negative least-squares albedos; a strong anchor: the anchor's; the cost includes it."""
    rng = np.random.default_rng(3)
    d, a, b = (rng.normal(size=(2, 5)) + 1j * rng.normal(size=(2, 5)) for _ in range(3))
    truth_x, truth_y = np.full((2, 3), 0.6), np.full((2, 3), 0.2)
    z = truth_x[:, None] * d[..., None] + truth_y[:, None] * a[..., None] + b[..., None]
    w = np.ones(z.shape)
    x, y, cost = _albedo_fit(d, a, b, z, w)
    np.testing.assert_allclose(x, truth_x, atol=1e-12)
    np.testing.assert_allclose(y, truth_y, atol=1e-12)
    np.testing.assert_allclose(cost, 0.0, atol=1e-12)
    held = (np.full((2, 3), 0.1), np.full((2, 3), 0.5), np.full((2, 3), 1e9), np.full((2, 3), 1e9))
    x, y, cost = _albedo_fit(d, a, b, z, w, anchor=held)
    np.testing.assert_allclose(x, 0.1, atol=1e-6)
    np.testing.assert_allclose(y, 0.5, atol=1e-6)
    assert np.all(cost > 0)


@pytest.mark.parametrize("kwargs, match", [({"diffuse": (0.3, -1.0)}, "diffuse"), ({"roughness": 0.4}, "roughness"),
                                           ({"smooth_slope": 0.0}, "smooth_slope"),
                                           ({"curl_sigma": None}, "curl_sigma")])
def test_bad_priors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Priors(**kwargs)


def test_priors_without_a_term_have_zero_precision():
    priors = Priors(diffuse=None, roughness=(0.4, 0.5), smooth_slope=None, smooth_diffuse=0.05)
    mean, precision = priors.pointwise()
    assert np.all(precision[:6] == 0) and precision[6] == pytest.approx(4.0) and mean[6] == 0.4
    smooth = priors.smooth_weights()
    assert np.all(smooth[7:9] == 0) and smooth[0] == pytest.approx(400.0)


def test_round_trip_on_a_small_mix(tmp_path):
    report = round_trip(size=16, out=tmp_path, solve_options={"coarse_size": 8,
                                                              "stages": ((4, 4), (None, 4)),
                                                              "fine_stages": ((10, 2), (None, 4)),
                                                              "final_stages": ((10, 2), (None, 4))})
    f = report["figures"]
    assert f["normal_angle_mean_deg"] < 8 and f["relighting_relative_rmse"] < 0.6
    assert (tmp_path / "bench.md").is_file() and (tmp_path / "maps" / "error_diffuse.png").is_file()
    assert json.loads((tmp_path / "bench.json").read_text())["size"] == 16


def test_the_pipeline_exports_the_confidence_map(rig, glossy_grid, tmp_path):
    _, meas = glossy_grid
    options = {"coarse_size": 8, "stages": [[4, 2], [None, 2]], "final_stages": [[None, 1]]}
    result, written = reconstruct("fourier", Session(meas, rig), output=tmp_path / "out", options=options)
    assert "confidence.png" in written and "svbrdf.json" in written and "kurtosis.png" not in written
    manifest = json.loads((tmp_path / "out" / "svbrdf.json").read_text())
    assert manifest["method"]["name"] == "fourier" and "confidence" in json.dumps(manifest["extras"])
    assert manifest["method"]["message"] == result.info["message"]
    assert manifest["capture"]["rig"] == rig.to_dict() and manifest["capture"]["session"]["texels"] == list(meas.shape)


def test_missing_dc_is_rejected(rig, glossy_grid):
    _, meas = glossy_grid
    with pytest.raises(RigDataError, match="missing") as info:
        solve(meas.select(np.arange(1, 37)), rig)
    assert info.value.code == "missing_frequencies"


def test_saturated_captures_are_rejected(rig, glossy_grid):
    _, meas = glossy_grid
    bad = Measurements(meas.z, meas.frequencies, meas.points, meas.sigma, np.zeros(meas.valid.shape, bool))
    with pytest.raises(RigDataError, match="saturated") as info:
        solve(bad, rig)
    assert info.value.code == "saturated"


@pytest.mark.parametrize("kwargs, match", [({"coarse_size": 2}, "coarse_size"), ({"model_error": -1}, "model_error"),
                                           ({"stages": ()}, "stages"), ({"priors": "strong"}, "priors")])
def test_bad_options(rig, glossy_grid, kwargs, match):
    with pytest.raises(ValueError, match=match):
        solve(glossy_grid[1], rig, **kwargs)


def test_measurement_file_round_trip_and_errors(glossy_grid, tmp_path):
    _, meas = glossy_grid
    path = meas.save(tmp_path / "m.npz")
    back = Measurements.load(path)
    np.testing.assert_array_equal(back.z, meas.z)
    assert not list(tmp_path.glob("*.part"))
    with pytest.raises(RigDataError) as info:
        Measurements.load(tmp_path / "nothing.npz")
    assert info.value.code == "missing_file"
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(RigDataError) as info:
        Measurements.load(tmp_path / "junk.npz")
    assert info.value.code == "bad_file"
    with pytest.raises(RigDataError, match="shape"):
        Measurements(np.zeros((2, 2, 3)), FREQUENCIES[:3], np.zeros((2, 2, 3)))


def test_session_folder(rig, tmp_path):
    shape = (4, 4)
    truth = SAMPLES["printed_label"]((8, 8), rng=0).crop(slice(0, 4), slice(0, 4))
    freq = FREQUENCIES[:5]
    z, dc = simulate(truth, rig, sample_points(shape, 0.05), frequencies=freq, cell_m=0.02, fine_cells=3,
                     fine_sub=3)
    noisy, _, _, photos = capture(z, dc, ambient=0.05, return_photos=True)
    folder = write_session(tmp_path / "s1", photos, rig, frequencies=freq, shape=shape, size_m=0.05,
                           photo_format="npy")
    meas, rig_back = read_session(folder, required=freq)
    np.testing.assert_allclose(meas.z, noisy, atol=1e-6)
    assert rig_back == rig and meas.valid.all()
    with pytest.raises(RigDataError) as info:
        read_session(folder)                                   # the full 37-frequency set is required by default
    assert info.value.code == "missing_frequencies"
    (folder / "photos" / "f02_p3.npy").unlink()
    with pytest.raises(RigDataError, match="f02_p3") as info:
        read_session(folder, required=freq)
    assert info.value.code == "missing_file"
    with pytest.raises(ValueError, match="already exists"):
        write_session(folder, photos, rig, frequencies=freq, shape=shape, size_m=0.05, photo_format="npy")
    (folder / "session.json").write_text("{")
    with pytest.raises(RigDataError) as info:
        read_session(folder)
    assert info.value.code == "bad_manifest"


def test_session_photo_names_cannot_escape_the_folder(rig, tmp_path):
    freq = FREQUENCIES[:1]
    photos = np.zeros((1, 4, 2, 2, 3), np.float32)
    folder = write_session(tmp_path / "s", photos, rig, frequencies=freq, shape=(2, 2), size_m=0.05)
    manifest = json.loads((folder / "session.json").read_text())
    manifest["photos"]["0"][0] = "../../etc/passwd"
    (folder / "session.json").write_text(json.dumps(manifest))
    with pytest.raises(RigDataError, match="photo names") as info:
        read_session(folder, required=freq)
    assert info.value.code == "bad_manifest"
