"""Blender's glTF importer wires our material to the Principled BSDF (skipped without Debian's blender)."""

import json
import shutil
import subprocess

import pytest

from server.export import export_result

BLENDER = shutil.which("blender")

_SCRIPT = """
import bpy, json
import numpy
if not hasattr(numpy, "bool"):  # Debian's Blender 3.4 importer still uses the removed numpy.bool alias
    numpy.bool = numpy.bool_
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath={path!r})
mat = bpy.data.materials["material"]
node = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
print("SVBRDF_RESULT " + json.dumps({{
    "version": list(bpy.app.version),
    "linked": {{s.name: s.is_linked for s in node.inputs}},
    "ior": node.inputs["IOR"].default_value,
}}))
"""


@pytest.mark.skipif(BLENDER is None, reason="blender is not installed (Debian package 'blender', ~215 MB download)")
def test_blender_import_connects_principled_inputs(aniso, tmp_path):
    paths = export_result(aniso, tmp_path, formats=("png16", "gltf"), zip=False)
    run = subprocess.run(
        [BLENDER, "-b", "--factory-startup", "--python-exit-code", "1",
         "--python-expr", _SCRIPT.format(path=str(paths["material.gltf"]))],
        capture_output=True, text=True, timeout=180, check=False)
    lines = [line for line in run.stdout.splitlines() if line.startswith("SVBRDF_RESULT ")]
    assert run.returncode == 0 and lines, run.stdout[-2000:] + run.stderr[-2000:]
    result = json.loads(lines[-1].removeprefix("SVBRDF_RESULT "))
    version, linked = tuple(result["version"]), result["linked"]
    for socket in ("Base Color", "Roughness", "Normal"):
        assert linked[socket], socket
    assert result["ior"] == pytest.approx(1.5)
    if version >= (4, 0):
        # Principled v2: F0 = ((IOR - 1) / (IOR + 1))^2 * 2 * level * tint, tint = 25 * specular.png
        assert linked["Specular Tint"]
        assert linked["Anisotropic"] and linked["Tangent"]
    elif version >= (3, 3):
        # Principled v1: the importer converts the F0 colour into Specular (F0 / 0.08) and a tint
        assert linked["Specular"]
