"""EXR map files: exact float round trips."""

import numpy as np
import OpenEXR
import pytest

from server.export import exr
from server.material import SVBRDF

from .conftest import assert_maps_close


def test_round_trip_is_exact(maps, tmp_path):
    written = exr.write_map_exrs(maps, tmp_path)
    expected = ["diffuse", "specular", "roughness", "normal"]
    if maps.is_anisotropic:
        expected += ["anisotropy", "anisotropy_rotation"]
    assert sorted(p.name for p in written.values()) == sorted(f"{n}.exr" for n in expected)
    assert_maps_close(SVBRDF(**exr.read_map_exrs(tmp_path)), maps, None)


def test_floats_are_linear_and_unclipped(tmp_path):
    m = SVBRDF.constant((3, 4), diffuse=(1.7, 0.2, 0.01), specular=0.04, roughness=0.3)
    exr.write_map_exrs(m, tmp_path)
    np.testing.assert_array_equal(exr.read_exr(tmp_path / "diffuse.exr"), m.diffuse)
    with OpenEXR.File(str(tmp_path / "roughness.exr")) as f:
        assert list(f.channels()) == ["Y"]
        assert f.channels()["Y"].pixels.dtype == np.float32


def test_anisotropy_exr_has_khr_layout(aniso, tmp_path):
    exr.write_map_exrs(aniso, tmp_path)
    rgb = exr.read_exr(tmp_path / "anisotropy.exr")
    np.testing.assert_allclose(rgb[..., 0], 0.5 + 0.5 * np.cos(aniso.anisotropy_rotation), atol=1e-6)
    np.testing.assert_allclose(rgb[..., 1], 0.5 + 0.5 * np.sin(aniso.anisotropy_rotation), atol=1e-6)
    np.testing.assert_array_equal(rgb[..., 2], aniso.anisotropy)
    (tmp_path / "anisotropy_rotation.exr").unlink()
    back = exr.read_map_exrs(tmp_path)["anisotropy_rotation"]
    wrapped = np.angle(np.exp(1j * (back - aniso.anisotropy_rotation.astype(np.float64))))
    assert np.abs(wrapped).max() < 1e-5


def test_directx_normals(aniso, tmp_path):
    exr.write_map_exrs(aniso, tmp_path, normal_convention="directx")
    raw = exr.read_exr(tmp_path / "normal.exr")
    np.testing.assert_allclose(raw[..., 1], 0.5 * (1 - aniso.normal[..., 1]), atol=1e-7)
    np.testing.assert_allclose(exr.read_map_exrs(tmp_path, normal_convention="directx")["normal"],
                               aniso.normal, atol=2e-7)


def test_write_exr_rejects_bad_shape(tmp_path):
    with pytest.raises(ValueError, match="image must have shape"):
        exr.write_exr(tmp_path / "a.exr", np.zeros((2, 2, 2)))


def test_read_exr_rejects_unknown_channels(tmp_path):
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"Z": np.zeros((2, 2), np.float32)}) as f:
        f.write(str(tmp_path / "z.exr"))
    with pytest.raises(ValueError, match="expected Y or R, G, B"):
        exr.read_exr(tmp_path / "z.exr")
