"""Auxiliary images and sub-results of export_result (confidence maps, master tiles)."""

import json
import zipfile

import numpy as np
import pytest

from server.export import export_result, read_maps
from server.material import SVBRDF


def test_extra_images_and_results_land_in_folder_zip_and_manifest(tmp_path):
    maps = SVBRDF.constant((12, 16), diffuse=0.3, roughness=0.4)
    tile = SVBRDF.constant((6, 6), diffuse=0.6, roughness=0.2)
    confidence = np.linspace(0, 1, 12 * 16, dtype=np.float32).reshape(12, 16)
    written = export_result(maps, tmp_path, formats=("png16", "exr", "gltf"), extra_images={"confidence": confidence},
                            extra_results={"tile": tile})
    assert {"confidence.png", "confidence.exr", "tile/diffuse.png", "tile/svbrdf.json"} <= set(written)
    doc = json.loads((tmp_path / "svbrdf.json").read_text())
    assert doc["extras"]["confidence"]["files"] == ["confidence.png", "confidence.exr"]
    assert doc["extras"]["tile"]["folder"] == "tile"
    members = zipfile.ZipFile(tmp_path / "result.zip").namelist()
    assert "confidence.exr" in members and "tile/roughness.png" in members
    np.testing.assert_allclose(read_maps(tmp_path / "tile").diffuse, 0.6, atol=1e-6)


@pytest.mark.parametrize("images", [{"normal": np.zeros((4, 4))}, {"bad name": np.zeros((4, 4))},
                                    {"preview_maps": np.zeros((4, 4))}, {"metallicRoughness": np.zeros((4, 4))},
                                    {"confidence": np.full((4, 4), np.nan)}, {"confidence": np.zeros((4, 4, 2))}])
def test_bad_extras_are_rejected(tmp_path, images):
    with pytest.raises(ValueError, match="extra"):
        export_result(SVBRDF.constant((4, 4)), tmp_path, extra_images=images)
