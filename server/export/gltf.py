"""``material.gltf`` and ``material.glb``: the maps on a textured quad, for Blender, Unity, Unreal and web viewers.

Geometry
--------
One quad, centred at the origin in the glTF XY plane, front face +Z, so the
glTF frame *is* the capture world frame (docs/conventions.md: x along image
columns, y up the image, z toward the camera). Its long side is 1 and its
aspect ratio is the maps' (W / H). glTF's UV origin is the image's top-left,
so image row 0 is v = 0 (the quad's top edge, +y) and column 0 is u = 0 (its
left edge, -x). Vertex attributes: POSITION, NORMAL = +Z, TANGENT =
(+1, 0, 0, w = +1) and TEXCOORD_0. The bitangent ``cross(N, T) * w = +Y``
points up the image, which is the +Y of an OpenGL normal map and the
bitangent of KHR_materials_anisotropy, so no flips are needed anywhere.

Material
--------
- ``baseColorTexture`` = ``diffuse.png`` (sRGB), factor 1.
- ``metallicRoughnessTexture`` = ``metallicRoughness.png`` (G = roughness,
  B = metalness 0, R = 1 unused) with ``metallicFactor = 0`` and
  ``roughnessFactor = 1``: the material is a dielectric whatever a viewer
  reads from B, and roughness is the texture's G verbatim.
- ``normalTexture`` = an OpenGL normal map, scale 1.
- ``KHR_materials_specular``: ``specularFactor = 1``,
  ``specularColorTexture = specular.png`` (sRGB F0 colour) and
  ``specularColorFactor = [25, 25, 25]``, with ``KHR_materials_ior``
  ``ior = 1.5`` written out. The extension defines the dielectric Fresnel as

  .. math::

      F_0 = \\min\\left(\\left(\\frac{ior - 1}{ior + 1}\\right)^2 c_f\\, c_t, 1\\right)
      s_f s_t,\\qquad F_{90} = s_f s_t

  (c = specular colour factor and texture, s = specular factor and alpha of
  ``specularTexture``, absent = 1). With ior = 1.5 the IOR term is exactly
  0.04, so ``c_f = 1 / 0.04 = 25`` makes F0 equal our absolute F0 map
  (the product of F0 <= 1 and 1 is never clipped) and F90 = 1, as in our
  Schlick Fresnel. The ratified schema bounds ``specularColorFactor`` below
  by 0 only, and the spec says values above 1 are allowed (the product is
  clamped to 1). We do not use the spec-gloss route (``ior = 0``, factor 1):
  Blender's Principled BSDF clamps IOR to >= 1, which would import F0 = 0.
- ``KHR_materials_anisotropy`` (anisotropic maps only):
  ``anisotropyTexture = anisotropy.png`` (RG = direction, B = strength),
  ``anisotropyStrength = 1``, ``anisotropyRotation = 0``: strength and
  direction are the texture's verbatim, and the extension's
  ``alpha_t = mix(alpha, 1, s**2)``, ``alpha_b = alpha`` is the definition of
  :class:`~server.material.SVBRDF`'s anisotropy.

What does not carry over: glTF weights the diffuse lobe by
``1 - max(F)`` (energy conservation), our model adds it unweighted, so a glTF
renderer shows dielectrics about ``max(F0)`` (4 % for plastics) darker at
normal incidence, more at grazing angles.

Blender's importer (glTF-Blender-IO): Base Color, Roughness (from G),
Metallic (0) and Normal (via a Normal Map node) are linked. Since Blender 4.0
``specularColorTexture * specularColorFactor`` drives "Specular Tint",
``0.5 * specularFactor`` "Specular IOR Level" and ior "IOR", and Principled's
``F0 = ((IOR - 1) / (IOR + 1))**2 * 2 * level * tint`` gives our F0 back;
``anisotropyTexture`` drives "Anisotropic", "Anisotropic Rotation" and
"Tangent" (importer since 4.0). Blender 3.x converts the specular colour into
its scalar "Specular" (``F0 / 0.08`` in luminance) and "Specular Tint" and
does not import anisotropy.

``material.gltf`` references its files by relative URI, geometry in
``material.bin`` (:func:`write_gltf`; whole inside the result folder or
zip). ``material.glb`` (:func:`write_glb`) is the same document as one
self-contained binary glTF, the textures embedded as 8-bit PNGs: the
one-file download.

Examples
--------
>>> quad_vertices((2, 4))["POSITION"]
array([[-0.5 ,  0.25,  0.  ],
       [-0.5 , -0.25,  0.  ],
       [ 0.5 , -0.25,  0.  ],
       [ 0.5 ,  0.25,  0.  ]], dtype=float32)
"""

from __future__ import annotations

import pathlib

import numpy as np
import pygltflib

import server

from ._files import file_name

GLTF_IOR = 1.5
"""The ior written to KHR_materials_ior (the glTF default)."""

SPECULAR_COLOR_FACTOR = (GLTF_IOR + 1.0) ** 2 / (GLTF_IOR - 1.0) ** 2
"""25: undoes the IOR's 0.04 so that specularColorTexture is the absolute F0."""

TEXTURE_ROLES = ("base_color", "metallic_roughness", "normal", "specular_color", "anisotropy")
"""Texture slots of the material, in image order."""

EXTENSIONS = ("KHR_materials_specular", "KHR_materials_ior", "KHR_materials_anisotropy")

_QUAD_INDICES = np.array([0, 1, 2, 0, 2, 3], np.uint16)


def quad_vertices(shape):
    """Vertex attributes of the textured quad for maps of (H, W) ``shape``.

    Returns
    -------
    dict
        ``POSITION``, ``NORMAL`` (4, 3), ``TANGENT`` (4, 4) and ``TEXCOORD_0``
        (4, 2) float32 arrays for the corners top-left, bottom-left,
        bottom-right, top-right (counter-clockwise seen from +Z).
    """
    rows, cols = shape
    if rows < 1 or cols < 1:
        raise ValueError(f"shape must be positive, got {shape}")
    half_w, half_h = 0.5 * cols / max(rows, cols), 0.5 * rows / max(rows, cols)
    uv = np.array([[0, 0], [0, 1], [1, 1], [1, 0]], np.float32)
    position = np.zeros((4, 3), np.float32)
    position[:, 0] = (2 * uv[:, 0] - 1) * half_w
    position[:, 1] = (1 - 2 * uv[:, 1]) * half_h
    return {
        "POSITION": position,
        "NORMAL": np.tile(np.array([0, 0, 1], np.float32), (4, 1)),
        "TANGENT": np.tile(np.array([1, 0, 0, 1], np.float32), (4, 1)),
        "TEXCOORD_0": uv,
    }


def write_gltf(folder, shape, textures, *, tileable=False, name="material"):
    """Write ``material.gltf`` and ``material.bin`` referencing texture files in ``folder``.

    The file names are the ``gltf`` and ``gltf_bin`` rows of :data:`server.export.RESULT_FILES`.

    Parameters
    ----------
    folder : str or Path
        Output folder; the textures must already be there.
    shape : (int, int)
        (H, W) of the maps: the quad's aspect ratio.
    textures : dict
        Role -> file name relative to ``folder``, for ``base_color``,
        ``metallic_roughness``, ``normal`` (OpenGL), ``specular_color`` and
        optionally ``anisotropy``.
    tileable : bool
        Sampler wrap mode: REPEAT for tileable maps, else CLAMP_TO_EDGE.
    name : str
        Node, mesh and material name.

    Returns
    -------
    dict
        ``{"gltf": Path, "bin": Path}``.
    """
    folder = pathlib.Path(folder)
    required = set(TEXTURE_ROLES) - {"anisotropy"}
    if not required <= set(textures) or not set(textures) <= set(TEXTURE_ROLES):
        raise ValueError(f"textures must map {sorted(required)} (and optionally 'anisotropy') to files, "
                         f"got {sorted(textures)}")
    for role, uri in textures.items():
        if pathlib.PurePosixPath(uri).is_absolute() or ".." in pathlib.PurePosixPath(uri).parts:
            raise ValueError(f"textures[{role!r}] must be a relative path inside folder, got {uri!r}")
        if not (folder / uri).is_file():
            raise ValueError(f"textures[{role!r}] = {uri!r} does not exist in {folder}")
    blob, accessors, views = _geometry(quad_vertices(shape))
    bin_path = folder / file_name("gltf_bin")
    bin_path.write_bytes(blob)
    roles = [r for r in TEXTURE_ROLES if r in textures]
    images = [pygltflib.Image(uri=textures[r], mimeType=pygltflib.IMAGEPNG, name=r) for r in roles]
    gltf = _document(shape, roles, images, accessors, views, pygltflib.Buffer(uri=bin_path.name, byteLength=len(blob)),
                     tileable=tileable, name=name)
    gltf_path = folder / file_name("gltf")
    gltf_path.write_text(gltf.to_json(indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return {"gltf": gltf_path, "bin": bin_path}


def write_glb(path, shape, textures, *, tileable=False, name="material"):
    """Write a self-contained binary glTF: the quad and material of :func:`write_gltf`, textures embedded.

    Parameters
    ----------
    path : str or Path
        The ``.glb`` file to write.
    shape : (int, int)
        (H, W) of the maps: the quad's aspect ratio.
    textures : dict
        Role -> PNG file bytes, for the roles of :func:`write_gltf`
        (``anisotropy`` optional). They are stored in the binary chunk
        (one bufferView each, ``mimeType`` image/png), so the file needs
        nothing beside it.
    tileable : bool
        Sampler wrap mode: REPEAT for tileable maps, else CLAMP_TO_EDGE.
    name : str
        Node, mesh and material name.

    Returns
    -------
    Path
        ``path``.
    """
    required = set(TEXTURE_ROLES) - {"anisotropy"}
    if not required <= set(textures) or not set(textures) <= set(TEXTURE_ROLES):
        raise ValueError(f"textures must map {sorted(required)} (and optionally 'anisotropy') to PNG bytes, "
                         f"got {sorted(textures)}")
    roles = [r for r in TEXTURE_ROLES if r in textures]
    for role in roles:
        if not isinstance(textures[role], bytes) or not textures[role].startswith(b"\x89PNG\r\n\x1a\n"):
            raise ValueError(f"textures[{role!r}] must be the bytes of a PNG file")
    blob, accessors, views = _geometry(quad_vertices(shape))
    blob, images = bytearray(blob), []
    for role in roles:
        views.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(textures[role])))
        images.append(pygltflib.Image(bufferView=len(views) - 1, mimeType=pygltflib.IMAGEPNG, name=role))
        blob += textures[role]
        blob += b"\0" * (-len(blob) % 4)
    gltf = _document(shape, roles, images, accessors, views, pygltflib.Buffer(byteLength=len(blob)),
                     tileable=tileable, name=name)
    gltf.set_binary_blob(bytes(blob))
    path = pathlib.Path(path)
    path.write_bytes(b"".join(gltf.save_to_bytes()))
    return path


def _document(shape, roles, images, accessors, views, buffer, *, tileable, name):
    """The glTF document of the textured quad (images given, in ``roles`` order)."""
    wrap = pygltflib.REPEAT if tileable else pygltflib.CLAMP_TO_EDGE
    return pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0", generator=f"svbrdf-capture {server.__version__}"),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(mesh=0, name=name)],
        meshes=[pygltflib.Mesh(name=name, primitives=[pygltflib.Primitive(
            attributes=pygltflib.Attributes(POSITION=0, NORMAL=1, TANGENT=2, TEXCOORD_0=3),
            indices=4, material=0, mode=pygltflib.TRIANGLES)])],
        materials=[_material(name, {role: i for i, role in enumerate(roles)})],
        textures=[pygltflib.Texture(sampler=0, source=i) for i in range(len(roles))],
        images=images,
        samplers=[pygltflib.Sampler(magFilter=pygltflib.LINEAR, minFilter=pygltflib.LINEAR_MIPMAP_LINEAR,
                                    wrapS=wrap, wrapT=wrap)],
        accessors=accessors,
        bufferViews=views,
        buffers=[buffer],
        extensionsUsed=[e for e in EXTENSIONS if e != "KHR_materials_anisotropy" or "anisotropy" in roles],
    )


def texture_wiring(path):
    """Read a glTF written by :func:`write_gltf` and report its texture wiring.

    Returns
    -------
    dict
        Role -> image URI for every texture the first material uses (roles as
        in :data:`TEXTURE_ROLES`), plus ``extensions``: the material's
        extension dicts.
    """
    gltf = pygltflib.GLTF2().load(str(path))
    material = gltf.materials[0]
    pbr = material.pbrMetallicRoughness
    uri = lambda info: None if info is None else gltf.images[gltf.textures[_index(info)].source].uri
    ext = material.extensions or {}
    wiring = {
        "base_color": uri(pbr.baseColorTexture),
        "metallic_roughness": uri(pbr.metallicRoughnessTexture),
        "normal": uri(material.normalTexture),
        "specular_color": uri(ext.get("KHR_materials_specular", {}).get("specularColorTexture")),
        "anisotropy": uri(ext.get("KHR_materials_anisotropy", {}).get("anisotropyTexture")),
    }
    wiring = {role: u for role, u in wiring.items() if u is not None}
    wiring["extensions"] = ext
    return wiring


def _index(info):
    return info["index"] if isinstance(info, dict) else info.index


def _material(name, index):
    """The material JSON, ``index`` mapping texture role -> texture index."""
    extensions = {
        "KHR_materials_specular": {
            "specularFactor": 1.0,
            "specularColorFactor": [SPECULAR_COLOR_FACTOR] * 3,
            "specularColorTexture": {"index": index["specular_color"]},
        },
        "KHR_materials_ior": {"ior": GLTF_IOR},
    }
    if "anisotropy" in index:
        extensions["KHR_materials_anisotropy"] = {
            "anisotropyStrength": 1.0,
            "anisotropyRotation": 0.0,
            "anisotropyTexture": {"index": index["anisotropy"]},
        }
    return pygltflib.Material(
        name=name,
        pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0],
            baseColorTexture=pygltflib.TextureInfo(index=index["base_color"]),
            metallicFactor=0.0,
            roughnessFactor=1.0,
            metallicRoughnessTexture=pygltflib.TextureInfo(index=index["metallic_roughness"]),
        ),
        normalTexture=pygltflib.NormalMaterialTexture(index=index["normal"], scale=1.0),
        doubleSided=False,
        extensions=extensions,
    )


def _geometry(vertices):
    """Pack vertex attributes and indices into one buffer: (bytes, accessors, bufferViews)."""
    arrays = [vertices[k] for k in ("POSITION", "NORMAL", "TANGENT", "TEXCOORD_0")] + [_QUAD_INDICES]
    types = [pygltflib.VEC3, pygltflib.VEC3, pygltflib.VEC4, pygltflib.VEC2, pygltflib.SCALAR]
    blob, accessors, views = bytearray(), [], []
    for i, (array, kind) in enumerate(zip(arrays, types)):
        is_index = array.dtype == np.uint16
        views.append(pygltflib.BufferView(
            buffer=0, byteOffset=len(blob), byteLength=array.nbytes,
            target=pygltflib.ELEMENT_ARRAY_BUFFER if is_index else pygltflib.ARRAY_BUFFER))
        accessors.append(pygltflib.Accessor(
            bufferView=i, byteOffset=0, count=len(array), type=kind,
            componentType=pygltflib.UNSIGNED_SHORT if is_index else pygltflib.FLOAT,
            min=_bound(array, np.min, is_index) if i in (0, 4) else None,
            max=_bound(array, np.max, is_index) if i in (0, 4) else None))
        blob += array.tobytes()
        blob += b"\0" * (-len(blob) % 4)
    return bytes(blob), accessors, views


def _bound(array, fn, is_index):
    """Accessor min/max (required for POSITION; given for the indices too)."""
    if is_index:
        return [int(fn(array))]
    return [float(v) for v in fn(array, axis=0)]
