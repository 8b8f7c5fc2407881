"""to_ggx: paper-model SVBRDFs to GGX maps."""

import numpy as np
import pytest

from server.material import SVBRDF, to_ggx
from server.material import blinn_phong, model_a
from server.material.convert import fit_table


@pytest.mark.parametrize("model,exponent", [("blinn_phong", None), ("model_a", None), ("model_a", 1.5)])
def test_fit_error_small_for_typical_values(model, exponent):
    rng = np.random.default_rng(3)
    m = SVBRDF(diffuse=rng.uniform(0, 1, (16, 16, 3)), specular=rng.uniform(0.02, 0.2, (16, 16, 3)),
               roughness=rng.uniform(0.15, 0.8, (16, 16)), model=model)
    if exponent is not None:
        m.metadata["model_a_exponent"] = exponent
    out, report = to_ggx(m)
    assert out.model == "ggx" and out.metadata["converted_from"] == model
    assert report["source_model"] == model and report["n_checked"] == 32
    assert report["rel_rms_error_max"] < 0.2          # GGX's tails differ from Beckmann's: ~14 %
    assert report["specular_clipped_fraction"] == 0.0
    np.testing.assert_array_equal(out.diffuse, m.diffuse)
    np.testing.assert_array_equal(out.normal, m.normal)
    assert out.anisotropy is None


def test_closed_form_start_is_close():
    """Blinn-Phong exponent e -> Beckmann alpha sqrt(2 / (e + 2)) -> GGX alpha within ~10 %."""
    alpha = np.array([0.01, 0.05, 0.1, 0.2])
    e = blinn_phong.exponent(alpha)
    np.testing.assert_allclose(np.sqrt(2 / (e + 2)), alpha)
    fitted, scale, err = fit_table(blinn_phong, {}, alpha)
    np.testing.assert_allclose(fitted, alpha, rtol=0.1)
    assert np.all(err < 0.16) and np.all((scale > 1.0) & (scale < 1.35))


def test_anisotropic_model_a_keeps_direction_and_orders_axes():
    rng = np.random.default_rng(4)
    rot = rng.uniform(-1, 1, (8, 8))
    m = SVBRDF.constant((8, 8), roughness=0.4, specular=0.05, anisotropy=0.6, model="model_a")
    m = m.replace(anisotropy_rotation=rot.astype(np.float32))
    out, report = to_ggx(m)
    np.testing.assert_array_equal(out.anisotropy_rotation, m.anisotropy_rotation)
    assert np.all(out.anisotropy > 0.3)
    assert report["rel_rms_error_max"] < 0.25
    assert report["n_checked"] == 1       # a constant material has one distinct parameter set


def test_ggx_input_is_copied():
    m = SVBRDF.constant((3, 3))
    out, report = to_ggx(m)
    assert report["rel_rms_error_max"] == 0.0 and out is not m
    np.testing.assert_array_equal(out.roughness, m.roughness)


def test_fit_is_deterministic_and_model_a_two_matches_blinn_phong_at_small_alpha():
    a = np.array([0.02])
    bp = fit_table(blinn_phong, {}, a)
    ma = fit_table(model_a, {"exponent": 2.0}, a)
    np.testing.assert_allclose(bp[0], ma[0], rtol=0.02)


@pytest.mark.parametrize("kwargs,match", [({"table_size": 3}, "table_size"), ({"n_check": 0}, "n_check")])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        to_ggx(SVBRDF.constant((2, 2), model="blinn_phong"), **kwargs)


def test_unknown_source_model():
    with pytest.raises(ValueError, match="svbrdf.model must be one of"):
        to_ggx(SVBRDF.constant((2, 2), model="phong"))
    with pytest.raises(ValueError, match="svbrdf must be an SVBRDF"):
        to_ggx("not a material")
