"""tools.bench.evaluate: the input flash of the re-rendering, fitted where the method's info has one."""

import numpy as np
import pytest

from server.capture import Photo
from server.material import SVBRDF, Camera, PointLight, flash_light, render


@pytest.fixture(scope="module")
def offset_capture(bench):
    """Inputs whose flash photo was taken with the flash 0.3 camera heights above the lens, and the material."""
    camera = Camera.from_fov(64, 48, 50.0)
    material = SVBRDF.constant((48, 64), diffuse=(0.4, 0.3, 0.2), specular=0.04, roughness=0.3)
    true_light = PointLight((0.0, 0.3, 1.0))
    flash = render(material, camera.surface_points(), camera.position, true_light)
    inputs = bench.Inputs("offset", camera, flash_light(camera), Photo.from_array(np.clip(flash, 0.0, 1.0)))
    return inputs, material, true_light


def test_evaluate_uses_a_fitted_flash_when_the_info_has_one(bench, offset_capture):
    inputs, material, true_light = offset_capture
    nominal, _ = bench.evaluate("pixel", material, inputs)
    fitted, maps = bench.evaluate("pixel", material, inputs, info={"flash": {"light_position": list(true_light.position)}})
    assert nominal["input_rerender"]["flash"] == "nominal" and fitted["input_rerender"]["flash"] == "fitted"
    assert fitted["input_rerender"]["light_position"] == pytest.approx([0.0, 0.3, 1.0])
    assert fitted["input_rerender"]["eye_position"] == pytest.approx([0.0, 0.0, 1.0])
    assert fitted["input_rerender"]["relative_rmse"] < 1e-4 < 0.05 < nominal["input_rerender"]["relative_rmse"]
    assert "input_rerender" in maps


def test_evaluate_fitted_eye_and_tile_methods(bench, offset_capture):
    inputs, material, true_light = offset_capture
    info = {"flash": {"light_position": list(true_light.position), "eye_position": [0.0, 0.0, 1.0]}}
    light, eye, which = bench.input_flash(inputs, info)
    assert which == "fitted" and light.position == true_light.position and light.intensity == (1.0, 1.0, 1.0)
    np.testing.assert_allclose(eye, [0.0, 0.0, 1.0])
    assert bench.input_flash(inputs, {"flash": {"offset": [0, 0.3]}})[2] == "nominal"
    assert bench.input_flash(inputs, None)[2] == "nominal"
    tile = material.crop(slice(0, 24), slice(0, 24))
    figures, _ = bench.evaluate("tile", tile, inputs, info=info)
    assert figures["input_rerender"]["flash"] == "fitted"
    with pytest.raises(ValueError, match="eye_position"):
        bench.input_flash(inputs, {"flash": {"light_position": [0, 0, 1], "eye_position": [0, 1]}})
    with pytest.raises(ValueError, match="light position"):
        bench.input_flash(inputs, {"flash": {"light_position": [0, 1]}})
