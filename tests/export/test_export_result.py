"""export_result: the result folder layout, zip, read-back and option handling."""

import json
import zipfile

import numpy as np
import pytest

from server.export import FORMATS, ManifestError, export_result, gltf, png, read_maps
from server.material import SVBRDF

from .conftest import SHAPE, assert_maps_close, random_svbrdf

ISO_FILES = ["diffuse.png", "specular.png", "roughness.png", "normal.png",
             "metallicRoughness.png", "material.gltf", "material.bin", "material.glb",
             "preview_relight.png", "preview_maps.png", "svbrdf.json"]
ANISO_FILES = ISO_FILES + ["anisotropy.png"]


def test_default_layout_and_zip(maps, camera, tmp_path):
    photo = np.random.default_rng(0).uniform(0, 1, SHAPE + (3,)).astype(np.float32)
    written = export_result(maps, tmp_path, photo=photo, camera=camera)
    files = ANISO_FILES if maps.is_anisotropic else ISO_FILES
    assert sorted(written) == sorted(files + ["result.zip"])
    assert list(written)[-2:] == ["svbrdf.json", "result.zip"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(written)
    with zipfile.ZipFile(written["result.zip"]) as archive:
        assert sorted(archive.namelist()) == sorted(set(files) - {"material.glb"})
        assert archive.read("svbrdf.json") == (tmp_path / "svbrdf.json").read_bytes()
        assert archive.testzip() is None
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    assert sorted(doc["files"]) == sorted(files)
    assert doc["capture"]["camera"]["focal_px"] == pytest.approx(camera.focal_px)
    assert doc["timings"]["export_s"] > 0
    assert doc["gltf"]["textures"]["metallic_roughness"] == "metallicRoughness.png"
    assert doc["gltf"]["specular_color_factor"] == pytest.approx(25.0)
    encodings = {f["path"]: f["encoding"] for entry in doc["maps"].values() for f in entry["files"]}
    assert encodings["diffuse.png"] == "srgb" and encodings["normal.png"] == "normal_opengl"
    if maps.is_anisotropic:
        assert encodings["anisotropy.png"] == "khr_anisotropy"
    assert doc["export"] == {"max_side": 2048, "size": {"width": SHAPE[1], "height": SHAPE[0]},
                             "full_size": {"width": SHAPE[1], "height": SHAPE[0]}, "glb": "material.glb",
                             "zip": "result.zip", "full_resolution_zip": None}


def test_exr_layout_and_encodings(aniso, tmp_path):
    written = export_result(aniso, tmp_path, formats=("png16", "exr", "gltf"))
    exrs = ["diffuse.exr", "specular.exr", "roughness.exr", "normal.exr", "anisotropy.exr", "anisotropy_rotation.exr"]
    assert set(exrs) <= set(written) and set(exrs) <= set(zipfile.ZipFile(written["result.zip"]).namelist())
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    encodings = {f["path"]: f["encoding"] for entry in doc["maps"].values() for f in entry["files"]}
    assert encodings["diffuse.exr"] == "linear" and encodings["anisotropy_rotation.exr"] == "radians"


def test_read_back_exact_from_exr(maps, tmp_path):
    export_result(maps, tmp_path, formats=("png16", "exr", "gltf"), zip=False)
    got = read_maps(tmp_path)
    assert_maps_close(got, maps, None)
    assert got.model == "ggx"
    assert got.metadata["method"] == maps.metadata["method"]
    assert got.metadata["albedo_scale"]["calibrated"] is False
    assert "export_s" in got.metadata["timings"]


@pytest.mark.parametrize("fmt, bits", [("png8", 8), ("png16", 16)])
def test_read_back_from_png_only(maps, tmp_path, fmt, bits):
    written = export_result(maps, tmp_path, formats=(fmt,), zip=False)
    assert not any(name.endswith((".exr", ".gltf")) for name in written)
    assert png.read_png(tmp_path / "diffuse.png").dtype == (np.uint8 if bits == 8 else np.uint16)
    assert_maps_close(read_maps(tmp_path), maps, bits)


def test_exr_wins_over_png(aniso, tmp_path):
    export_result(aniso, tmp_path, formats=("png8", "exr"), zip=False)
    assert_maps_close(read_maps(tmp_path), aniso, None)
    (tmp_path / "roughness.exr").unlink()
    got = read_maps(tmp_path)
    np.testing.assert_array_equal(got.diffuse, aniso.diffuse)
    assert np.abs(got.roughness - aniso.roughness).max() <= 0.5 / 255 + 1e-7


def test_directx_export(aniso, tmp_path):
    written = export_result(aniso, tmp_path, formats=("png16", "exr", "gltf"), normal_convention="directx", zip=False)
    assert "normal_opengl.png" in written
    gl = png.read_png(tmp_path / "normal_opengl.png").astype(np.int64)
    dx = png.read_png(tmp_path / "normal.png").astype(np.int64)
    assert np.abs(gl[..., 1] + dx[..., 1] - 65535).max() <= 1
    assert gltf.texture_wiring(tmp_path / "material.gltf")["normal"] == "normal_opengl.png"
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    assert doc["conventions"]["normals"]["convention"] == "directx"
    paths = {f["path"]: f["encoding"] for f in doc["maps"]["normal"]["files"]}
    assert paths == {"normal.png": "normal_directx", "normal_opengl.png": "normal_opengl",
                     "normal.exr": "normal_directx"}
    assert_maps_close(read_maps(tmp_path), aniso, None)      # the manifest says DirectX


def test_non_ggx_maps_are_converted(rng, tmp_path):
    src = random_svbrdf(rng, anisotropic=False).replace(model="blinn_phong")
    export_result(src, tmp_path, formats=("png16", "exr"), zip=False)
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    assert doc["model"] == "ggx"
    assert doc["conversion"]["source_model"] == "blinn_phong"
    assert doc["conversion"]["rel_rms_error_max"] >= 0
    got = read_maps(tmp_path)
    assert got.model == "ggx"
    np.testing.assert_array_equal(got.diffuse, src.diffuse)


def test_clipped_fraction_is_reported(tmp_path):
    m = SVBRDF.constant((4, 4), diffuse=0.5, specular=0.04, roughness=0.5)
    m.diffuse[0] = 1.5
    export_result(m, tmp_path, formats=("png8",), zip=False)
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    assert doc["maps"]["diffuse"]["clipped_fraction"] == pytest.approx(0.25)
    assert doc["maps"]["specular"]["clipped_fraction"] == 0.0


def test_manifest_extra_is_merged(aniso, tmp_path):
    extra = {"capture": {"exif": {"ISOSpeedRatings": np.int64(100)}}, "quality": {"psnr": 31.5},
             "timings": {"fit_s": 2.0}}
    export_result(aniso, tmp_path, manifest_extra=extra, zip=False)
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    assert doc["capture"]["exif"] == {"ISOSpeedRatings": 100}
    assert doc["quality"] == {"rmse": 0.01, "psnr": 31.5}
    assert doc["timings"]["fit_s"] == 2.0 and "export_s" in doc["timings"]


@pytest.mark.parametrize("formats, message", [
    (("png16", "png8"), "exactly one of 'png8' and 'png16'"),
    (("exr", "gltf"), "exactly one of 'png8' and 'png16'"),
    (("png16", "jpeg"), "unknown"),
    ("png16", "sequence"),
])
def test_bad_formats(aniso, tmp_path, formats, message):
    with pytest.raises(ValueError, match=message):
        export_result(aniso, tmp_path, formats=formats)
    assert not any(tmp_path.iterdir())


def test_bad_arguments(aniso, tmp_path):
    with pytest.raises(ValueError, match="normal_convention"):
        export_result(aniso, tmp_path, normal_convention="DirectX")
    with pytest.raises(ValueError, match="svbrdf must be an SVBRDF"):
        export_result(aniso.maps(), tmp_path)
    with pytest.raises(ValueError, match="camera must be a Camera"):
        export_result(aniso, tmp_path, camera=(32, 24))
    with pytest.raises(ValueError, match="manifest_extra may not set the generated manifest keys"):
        export_result(aniso, tmp_path, manifest_extra={"files": []})
    with pytest.raises(ValueError, match="manifest_extra must be a dict"):
        export_result(aniso, tmp_path, manifest_extra=[("a", 1)])
    with pytest.raises(ValueError, match="svbrdf.metadata may not set"):
        export_result(aniso.replace(metadata={"maps": {}}), tmp_path)
    with pytest.raises(ValueError, match="photo must have shape"):
        export_result(aniso, tmp_path, photo=np.zeros((4, 4)))
    assert not any(tmp_path.iterdir())          # rejected before anything is written
    assert set(FORMATS) == {"png8", "png16", "exr", "gltf"}


def test_read_maps_errors(aniso, tmp_path):
    with pytest.raises(ValueError, match="not a directory"):
        read_maps(tmp_path / "missing")
    with pytest.raises(ValueError, match="lacks diffuse.png"):
        read_maps(tmp_path)
    export_result(aniso, tmp_path, formats=("png8",), zip=False)
    (tmp_path / "svbrdf.json").write_text('{"format": "other"}')
    with pytest.raises(ManifestError, match="manifest.format"):
        read_maps(tmp_path)
