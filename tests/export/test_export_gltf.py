"""material.gltf read back with pygltflib: wiring, extensions, channel layouts and geometry."""

import json

import numpy as np
import pygltflib
import pytest

from server.export import gltf, png

from .conftest import SHAPE, step


def _write(svbrdf, folder, **kw):
    pngs = png.write_map_pngs(svbrdf, folder)
    textures = {"base_color": "diffuse.png", "specular_color": "specular.png", "normal": "normal.png",
                "metallic_roughness": png.write_metallic_roughness_png(svbrdf, folder).name}
    if svbrdf.is_anisotropic:
        textures["anisotropy"] = pngs["anisotropy"].name
    return gltf.write_gltf(folder, svbrdf.shape, textures, **kw)


def _accessor(doc, blob, index):
    acc = doc.accessors[index]
    view = doc.bufferViews[acc.bufferView]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
    dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_SHORT: np.uint16}[acc.componentType]
    data = np.frombuffer(blob, dtype, count=acc.count * width, offset=view.byteOffset + acc.byteOffset)
    return data.reshape(acc.count, width) if width > 1 else data


def _texture_uri(doc, info):
    index = info["index"] if isinstance(info, dict) else info.index
    return doc.images[doc.textures[index].source].uri


def test_texture_wiring_and_factors(maps, tmp_path):
    paths = _write(maps, tmp_path)
    doc = pygltflib.GLTF2().load(str(paths["gltf"]))
    mat = doc.materials[0]
    pbr = mat.pbrMetallicRoughness
    assert _texture_uri(doc, pbr.baseColorTexture) == "diffuse.png"
    assert _texture_uri(doc, pbr.metallicRoughnessTexture) == "metallicRoughness.png"
    assert _texture_uri(doc, mat.normalTexture) == "normal.png"
    assert mat.normalTexture.scale == 1.0
    assert pbr.metallicFactor == 0.0 and pbr.roughnessFactor == 1.0
    assert pbr.baseColorFactor == [1.0, 1.0, 1.0, 1.0]
    spec = mat.extensions["KHR_materials_specular"]
    assert _texture_uri(doc, spec["specularColorTexture"]) == "specular.png"
    assert spec["specularFactor"] == 1.0
    ior = mat.extensions["KHR_materials_ior"]["ior"]
    f0_ior = ((ior - 1) / (ior + 1)) ** 2
    # F0 = f0(ior) * specularColorFactor * texture = texture: the texture is the absolute F0
    np.testing.assert_allclose(np.array(spec["specularColorFactor"]) * f0_ior, 1.0, rtol=1e-12)
    used = set(doc.extensionsUsed)
    assert {"KHR_materials_specular", "KHR_materials_ior"} <= used
    assert not doc.extensionsRequired
    if maps.is_anisotropic:
        ani = mat.extensions["KHR_materials_anisotropy"]
        assert _texture_uri(doc, ani["anisotropyTexture"]) == "anisotropy.png"
        assert ani["anisotropyStrength"] == 1.0 and ani["anisotropyRotation"] == 0.0
        assert "KHR_materials_anisotropy" in used
    else:
        assert "KHR_materials_anisotropy" not in mat.extensions and "KHR_materials_anisotropy" not in used
    assert all(not pathlib_like_absolute(img.uri) for img in doc.images)
    assert doc.buffers[0].uri == "material.bin"
    assert doc.samplers[0].wrapS == pygltflib.CLAMP_TO_EDGE
    wiring = gltf.texture_wiring(paths["gltf"])
    assert wiring["base_color"] == "diffuse.png" and wiring["specular_color"] == "specular.png"
    assert ("anisotropy" in wiring) == maps.is_anisotropic


def pathlib_like_absolute(uri):
    return uri.startswith("/") or ":" in uri or ".." in uri


def test_channel_layouts_of_the_wired_textures(aniso, tmp_path):
    paths = _write(aniso, tmp_path)
    wiring = gltf.texture_wiring(paths["gltf"])
    read = lambda role: png.read_png(tmp_path / wiring[role]).astype(np.float64) / 65535
    tol = step(16) + 1e-6
    mr = read("metallic_roughness")
    np.testing.assert_allclose(mr[..., 1], aniso.roughness, atol=tol)       # G = roughness
    assert np.all(mr[..., 2] == 0)                                           # B = metalness 0
    ani = read("anisotropy")
    np.testing.assert_allclose(2 * ani[..., :2] - 1, np.stack(
        [np.cos(aniso.anisotropy_rotation), np.sin(aniso.anisotropy_rotation)], -1), atol=2 * tol)
    np.testing.assert_allclose(ani[..., 2], aniso.anisotropy, atol=tol)      # B = strength
    np.testing.assert_allclose(2 * read("normal") - 1, aniso.normal, atol=2 * tol)


def test_geometry(maps, tmp_path):
    paths = _write(maps, tmp_path)
    doc = pygltflib.GLTF2().load(str(paths["gltf"]))
    blob = paths["bin"].read_bytes()
    assert doc.buffers[0].byteLength == len(blob)
    prim = doc.meshes[0].primitives[0]
    attrs = prim.attributes
    pos, nrm = _accessor(doc, blob, attrs.POSITION), _accessor(doc, blob, attrs.NORMAL)
    tan, uv = _accessor(doc, blob, attrs.TANGENT), _accessor(doc, blob, attrs.TEXCOORD_0)
    idx = _accessor(doc, blob, prim.indices)
    # unit quad with the maps' aspect ratio, z = 0, min/max recorded
    rows, cols = SHAPE
    np.testing.assert_allclose(np.ptp(pos, axis=0), [1.0, rows / cols, 0.0])
    assert doc.accessors[attrs.POSITION].min == pos.min(0).tolist()
    assert doc.accessors[attrs.POSITION].max == pos.max(0).tolist()
    # tangents: unit, orthogonal to the normals, w = +-1; bitangent = cross(N, T) * w points up (+y)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(tan[:, :3], axis=1), 1.0)
    np.testing.assert_allclose(np.einsum("ij,ij->i", nrm, tan[:, :3]), 0.0, atol=1e-7)
    assert set(np.abs(tan[:, 3])) == {1.0}
    bitangent = np.cross(nrm, tan[:, :3]) * tan[:, 3:]
    # the tangent runs along +u and the bitangent along -v (toward image row 0), as glTF's normal maps assume
    for a, b in [(0, 3), (1, 2)]:
        du, dp = uv[b] - uv[a], pos[b] - pos[a]
        assert du[0] > 0 and np.dot(dp, tan[a, :3]) > 0
    for a, b in [(0, 1), (3, 2)]:
        dv, dp = uv[b] - uv[a], pos[b] - pos[a]
        assert dv[1] > 0 and np.dot(dp, bitangent[a]) < 0
    # image row 0 (v = 0) is the quad's top edge (+y), column 0 (u = 0) its left edge (-x)
    top_left = np.argmin(uv[:, 0] + uv[:, 1])
    assert pos[top_left, 0] < 0 and pos[top_left, 1] > 0
    # both triangles face +z
    tri = pos[idx.reshape(-1, 3)]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(normals[:, 2] > 0)


def test_tileable_uses_repeat(aniso, tmp_path):
    doc = json.loads(_write(aniso, tmp_path, tileable=True)["gltf"].read_text())
    assert doc["samplers"][0]["wrapS"] == pygltflib.REPEAT == doc["samplers"][0]["wrapT"]


def test_write_gltf_rejects_bad_textures(aniso, tmp_path):
    png.write_map_pngs(aniso, tmp_path)
    base = {"base_color": "diffuse.png", "specular_color": "specular.png", "normal": "normal.png",
            "metallic_roughness": "diffuse.png"}
    with pytest.raises(ValueError, match="textures must map"):
        gltf.write_gltf(tmp_path, aniso.shape, {"base_color": "diffuse.png"})
    with pytest.raises(ValueError, match="does not exist"):
        gltf.write_gltf(tmp_path, aniso.shape, dict(base, metallic_roughness="missing.png"))
    with pytest.raises(ValueError, match="relative path"):
        gltf.write_gltf(tmp_path, aniso.shape, dict(base, normal="../normal.png"))
    with pytest.raises(ValueError, match="shape must be positive"):
        gltf.write_gltf(tmp_path, (0, 4), base)
