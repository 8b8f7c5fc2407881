"""Export of SVBRDF results: PNG, EXR, glTF, manifest, previews and zip.

The front door is :func:`export_result`, which writes the result folder of
docs/conventions.md; :func:`read_maps` reads one back. One module per format:

- :mod:`.png` -- 8/16-bit map PNGs (colour maps sRGB, the rest linear)
- :mod:`.exr` -- float32 EXR maps, linear
- :mod:`.gltf` -- ``material.gltf`` + ``material.bin``: a textured quad
  (the specular and anisotropy mappings are documented there), and the same
  as one self-contained ``material.glb`` (textures embedded, 8-bit)
- :mod:`.manifest` -- ``svbrdf.json`` and its validation
- :mod:`.previews` -- ``preview_relight.png`` and ``preview_maps.png``
- :mod:`.archive` -- ``result.zip`` and ``result_full.zip``

Which format writes which file, under what name, and what each file is
(role, media type, the label people see) is stated once, in
:data:`RESULT_FILES` (:mod:`server.export._files`); the writers take their
names from it, :func:`describe` tells what a file of a result is and
:func:`result_files` which files an export writes. Texture channel layouts
and the normal conventions are stated once, in :mod:`server.export._layout`;
map sizes in :mod:`server.export._size`.

Result folder (defaults: ``formats=("png16", "gltf")``,
``normal_convention="opengl"``, ``max_side=2048``; anisotropic maps)::

    diffuse.png  specular.png  roughness.png  normal.png  anisotropy.png
    metallicRoughness.png  material.gltf  material.bin  material.glb
    preview_relight.png  preview_maps.png  svbrdf.json  result.zip

Maps longer than ``max_side`` are area-averaged down to it; with
``full_resolution=True`` the maps at their own size go to
``result_full.zip`` as well. With ``"exr"`` in ``formats`` the float maps
``diffuse.exr  specular.exr  roughness.exr  normal.exr  anisotropy.exr
anisotropy_rotation.exr`` are added. ``result.zip`` holds every file but
the ``.glb``, which is a download of its own.

With ``normal_convention="directx"`` (Unreal) ``normal.png`` and
``normal.exr`` have Y flipped, and ``normal_opengl.png`` is added for the
glTF, whose normal maps are OpenGL by specification.
"""

from __future__ import annotations

import os
import pathlib
import threading
import time

import numpy as np

from server.material import SVBRDF, Camera, to_ggx

from . import exr, gltf, manifest, png, previews
from ._files import (RESULT_FILES, ROLES, ResultFile, describe, downloads, file_name, full_zip_members,
                     in_table_order, map_file_name, map_names, result_file, result_files, zip_members)
from ._layout import NORMAL_CONVENTIONS, check_convention, encode_metallic_roughness
from ._size import DEFAULT_MAX_SIDE, reduced, reduced_shape, resized_image as reduced_image
from .archive import FULL_ZIP_NAME, ZIP_NAME, write_members, write_zip
from .manifest import (GENERATED_KEYS, ManifestError, build_manifest, check_extra, read_manifest,
                       write_manifest)

FORMATS = ("png8", "png16", "exr", "gltf")
"""Accepted ``formats``: exactly one PNG depth, optionally EXR and glTF."""

MANIFEST_NAME = file_name("manifest")
"""The manifest (the ``manifest`` row of :data:`RESULT_FILES`)."""

GLB_NAME = file_name("glb")
"""The self-contained binary glTF (textures embedded, 8-bit): the one-file download."""

_CORE_MAPS = ("diffuse", "specular", "roughness", "normal")

__all__ = [
    "DEFAULT_MAX_SIDE", "FORMATS", "FULL_ZIP_NAME", "GLB_NAME", "MANIFEST_NAME", "ZIP_NAME", "NORMAL_CONVENTIONS",
    "RESULT_FILES", "ROLES", "ResultFile", "describe", "downloads", "file_name", "full_zip_members", "in_table_order",
    "map_file_name", "map_names", "result_file", "result_files", "zip_members",
    "ManifestError", "export_result", "read_manifest",
    "read_maps", "archive", "exr", "gltf", "manifest", "png", "previews",
]


def export_result(svbrdf, folder, *, photo=None, camera=None, manifest_extra=None,
                  formats=("png16", "gltf"), zip=True, normal_convention="opengl",
                  extra_images=None, extra_results=None, max_side=DEFAULT_MAX_SIDE, full_resolution=False):
    """Write the result folder of an SVBRDF.

    Parameters
    ----------
    svbrdf : SVBRDF
        The maps. Non-GGX maps (``blinn_phong``, ``model_a``) are converted
        with :func:`server.material.to_ggx` first; the fit error goes to the
        manifest's ``conversion`` section. ``metadata`` is merged into the
        manifest; ``metadata["tileable"]`` (default False) makes the glTF
        sampler wrap with REPEAT instead of CLAMP_TO_EDGE.
    folder : str or Path
        Output folder, created if missing; files of the same names are replaced.
    photo : (H, W, 3) ndarray, optional
        The input flash photo for ``preview_relight.png``: float linear RGB or
        uint8 / uint16 sRGB codes.
    camera : Camera, optional
        Capture geometry: recorded in the manifest and used for the previews
        (see :func:`server.export.previews.preview_camera`).
    manifest_extra : dict, optional
        More manifest content (capture, method, timings, quality, ...), merged
        over ``svbrdf.metadata``; generated keys (``maps``, ``files``, ...)
        may not be set.
    formats : sequence of str
        From :data:`FORMATS`: exactly one of ``"png16"`` (default; 16 bits
        per channel, where precision matters) and ``"png8"``, plus optionally
        ``"exr"`` and ``"gltf"`` (default: ``material.gltf`` + ``.bin``
        beside the PNGs, and the self-contained ``material.glb``).
    zip : bool
        Also write ``result.zip`` holding every other file but the ``.glb``
        files (a download of their own).
    normal_convention : {"opengl", "directx"}
        Y direction of ``normal.png`` / ``normal.exr`` (DirectX for Unreal).
    extra_images : dict, optional
        Auxiliary per-pixel images by name (e.g. ``{"confidence": (H, W)}``), (H, W) or (H, W, 3)
        linear floats: each is written as ``<name>.png`` (16-bit, clipped to [0, 1]) and, with
        ``"exr"``, ``<name>.exr``, reduced to ``max_side`` like the maps (so an image on the maps'
        pixel grid stays on it), and listed in the manifest under ``extras``.
    extra_results : dict, optional
        Auxiliary SVBRDFs by name (e.g. ``{"tile": master_tile}``): each is
        exported into the subfolder ``<name>/`` with the same formats and
        ``max_side`` (no zip of its own); its files join the zip and the
        manifest's ``extras``.
    max_side : int or None
        Long side (pixels) of the maps, extra images and extra results in
        the folder (:data:`DEFAULT_MAX_SIDE`, 2048): larger ones are
        area-averaged down (:mod:`server.export._size`); None keeps their size.
    full_resolution : bool
        Also write ``result_full.zip``: the map PNGs (and EXRs with
        ``"exr"``), ``metallicRoughness.png`` and the extra images at the
        maps' own size, with the folder's ``material.gltf``, ``material.bin``
        and ``svbrdf.json``. Written straight into the archive (no loose
        full-size files).

    Returns
    -------
    dict
        File name (relative to ``folder``) -> Path of everything written, in
        writing order; ``svbrdf.json``, ``result.zip`` and
        ``result_full.zip`` last. The names are :func:`result_files` of the
        same arguments, each described by :data:`RESULT_FILES`. The
        manifest's ``timings.export_s`` is the time spent up to writing it;
        its ``export`` section gives the map size written, the size they
        were made at and the archives.

    Raises
    ------
    ValueError
        For a bad ``svbrdf``, ``formats``, ``normal_convention``, ``camera``,
        ``photo``, ``manifest_extra`` or ``max_side``.
    """
    start = time.perf_counter()
    if not isinstance(svbrdf, SVBRDF):
        raise ValueError(f"svbrdf must be an SVBRDF, got {type(svbrdf).__name__}")
    if camera is not None and not isinstance(camera, Camera):
        raise ValueError(f"camera must be a Camera or None, got {type(camera).__name__}")
    bits, want_exr, want_gltf = _parse_formats(formats)
    check_convention(normal_convention)
    check_extra(svbrdf.metadata, "svbrdf.metadata")
    extra = dict(check_extra(manifest_extra or {}))
    if photo is not None:
        photo = previews.linear_photo(photo)
    conversion = None
    if svbrdf.model != "ggx":
        svbrdf, report = to_ggx(svbrdf)
        conversion = {k: v for k, v in report.items() if k != "table"}
    full, svbrdf = svbrdf, reduced(svbrdf, max_side)
    images = _check_extra_images(extra_images or {})
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)

    written = {}
    add = lambda paths: written.update({p.name: p for p in paths})
    pngs = png.write_map_pngs(svbrdf, folder, bits=bits, normal_convention=normal_convention)
    add(pngs.values())
    exrs = exr.write_map_exrs(svbrdf, folder, normal_convention=normal_convention) if want_exr else {}
    add(exrs.values())
    gltf_entry = None
    if want_gltf:
        gltf_normal = pngs["normal"]
        if normal_convention != "opengl":
            gltf_normal = png.write_normal_png(svbrdf, folder / file_name("normal_opengl_png"), bits=bits)
            add([gltf_normal])
        textures = {
            "base_color": pngs["diffuse"].name,
            "metallic_roughness": png.write_metallic_roughness_png(svbrdf, folder, bits=bits).name,
            "normal": gltf_normal.name,
            "specular_color": pngs["specular"].name,
        }
        if svbrdf.is_anisotropic:
            textures["anisotropy"] = pngs["anisotropy"].name
        add([folder / textures["metallic_roughness"]])
        tileable = bool(svbrdf.metadata.get("tileable", False))
        gltf_paths = gltf.write_gltf(folder, svbrdf.shape, textures, tileable=tileable)
        add(gltf_paths.values())
        add([gltf.write_glb(folder / GLB_NAME, svbrdf.shape, _glb_textures(svbrdf), tileable=tileable)])
        gltf_entry = {"path": gltf_paths["gltf"].name, "textures": textures,
                      "specular_color_factor": gltf.SPECULAR_COLOR_FACTOR, "ior": gltf.GLTF_IOR}
    add(previews.write_previews(svbrdf, folder, photo=photo, camera=camera).values())
    extras = _write_extras(folder, {name: reduced_image(image, reduced_shape(image.shape[:2], max_side))
                                    for name, image in images.items()},
                           extra_results or {}, written, formats=formats, normal_convention=normal_convention,
                           want_exr=want_exr, max_side=max_side)
    if extras:
        extra["extras"] = extras

    if conversion is not None:
        extra["conversion"] = conversion
    extra["export"] = {
        "max_side": max_side, "size": {"width": svbrdf.shape[1], "height": svbrdf.shape[0]},
        "full_size": {"width": full.shape[1], "height": full.shape[0]},
        "glb": GLB_NAME if want_gltf else None, "zip": ZIP_NAME if zip else None,
        "full_resolution_zip": FULL_ZIP_NAME if full_resolution else None}
    extra["timings"] = dict(extra.get("timings", {}), export_s=round(time.perf_counter() - start, 4))
    files = list(written) + [MANIFEST_NAME]
    doc = build_manifest(svbrdf, maps=_map_entries(svbrdf, pngs, exrs, bits, normal_convention, written),
                         files=files, normal_convention=normal_convention, gltf=gltf_entry,
                         camera=camera, extra=extra)
    written[MANIFEST_NAME] = write_manifest(doc, folder / MANIFEST_NAME)
    if zip:
        written[ZIP_NAME] = write_zip(folder, zip_members(files))
    if full_resolution:
        members = _full_members(full, images, folder, files, bits=bits, want_exr=want_exr, want_gltf=want_gltf,
                                normal_convention=normal_convention)
        written[FULL_ZIP_NAME] = write_members(folder / FULL_ZIP_NAME, members)
    return written


def _glb_textures(svbrdf):
    """Role -> 8-bit PNG bytes of the glTF textures (OpenGL normals), for :func:`server.export.gltf.write_glb`."""
    images = png.map_images(svbrdf, normal_convention="opengl")
    textures = {"base_color": images["diffuse"], "metallic_roughness": encode_metallic_roughness(svbrdf.roughness),
                "normal": images["normal"], "specular_color": images["specular"]}
    if "anisotropy" in images:
        textures["anisotropy"] = images["anisotropy"]
    return {role: png.encode_png(image, bits=8) for role, image in textures.items()}


def _full_members(full, images, folder, names, *, bits, want_exr, want_gltf, normal_convention):
    """``(name, data)`` members of ``result_full.zip``, each encoded when the archive asks for it.

    The members are :func:`full_zip_members` of ``names`` (the folder's files), in that order: the
    images at full size, the folder's glTF and manifest as they are.
    """
    encode = lambda image: (lambda: png.encode_png(image, bits=bits))
    exr_data = lambda image: _exr_bytes(folder, lambda path: exr.write_exr(path, image))
    maps = png.map_images(full, normal_convention=normal_convention)
    data = {map_file_name(name, "png"): encode(image) for name, image in maps.items()}
    if want_gltf:
        if normal_convention != "opengl":
            data[file_name("normal_opengl_png")] = encode(png.map_images(full)["normal"])
        data[file_name("metallic_roughness_png")] = encode(encode_metallic_roughness(full.roughness))
        data.update({file_name(key): (folder / file_name(key)).read_bytes for key in ("gltf", "gltf_bin")})
    data.update({file_name("extra_image_png", extra=name): encode(np.clip(image, 0.0, 1.0))
                 for name, image in images.items()})
    if want_exr:
        data.update({map_file_name(name, "exr"): exr_data(image)
                     for name, image in exr.map_exr_images(full, normal_convention=normal_convention).items()})
        data.update({file_name("extra_image_exr", extra=name): exr_data(image) for name, image in images.items()})
    data[MANIFEST_NAME] = (folder / MANIFEST_NAME).read_bytes
    return [(name, data[name]) for name in full_zip_members(names)]


def _exr_bytes(folder, write):
    """A function returning the bytes ``write(path)`` puts in a file (a temporary one in ``folder``, removed)."""
    def data():
        path = folder / f".full-{os.getpid()}-{threading.get_ident()}.exr"
        try:
            write(path)
            return path.read_bytes()
        finally:
            path.unlink(missing_ok=True)
    return data


def _check_extra_images(images):
    """The extra images as finite float32 arrays, else ValueError."""
    checked = {}
    for name, image in images.items():
        _check_extra_name(name)
        image = np.asarray(image, np.float32)
        if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)) or not np.all(np.isfinite(image)):
            raise ValueError(f"extra image {name!r} must be a finite (H, W) or (H, W, 3) array")
        checked[name] = image
    return checked


def _write_extras(folder, images, results, written, *, formats, normal_convention, want_exr, max_side):
    """Write auxiliary images and sub-results; returns their manifest entries."""
    entries = {}
    for name, image in images.items():
        paths = [png.write_png(folder / file_name("extra_image_png", extra=name), np.clip(image, 0.0, 1.0), bits=16)]
        if want_exr:
            paths.append(exr.write_exr(folder / file_name("extra_image_exr", extra=name), image))
        written.update({p.name: p for p in paths})
        entries[name] = {"files": [p.name for p in paths], "min": float(image.min()), "max": float(image.max())}
    for name, result in results.items():
        _check_extra_name(name)
        sub = export_result(result, folder / name, formats=formats, zip=False, normal_convention=normal_convention,
                            max_side=max_side)
        written.update({f"{name}/{file}": path for file, path in sub.items()})
        entries[name] = {"folder": name, "files": [f"{name}/{file}" for file in sub]}
    return entries


def _check_extra_name(name):
    """ValueError unless ``name`` is an identifier whose files are no other row of :data:`RESULT_FILES`."""
    if not (isinstance(name, str) and name.isidentifier() and name not in _CORE_MAPS
            and describe(file_name("extra_image_png", extra=name)).role == "extra_image"):
        raise ValueError(f"extra names must be plain identifiers other than the map names and result files, "
                         f"got {name!r}")


def read_maps(folder, *, normal_convention=None):
    """Read a result folder back into an :class:`~server.material.SVBRDF`.

    Each map comes from its EXR when present (exact floats), else from its
    PNG (within half a code step; sRGB decoded for colour maps).

    Parameters
    ----------
    folder : str or Path
        A folder written by :func:`export_result` (or holding at least the
        diffuse, specular, roughness and normal PNG or EXR files).
    normal_convention : {"opengl", "directx"}, optional
        Convention of the normal files; default: the manifest's, else OpenGL.

    Returns
    -------
    SVBRDF
        With ``model`` from the manifest (``"ggx"`` without one) and
        ``metadata`` holding the manifest's provenance sections (capture,
        method, timings, quality, conversion, ...), ``albedo_scale`` and ``units``.

    Raises
    ------
    ValueError
        When map files are missing or unreadable; :class:`ManifestError` for a
        bad ``svbrdf.json``.
    """
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise ValueError(f"folder {folder} is not a directory")
    doc = read_manifest(folder / MANIFEST_NAME) if (folder / MANIFEST_NAME).is_file() else None
    if normal_convention is None:
        normal_convention = doc["conventions"]["normals"]["convention"] if doc else "opengl"
    check_convention(normal_convention)
    maps = exr.read_map_exrs(folder, normal_convention=normal_convention)
    need_png = not set(_CORE_MAPS) <= set(maps) or (
        (folder / map_file_name("anisotropy", "png")).is_file() and "anisotropy" not in maps)
    if need_png:
        maps = {**png.read_map_pngs(folder, normal_convention=normal_convention), **maps}
    metadata = {}
    if doc is not None:
        metadata = {k: v for k, v in doc.items() if k not in GENERATED_KEYS}
        metadata["albedo_scale"] = doc["conventions"]["albedo_scale"]
        metadata["units"] = doc["conventions"]["units"]
    return SVBRDF(**maps, model=doc["model"] if doc else "ggx", metadata=metadata)


def _parse_formats(formats):
    """-> (png bits, exr?, gltf?), validating ``formats``."""
    if isinstance(formats, str):
        raise ValueError(f"formats must be a sequence of names from {FORMATS}, got the string {formats!r}")
    formats = tuple(formats)
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ValueError(f"formats must be names from {FORMATS}, got unknown {unknown}")
    depths = [f for f in formats if f in ("png8", "png16")]
    if len(depths) != 1:
        raise ValueError(f"formats must contain exactly one of 'png8' and 'png16', got {list(formats)}")
    return (8 if depths[0] == "png8" else 16), "exr" in formats, "gltf" in formats


def _map_entries(svbrdf, pngs, exrs, bits, normal_convention, written):
    """The manifest's ``maps`` section."""
    png_encoding = {"diffuse": "srgb", "specular": "srgb", "roughness": "linear",
                    "normal": f"normal_{normal_convention}", "anisotropy": "khr_anisotropy"}
    exr_encoding = dict(png_encoding, diffuse="linear", specular="linear", anisotropy_rotation="radians")
    channels = {"roughness": "Y", "anisotropy_rotation": "Y"}
    entries = {}
    for name, path in pngs.items():
        files = [{"path": path.name, "format": "png", "encoding": png_encoding[name],
                  "channels": channels.get(name, "RGB"), "bits": bits}]
        if name == "normal" and file_name("normal_opengl_png") in written:
            files.append({"path": file_name("normal_opengl_png"), "format": "png", "encoding": "normal_opengl",
                          "channels": "RGB", "bits": bits})
        entries[name] = {"files": files, "clipped_fraction": _clipped(svbrdf, name)}
    for name, path in exrs.items():
        owner = "anisotropy" if name == "anisotropy_rotation" else name
        entries[owner]["files"].append({"path": path.name, "format": "exr", "encoding": exr_encoding[name],
                                        "channels": channels.get(name, "RGB"), "bits": 32})
    return entries


def _clipped(svbrdf, name):
    """Share of a map's values outside [0, 1] (clipped in the integer files; normals never are)."""
    if name == "normal":
        return 0.0
    values = getattr(svbrdf, name)
    return float(np.mean((values < 0) | (values > 1)))
