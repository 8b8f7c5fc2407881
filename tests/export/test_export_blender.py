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


_GLB_SCRIPT = """
import bpy, json
import numpy
if not hasattr(numpy, "bool"):
    numpy.bool = numpy.bool_
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath={path!r})
mat = bpy.data.materials["material"]
node = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
images = [i for i in bpy.data.images if i.size[0] > 0]
print("SVBRDF_RESULT " + json.dumps({{
    "linked": {{s.name: s.is_linked for s in node.inputs}},
    "images": sorted([list(i.size) for i in images]),
    "packed": all(i.packed_file is not None for i in images),
}}))
"""


@pytest.mark.skipif(BLENDER is None, reason="blender is not installed (Debian package 'blender', ~215 MB download)")
def test_blender_imports_the_self_contained_glb_alone(aniso, tmp_path):
    paths = export_result(aniso, tmp_path / "out", zip=False)
    lone = tmp_path / "lone" / "material.glb"          # nothing beside it
    lone.parent.mkdir()
    lone.write_bytes(paths["material.glb"].read_bytes())
    run = subprocess.run(
        [BLENDER, "-b", "--factory-startup", "--python-exit-code", "1",
         "--python-expr", _GLB_SCRIPT.format(path=str(lone))],
        capture_output=True, text=True, timeout=180, check=False)
    lines = [line for line in run.stdout.splitlines() if line.startswith("SVBRDF_RESULT ")]
    assert run.returncode == 0 and lines, run.stdout[-2000:] + run.stderr[-2000:]
    result = json.loads(lines[-1].removeprefix("SVBRDF_RESULT "))
    for socket in ("Base Color", "Roughness", "Normal"):
        assert result["linked"][socket], socket
    assert result["packed"] and len(result["images"]) >= 4
    assert all(size == [aniso.shape[1], aniso.shape[0]] for size in result["images"])
