"""PNG map files: quantisation round trips, channel layouts and the DirectX flip."""

import numpy as np
import pytest

from server.capture import linear_to_srgb
from server.export import png
from server.material import SVBRDF

from .conftest import assert_maps_close, step


@pytest.mark.parametrize("bits", [8, 16])
def test_round_trip_within_quantisation(maps, tmp_path, bits):
    written = png.write_map_pngs(maps, tmp_path, bits=bits)
    assert sorted(p.name for p in written.values()) == sorted(
        ["diffuse.png", "specular.png", "roughness.png", "normal.png"]
        + (["anisotropy.png"] if maps.is_anisotropic else []))
    got = SVBRDF(**png.read_map_pngs(tmp_path))
    assert_maps_close(got, maps, bits)


@pytest.mark.parametrize("bits", [8, 16])
def test_file_encodings(aniso, tmp_path, bits):
    png.write_map_pngs(aniso, tmp_path, bits=bits)
    png.write_metallic_roughness_png(aniso, tmp_path, bits=bits)
    top = 2**bits - 1
    read = lambda name: png.read_png(tmp_path / f"{name}.png").astype(np.float64) / top
    dtype = np.uint8 if bits == 8 else np.uint16
    assert png.read_png(tmp_path / "diffuse.png").dtype == dtype
    tol = step(bits) + 1e-6
    # colour maps are sRGB-encoded, roughness is one linear grey channel
    assert np.abs(read("diffuse") - linear_to_srgb(aniso.diffuse)).max() <= tol
    assert np.abs(read("specular") - linear_to_srgb(aniso.specular)).max() <= tol
    assert read("roughness").shape == aniso.shape
    assert np.abs(read("roughness") - aniso.roughness).max() <= tol
    # normal: 0.5 * (n + 1), OpenGL
    assert np.abs(read("normal") - 0.5 * (aniso.normal + 1)).max() <= tol
    # anisotropy: RG = (cos, sin) from [-1, 1] to [0, 1], B = strength
    rgb = read("anisotropy")
    phi = aniso.anisotropy_rotation
    assert np.abs(rgb[..., 0] - (0.5 + 0.5 * np.cos(phi))).max() <= tol
    assert np.abs(rgb[..., 1] - (0.5 + 0.5 * np.sin(phi))).max() <= tol
    assert np.abs(rgb[..., 2] - aniso.anisotropy).max() <= tol
    # glTF metallic-roughness: R = 1 (unused), G = roughness, B = metalness 0
    mr = read("metallicRoughness")
    assert np.all(mr[..., 0] == 1.0) and np.all(mr[..., 2] == 0.0)
    assert np.abs(mr[..., 1] - aniso.roughness).max() <= tol


def test_directx_flips_green_only(aniso, tmp_path):
    gl, dx = tmp_path / "gl", tmp_path / "dx"
    gl.mkdir(), dx.mkdir()
    png.write_map_pngs(aniso, gl, normal_convention="opengl")
    png.write_map_pngs(aniso, dx, normal_convention="directx")
    a = png.read_png(gl / "normal.png").astype(np.int64)
    b = png.read_png(dx / "normal.png").astype(np.int64)
    np.testing.assert_array_equal(a[..., [0, 2]], b[..., [0, 2]])
    assert np.abs(a[..., 1] + b[..., 1] - 65535).max() <= 1
    back = png.read_map_pngs(dx, normal_convention="directx")["normal"]
    np.testing.assert_allclose(back, aniso.normal, atol=4 * step(16))
    wrong = png.read_map_pngs(dx, normal_convention="opengl")["normal"]
    np.testing.assert_allclose(wrong[..., 1], -aniso.normal[..., 1], atol=4 * step(16))


@pytest.mark.parametrize("convention, green", [("opengl", 204), ("directx", 51)])
def test_normal_tilted_up_the_image(tmp_path, convention, green):
    up = SVBRDF.constant((2, 3)).replace(normal=np.broadcast_to(
        np.array([0.0, 0.6, 0.8], np.float32), (2, 3, 3)).copy())
    png.write_map_pngs(up, tmp_path, bits=8, normal_convention=convention)
    r, g, b = png.read_png(tmp_path / "normal.png")[0, 0].astype(int)
    assert abs(r - 128) <= 1 and g == green and abs(b - 230) <= 1


def test_values_outside_unit_range_are_clipped(tmp_path):
    m = SVBRDF.constant((2, 2), diffuse=1.5, specular=0.04, roughness=0.5)
    png.write_map_pngs(m, tmp_path, bits=8)
    assert np.all(png.read_png(tmp_path / "diffuse.png") == 255)


def test_write_png_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="bits"):
        png.write_png(tmp_path / "a.png", np.zeros((2, 2)), bits=12)
    with pytest.raises(ValueError, match="image must have shape"):
        png.write_png(tmp_path / "a.png", np.zeros((2, 2, 4)))


def test_read_map_pngs_names_missing_files(tmp_path):
    png.write_png(tmp_path / "diffuse.png", np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="specular.png, roughness.png, normal.png"):
        png.read_map_pngs(tmp_path)


def test_read_png_rejects_non_png(tmp_path):
    (tmp_path / "x.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="not a readable PNG"):
        png.read_png(tmp_path / "x.png")


def test_repeated_tile_compresses():
    """A tile repeated 16 x 16 (one-shot's expansion) costs little more than the tile itself."""
    tile = np.random.default_rng(0).uniform(0, 1, (64, 64, 3))
    tiled = np.tile(tile, (16, 16, 1))
    assert len(png.encode_png(tiled, bits=16)) < 0.1 * tiled.size * 2
