"""The downloads of a result: maps at the default size, result_full.zip, the self-contained material.glb."""

import io
import json
import zipfile

import numpy as np
import pygltflib
import pytest
from PIL import Image

from server.export import DEFAULT_MAX_SIDE, export_result, gltf, png, read_maps
from server.export._size import reduced, reduced_shape
from server.export.archive import write_members
from server.material import SVBRDF

from .conftest import random_svbrdf


def _glb_images(path):
    """Role name -> decoded PIL image of every texture embedded in a .glb."""
    doc = pygltflib.GLTF2().load_binary(str(path))
    blob = doc.binary_blob()
    out = {}
    for image in doc.images:
        view = doc.bufferViews[image.bufferView]
        out[image.name] = Image.open(io.BytesIO(blob[view.byteOffset:view.byteOffset + view.byteLength]))
    return doc, out


def test_reduced_keeps_the_aspect_renormalises_normals_and_never_enlarges(rng):
    maps = random_svbrdf(rng, anisotropic=True, shape=(30, 40))
    small = reduced(maps, 20)
    assert small.shape == (15, 20) and reduced(maps, 40) is maps and reduced(maps, None) is maps
    np.testing.assert_allclose(np.linalg.norm(small.normal, axis=-1), 1.0, atol=1e-5)
    assert set(np.unique(small.anisotropy_rotation)) <= set(np.unique(maps.anisotropy_rotation))
    np.testing.assert_allclose(small.diffuse.mean(axis=(0, 1)), maps.diffuse.mean(axis=(0, 1)), atol=1e-5)
    assert reduced_shape((3024, 4032), 2048) == (1536, 2048)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="max_side"):
            reduced_shape((30, 40), bad)


def test_large_maps_are_written_at_the_default_long_side_with_their_extras(rng, tmp_path):
    maps = random_svbrdf(rng, anisotropic=False, shape=(60, 80))
    confidence = np.linspace(0, 1, 60 * 80, dtype=np.float32).reshape(60, 80)
    tile = SVBRDF.constant((50, 50), diffuse=0.6)
    written = export_result(maps, tmp_path, max_side=40, extra_images={"confidence": confidence},
                            extra_results={"tile": tile})
    assert read_maps(tmp_path).shape == (30, 40)
    assert png.read_png(tmp_path / "confidence.png").shape == (30, 40)
    assert read_maps(tmp_path / "tile").shape == (40, 40)
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    assert doc["size"] == {"width": 40, "height": 30}
    assert doc["export"]["full_size"] == {"width": 80, "height": 60} and doc["export"]["max_side"] == 40
    assert "result_full.zip" not in written and DEFAULT_MAX_SIDE == 2048


@pytest.mark.parametrize("formats", [("png16", "gltf"), ("png8", "exr", "gltf")])
def test_full_resolution_goes_to_its_own_zip_without_loose_files(rng, tmp_path, formats):
    maps = random_svbrdf(rng, anisotropic=True, shape=(60, 80))
    confidence = np.full((60, 80), 0.25, np.float32)
    written = export_result(maps, tmp_path, formats=formats, max_side=40, full_resolution=True,
                            extra_images={"confidence": confidence})
    assert list(written)[-3:] == ["svbrdf.json", "result.zip", "result_full.zip"]
    names = zipfile.ZipFile(written["result_full.zip"]).namelist()
    expected = {"diffuse.png", "specular.png", "roughness.png", "normal.png", "anisotropy.png",
                "metallicRoughness.png", "material.gltf", "material.bin", "confidence.png", "svbrdf.json"}
    if "exr" in formats:
        expected |= {"diffuse.exr", "specular.exr", "roughness.exr", "normal.exr", "anisotropy.exr",
                     "anisotropy_rotation.exr", "confidence.exr"}
    assert set(names) == expected
    full = tmp_path / "full"
    zipfile.ZipFile(written["result_full.zip"]).extractall(full)
    (full / "svbrdf.json").unlink()        # the manifest describes the folder's maps; read the files alone
    bits = 8 if "png8" in formats else 16
    got = read_maps(full)
    assert got.shape == (60, 80)
    if "exr" in formats:
        np.testing.assert_array_equal(got.diffuse, maps.diffuse)
    else:
        assert np.abs(got.roughness - maps.roughness).max() <= 0.5 / (2**bits - 1) + 1e-7
    assert png.read_png(full / "confidence.png").shape == (60, 80)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []   # no temporary left
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    assert doc["export"]["full_resolution_zip"] == "result_full.zip"


def test_glb_is_self_contained_and_wired_like_the_gltf(aniso, tmp_path):
    written = export_result(aniso, tmp_path, zip=False)
    doc, images = _glb_images(written["material.glb"])
    assert all(image.uri is None and image.mimeType == "image/png" for image in doc.images)
    assert all(buffer.uri is None for buffer in doc.buffers)
    assert set(images) == {"base_color", "metallic_roughness", "normal", "specular_color", "anisotropy"}
    for image in images.values():
        assert image.size == (aniso.shape[1], aniso.shape[0]) and image.mode in ("RGB", "L")
    base = np.asarray(images["base_color"])
    np.testing.assert_array_equal(base, png.quantise(png.map_images(aniso)["diffuse"], 8))
    loose = json.loads((tmp_path / "material.gltf").read_text())
    assert json.loads(doc.gltf_to_json())["materials"] == loose["materials"]
    assert doc.extensionsUsed == loose["extensionsUsed"]
    assert doc.samplers[0].wrapS == pygltflib.CLAMP_TO_EDGE
    tile = aniso.replace(metadata={"tileable": True})
    tiled = export_result(tile, tmp_path / "tile", zip=False)
    assert pygltflib.GLTF2().load_binary(str(tiled["material.glb"])).samplers[0].wrapS == pygltflib.REPEAT


def test_the_zip_leaves_out_the_glb_and_stores_compressed_members(maps, tmp_path):
    written = export_result(maps, tmp_path)
    with zipfile.ZipFile(written["result.zip"]) as archive:
        kinds = {info.filename: info.compress_type for info in archive.infolist()}
    assert "material.glb" not in kinds
    assert kinds["diffuse.png"] == zipfile.ZIP_STORED and kinds["svbrdf.json"] == zipfile.ZIP_DEFLATED


def test_write_glb_and_members_reject_bad_input(tmp_path):
    good = png.encode_png(np.zeros((2, 2, 3)), bits=8)
    textures = {"base_color": good, "metallic_roughness": good, "normal": good, "specular_color": good}
    with pytest.raises(ValueError, match="textures"):
        gltf.write_glb(tmp_path / "a.glb", (2, 2), {"base_color": good})
    with pytest.raises(ValueError, match="PNG"):
        gltf.write_glb(tmp_path / "a.glb", (2, 2), dict(textures, normal=b"GIF89a"))
    with pytest.raises(ValueError, match="relative"):
        write_members(tmp_path / "a.zip", [("../x", lambda: b"")])
