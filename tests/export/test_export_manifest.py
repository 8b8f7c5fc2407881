"""svbrdf.json: building, writing, reading and validation errors."""

import copy
import fractions
import json
import re

import numpy as np
import pytest

from server.export import manifest
from server.export.manifest import ManifestError

from .conftest import SHAPE


def _maps_section(anisotropic):
    entry = lambda name, enc: {"files": [{"path": f"{name}.png", "format": "png", "encoding": enc,
                                          "channels": "RGB", "bits": 16}], "clipped_fraction": 0.0}
    maps = {"diffuse": entry("diffuse", "srgb"), "specular": entry("specular", "srgb"),
            "roughness": entry("roughness", "linear"), "normal": entry("normal", "normal_opengl")}
    if anisotropic:
        maps["anisotropy"] = entry("anisotropy", "khr_anisotropy")
    return maps


@pytest.fixture
def doc(maps, camera):
    return manifest.build_manifest(maps, maps=_maps_section(maps.is_anisotropic), files=["diffuse.png"],
                                   camera=camera, extra={"timings": {"fit_s": 1.5}})


@pytest.fixture
def aniso_doc(aniso):
    return manifest.build_manifest(aniso, maps=_maps_section(True), files=["diffuse.png"],
                                   extra={"timings": {"fit_s": 1.5}})


def test_build_manifest_contents(doc, maps):
    assert doc["format"] == "svbrdf-result" and doc["format_version"] == 1
    assert doc["software"]["name"] == "svbrdf-capture"
    assert doc["model"] == "ggx"
    assert doc["size"] == {"width": SHAPE[1], "height": SHAPE[0]}
    assert doc["anisotropic"] is maps.is_anisotropic
    conv = doc["conventions"]
    assert conv["normals"]["convention"] == "opengl" and conv["normals"]["encoding"] == "0.5 * (n + 1)"
    assert conv["albedo_scale"]["calibrated"] is False
    assert doc["capture"]["camera"]["width"] == SHAPE[1]
    assert doc["method"] == {"name": "test", "iterations": 3}      # from svbrdf.metadata
    assert doc["quality"] == {"rmse": 0.01}
    assert doc["timings"] == {"fit_s": 1.5}                        # from extra


def test_write_read_round_trip(doc, tmp_path):
    path = manifest.write_manifest(doc, tmp_path / "svbrdf.json")
    assert manifest.read_manifest(path) == doc


def test_albedo_scale_override(maps):
    doc = manifest.build_manifest(maps, maps=_maps_section(maps.is_anisotropic), files=[],
                                  extra={"albedo_scale": {"calibrated": True, "note": "grey card"}})
    assert doc["conventions"]["albedo_scale"] == {"calibrated": True, "note": "grey card"}
    assert "albedo_scale" not in doc


@pytest.mark.parametrize("key", ["maps", "files", "format", "conventions"])
def test_extra_may_not_set_generated_keys(maps, key):
    with pytest.raises(ValueError, match="generated manifest keys"):
        manifest.build_manifest(maps, maps=_maps_section(maps.is_anisotropic), files=[], extra={key: 1})


def test_bad_normal_convention(maps):
    with pytest.raises(ValueError, match="normal_convention"):
        manifest.build_manifest(maps, maps=_maps_section(maps.is_anisotropic), files=[], normal_convention="y-down")


def _set(doc, path, value):
    target = doc
    for key in path[:-1]:
        target = target[key]
    if value is _DELETE:
        del target[path[-1]]
    else:
        target[path[-1]] = value


_DELETE = object()

BAD = [
    (("format",), "svbrdf", "manifest.format: must be one of"),
    (("format_version",), 2, "manifest.format_version: must be one of"),
    (("format_version",), True, "manifest.format_version: must be one of"),
    (("model",), _DELETE, "manifest.model: required key is missing"),
    (("size", "width"), 0, "manifest.size.width: must be a positive integer"),
    (("size", "height"), 2.5, "manifest.size.height: must be a positive integer"),
    (("anisotropic",), "no", "manifest.anisotropic: must be a boolean"),
    (("conventions", "normals", "convention"), "dx", "manifest.conventions.normals.convention"),
    (("conventions", "albedo_scale"), "relative", "manifest.conventions.albedo_scale: must be an object"),
    (("maps", "diffuse", "files", 0, "path"), "../diffuse.png", "must be a relative path"),
    (("maps", "diffuse", "files", 0, "path"), "/tmp/diffuse.png", "must be a relative path"),
    (("maps", "diffuse", "files", 0, "encoding"), "gamma22", "manifest.maps.diffuse.files[0].encoding"),
    (("maps", "diffuse", "files", 0, "format"), "jpg", "manifest.maps.diffuse.files[0].format"),
    (("maps", "diffuse", "files", 0, "bits"), 12, "manifest.maps.diffuse.files[0].bits"),
    (("maps", "roughness", "clipped_fraction"), "0", "manifest.maps.roughness.clipped_fraction: must be a number"),
    (("maps", "specular"), _DELETE, "manifest.maps.specular: required map is missing"),
    (("maps", "albedo"), {"files": []}, "manifest.maps.albedo: unknown map"),
    (("maps", "normal", "files"), {}, "manifest.maps.normal.files: must be a list"),
    (("files",), ["ok.png", "a\\b.png"], "manifest.files[1]: must be a relative path"),
    (("timings", "fit_s"), "slow", "manifest.timings.fit_s: must be a number"),
    (("capture",), [], "manifest.capture: must be an object"),
    (("software",), {"name": "x"}, "manifest.software.version: required key is missing"),
]


@pytest.mark.parametrize("path, value, message", BAD, ids=[m.split(":")[0] for _, _, m in BAD])
def test_validation_errors(aniso_doc, path, value, message):
    bad = copy.deepcopy(aniso_doc)
    _set(bad, path, value)
    with pytest.raises(ManifestError, match=re.escape(message)):
        manifest.validate_manifest(bad)


def test_anisotropic_flag_must_match_maps(doc):
    bad = copy.deepcopy(doc)
    bad["anisotropic"] = not bad["anisotropic"]
    with pytest.raises(ManifestError, match="manifest.anisotropic"):
        manifest.validate_manifest(bad)


def test_validation_error_is_a_value_error():
    with pytest.raises(ValueError, match="manifest: must be an object"):
        manifest.validate_manifest([])


def test_read_manifest_rejects_invalid_json(tmp_path):
    (tmp_path / "svbrdf.json").write_text("{not json")
    with pytest.raises(ManifestError, match="not valid JSON"):
        manifest.read_manifest(tmp_path / "svbrdf.json")


def test_write_manifest_validates(doc, tmp_path):
    bad = dict(doc, files="x")
    with pytest.raises(ManifestError):
        manifest.write_manifest(bad, tmp_path / "svbrdf.json")
    assert not (tmp_path / "svbrdf.json").exists()


def test_to_jsonable_handles_exif_values():
    value = {"ExposureTime": fractions.Fraction(1, 60), "ISO": np.int32(100), "Gain": np.float32(0.5),
             "Make": b"Phone\x00", "Size": (3, 4), "Matrix": np.eye(2), "Bad": float("nan"), 7: None}
    out = manifest.to_jsonable(value)
    assert out == {"ExposureTime": 1 / 60, "ISO": 100, "Gain": 0.5, "Make": "Phone", "Size": [3, 4],
                   "Matrix": [[1.0, 0.0], [0.0, 1.0]], "Bad": None, "7": None}
    json.dumps(out, allow_nan=False)


@pytest.mark.parametrize("calibrated", [True, False])
def test_rig_result_states_one_albedo_scale_and_metres(tmp_path, maps, calibrated):
    """A rig result's manifest: units in metres, one albedo-scale statement; written, read back, validated."""
    from server.export import export_result, read_maps
    from server.fourier import default_rig

    conventions = default_rig(radiance_calibrated=calibrated).result_conventions()
    rig_maps = maps.replace(metadata={"method": {"name": "fourier"}, **conventions})
    export_result(rig_maps, tmp_path / "a", formats=("png16",), zip=False)
    doc = manifest.read_manifest(tmp_path / "a" / "svbrdf.json")
    assert doc["conventions"]["albedo_scale"] == conventions["albedo_scale"]
    assert doc["conventions"]["albedo_scale"]["calibrated"] is calibrated
    assert doc["conventions"]["albedo_scale"]["note"].startswith("absolute" if calibrated else "relative")
    assert doc["conventions"]["units"] == conventions["units"] and "metres" in doc["conventions"]["units"]
    text = json.dumps({k: v for k, v in doc.items() if k != "conventions"})
    assert "scale" not in doc and "absolute" not in text and "relative" not in text and "camera heights" not in text
    export_result(read_maps(tmp_path / "a"), tmp_path / "b", formats=("png16",), zip=False)
    again = manifest.read_manifest(tmp_path / "b" / "svbrdf.json")
    assert again["conventions"] == doc["conventions"]


def test_photo_results_keep_camera_heights(doc):
    assert "camera heights" in doc["conventions"]["units"] and doc["conventions"]["units"] == manifest.DEFAULT_UNITS
    bad = copy.deepcopy(doc)
    bad["conventions"]["units"] = 1
    with pytest.raises(ManifestError, match="conventions.units"):
        manifest.validate_manifest(bad)
