"""The SVBRDF container and the capture geometry (server/material/svbrdf.py, geometry.py)."""

import numpy as np
import pytest

from server.material.geometry import Camera, PointLight, flash_light
from server.material.svbrdf import SVBRDF


def test_constant_material_has_flat_normals_and_float32_maps():
    m = SVBRDF.constant((5, 7), diffuse=(0.2, 0.4, 0.6), specular=0.04, roughness=0.3)
    assert m.shape == (5, 7)
    assert all(v.dtype == np.float32 for v in m.maps().values())
    np.testing.assert_array_equal(m.normal[..., 2], 1.0)
    np.testing.assert_allclose(m.diffuse[2, 3], (0.2, 0.4, 0.6), rtol=1e-6)
    assert list(m.maps()) == ["diffuse", "specular", "roughness", "normal"]


def test_anisotropy_gets_zero_rotation_by_default():
    m = SVBRDF.constant((3, 4), anisotropy=0.5)
    assert m.is_anisotropic
    np.testing.assert_array_equal(m.anisotropy_rotation, 0.0)


@pytest.mark.parametrize("changes, message", [
    ({"specular": np.zeros((4, 5, 3))}, "specular map is"),
    ({"roughness": np.zeros((3, 4, 2))}, "roughness map must have shape"),
    ({"normal": np.zeros((3, 4))}, "normal map must have shape"),
    ({"diffuse": np.full((3, 4, 3), np.nan)}, "NaN"),
    ({"anisotropy_rotation": np.zeros((3, 4))}, "without anisotropy"),
])
def test_bad_maps_are_rejected_by_name(changes, message):
    maps = dict(diffuse=np.zeros((3, 4, 3)), specular=np.zeros((3, 4, 3)), roughness=np.zeros((3, 4)))
    maps.update(changes)
    with pytest.raises(ValueError, match=message):
        SVBRDF(**maps)


def test_crop_and_copy_are_independent():
    m = SVBRDF.constant((6, 6))
    c = m.crop(slice(1, 3), slice(2, 5))
    assert c.shape == (2, 3)
    c.diffuse[:] = 1.0
    assert m.diffuse.max() == pytest.approx(0.5)
    d = m.copy()
    d.roughness[:] = 0.9
    assert m.roughness.max() == pytest.approx(0.5)


def test_surface_points_follow_the_world_frame():
    cam = Camera(width=5, height=3, focal_px=2.0)
    p = cam.surface_points()
    np.testing.assert_allclose(p[1, 2], (0, 0, 0))
    assert p[1, 4, 0] > 0 and p[0, 2, 1] > 0          # x to the right, y up the image
    np.testing.assert_allclose(p[0, 4], (1.0, 0.5, 0.0))
    np.testing.assert_allclose(cam.surface_points(slice(0, 2), slice(3, 5)), p[0:2, 3:5])


def test_focal_from_35mm_uses_the_long_side():
    cam = Camera.from_focal_35mm(1024, 768, 36.0)
    assert cam.focal_px == pytest.approx(1024)
    assert Camera.from_focal_35mm(768, 1024, 36.0).focal_px == pytest.approx(1024)
    assert cam.scaled(0.5).focal_px == pytest.approx(512)


@pytest.mark.parametrize("kwargs", [dict(width=0, height=3, focal_px=1.0), dict(width=3, height=3, focal_px=0.0),
                                    dict(width=3, height=3, focal_px=1.0, distance=-1.0)])
def test_bad_camera_is_rejected(kwargs):
    with pytest.raises(ValueError):
        Camera(**kwargs)


def test_lights_validate_and_flash_sits_at_the_camera():
    light = flash_light(Camera(4, 4, 3.0), intensity=2.0, offset=(0.1, 0.0, 0.0))
    assert light.position == pytest.approx((0.1, 0.0, 1.0))
    assert light.intensity == (2.0, 2.0, 2.0)
    with pytest.raises(ValueError, match="position"):
        PointLight((0.0, 1.0))
    with pytest.raises(ValueError, match="intensity"):
        PointLight((0.0, 0.0, 1.0), -1.0)
