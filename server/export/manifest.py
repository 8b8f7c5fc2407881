"""``svbrdf.json``: the result manifest, and its validation.

The manifest says what the files are and how to read them, so a result
folder explains itself. Top-level keys (all written by :func:`build_manifest`):

- ``format`` = ``"svbrdf-result"``, ``format_version`` = 1, ``software``
  (``name``, ``version``), ``created`` (UTC, ISO 8601).
- ``model``: the BRDF model of the maps (``"ggx"`` for every export),
  ``size`` (``width``, ``height``), ``anisotropic``.
- ``conventions``: colour, normals (space, convention, encoding), roughness,
  anisotropy, ``units`` (camera heights by default; a method whose lengths
  are metres, the rig, says so) and ``albedo_scale`` (``calibrated`` and a
  ``note``; uncalibrated by default: the flash power is unknown, so albedos
  are relative; the capture stage normalises by EXIF exposure time x ISO
  where present and says so in ``capture``). Each is one statement: a
  method replaces the default, nothing else in the manifest restates it.
- ``maps``: map name -> ``{"files": [{"path", "format", "encoding",
  "channels", "bits"}], "clipped_fraction"}``; ``clipped_fraction`` is the
  share of values outside [0, 1] that the integer files had to clip.
- ``gltf`` (when written): its path, texture role -> file, and the
  specular mapping (``specular_color_factor``, ``ior``; see :mod:`.gltf`).
- ``files``: every file of the result, relative paths.
- Provenance sections, free-form JSON objects: ``capture`` (EXIF, camera
  geometry), ``method`` (name and settings), ``timings`` (stage -> seconds),
  ``quality`` (figure -> number), plus any extra keys a method adds.

:func:`validate_manifest` checks this structure (a small schema: required
keys, types, allowed values, relative paths) and raises
:class:`ManifestError`, a ValueError naming the offending JSON path.

Examples
--------
>>> validate_manifest({"format": "svbrdf-result"})
Traceback (most recent call last):
...
server.export.manifest.ManifestError: manifest.format_version: required key is missing
"""

from __future__ import annotations

import datetime
import json
import math
import numbers
import pathlib

import numpy as np

import server

from ._layout import NORMAL_CONVENTIONS

FORMAT = "svbrdf-result"
FORMAT_VERSION = 1

GENERATED_KEYS = ("format", "format_version", "software", "created", "model", "size", "anisotropic",
                  "conventions", "maps", "gltf", "files")
"""Keys only :func:`build_manifest` sets; metadata and extras may not override them."""

DEFAULT_ALBEDO_SCALE = {
    "calibrated": False,
    "note": ("uncalibrated: flash power and exposure are unknown, so albedos are relative, not absolute; "
             "any exposure normalisation (EXIF exposure time x ISO) is stated by the capture section"),
}

DEFAULT_UNITS = ("world frame: sample plane z = 0, x along image columns, y up the image, z toward the camera; "
                 "lengths in camera heights (d = 1)")
"""``conventions.units`` of the photo methods (the flash geometry of docs/conventions.md)."""

FILE_ENCODINGS = ("srgb", "linear", "normal_opengl", "normal_directx", "khr_anisotropy", "radians")
"""Allowed ``encoding`` of a file entry."""


class ManifestError(ValueError):
    """A manifest that does not follow the format; the message starts with the JSON path."""


def build_manifest(svbrdf, *, maps, files, normal_convention="opengl", gltf=None, camera=None, extra=None):
    """Assemble the manifest dict of an exported result.

    Parameters
    ----------
    svbrdf : SVBRDF
        The exported maps; its ``metadata`` (capture, method, timings,
        quality, albedo_scale, ...) is merged in.
    maps : dict
        Map name -> ``{"files": [...], "clipped_fraction": float}``.
    files : list of str
        Every file of the result, relative to the result folder.
    gltf : dict, optional
        ``{"path", "textures": {role: path}, "specular_color_factor", "ior"}``
        of the glTF, when one was written.
    normal_convention : {"opengl", "directx"}
        The convention of ``normal.png`` / ``normal.exr``.
    camera : Camera, optional
        Capture geometry, recorded under ``capture.camera``.
    extra : dict, optional
        More manifest content, merged last (nested dicts merge key by key).
        An ``albedo_scale`` key, in ``extra`` or in the metadata, replaces
        ``conventions.albedo_scale`` (it needs a boolean ``calibrated``); a
        ``units`` key (a string) replaces ``conventions.units``.

    Returns
    -------
    dict
        A manifest that passes :func:`validate_manifest`.
    """
    metadata = check_extra(to_jsonable(dict(svbrdf.metadata)), "svbrdf.metadata")
    extra = check_extra(to_jsonable(dict(extra or {})), "manifest_extra")
    rows, cols = svbrdf.shape
    albedo_scale = extra.pop("albedo_scale", metadata.pop("albedo_scale", DEFAULT_ALBEDO_SCALE))
    units = extra.pop("units", metadata.pop("units", DEFAULT_UNITS))
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "software": {"name": "svbrdf-capture", "version": server.__version__},
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "model": svbrdf.model,
        "size": {"width": cols, "height": rows},
        "anisotropic": svbrdf.is_anisotropic,
        "conventions": _conventions(normal_convention, albedo_scale, units),
        "maps": maps,
        "files": list(files),
        **({"gltf": gltf} if gltf is not None else {}),
        "capture": {},
        "method": {},
        "timings": {},
        "quality": {},
    }
    if camera is not None:
        manifest["capture"]["camera"] = {
            "width": camera.width, "height": camera.height, "focal_px": float(camera.focal_px),
            "distance": float(camera.distance), "position": [float(v) for v in camera.position],
            "looks": "straight down -z at the sample plane z = 0",
        }
    manifest = _merge(_merge(manifest, metadata), extra)
    validate_manifest(manifest)
    return manifest


def check_extra(content, name="manifest_extra"):
    """Return ``content`` if it is a dict that sets none of :data:`GENERATED_KEYS`, else raise ValueError."""
    if not isinstance(content, dict):
        raise ValueError(f"{name} must be a dict, got {type(content).__name__}")
    clash = sorted(set(content) & set(GENERATED_KEYS))
    if clash:
        raise ValueError(f"{name} may not set the generated manifest keys {clash}")
    return content


def write_manifest(manifest, path):
    """Validate ``manifest`` and write it as UTF-8 JSON to ``path``; return the Path."""
    validate_manifest(manifest)
    path = pathlib.Path(path)
    path.write_text(json.dumps(manifest, indent=2, allow_nan=False, ensure_ascii=False) + "\n",
                    encoding="utf-8")
    return path


def read_manifest(path):
    """Read and validate ``svbrdf.json``.

    Raises
    ------
    ManifestError
        If the file is not JSON or does not follow the format.
    """
    path = pathlib.Path(path)
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ManifestError(f"manifest: {path} is not valid JSON ({err})") from None
    validate_manifest(manifest)
    return manifest


def validate_manifest(manifest):
    """Check the structure of a manifest dict.

    Raises
    ------
    ManifestError
        At the first violation, e.g. ``manifest.maps.normal.files[0].path:
        must be a relative path inside the result``.
    """
    _check(manifest, _SCHEMA, "manifest")
    for name, entry in manifest["maps"].items():
        if name not in _MAP_NAMES:
            raise ManifestError(f"manifest.maps.{name}: unknown map (expected one of {_MAP_NAMES})")
    has_anisotropy = "anisotropy" in manifest["maps"]
    if has_anisotropy != manifest["anisotropic"]:
        raise ManifestError(f"manifest.anisotropic: is {manifest['anisotropic']} but the anisotropy map "
                            f"is {'present' if has_anisotropy else 'absent'}")
    for name in ("diffuse", "specular", "roughness", "normal"):
        if name not in manifest["maps"]:
            raise ManifestError(f"manifest.maps.{name}: required map is missing")


def to_jsonable(value):
    """Convert metadata to plain JSON types.

    numpy scalars and arrays become numbers and lists, fractions (EXIF
    rationals) floats, tuples lists, bytes text (undecodable bytes as
    ``\\ufffd``), non-finite floats None, other objects their ``str``.
    """
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [to_jsonable(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, (str, bool)) or value is None:
        return value
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).decode("utf-8", errors="replace").rstrip("\0")
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        number = float(value)
        return number if math.isfinite(number) else None
    return str(value)


def _conventions(normal_convention, albedo_scale, units):
    if normal_convention not in NORMAL_CONVENTIONS:
        raise ValueError(f"normal_convention must be one of {NORMAL_CONVENTIONS}, got {normal_convention!r}")
    return {
        "colour": ("linear RGB inside; integer images of diffuse and specular are sRGB-encoded "
                   "(IEC 61966-2-1), every other integer image and every EXR is linear"),
        "brdf": ("f_r = diffuse / pi + GGX specular (height-correlated Smith, Schlick Fresnel with "
                 "F0 = specular); radiance = f_r * max(0, n.wi) * I / r^2"),
        "normals": {
            "space": "tangent",
            "convention": normal_convention,
            "axes": f"+X right, +Y {'up' if normal_convention == 'opengl' else 'down'} the image, +Z out",
            "encoding": "0.5 * (n + 1)",
        },
        "roughness": "perceptual roughness r; GGX alpha = r^2",
        "anisotropy": ("KHR_materials_anisotropy: alpha_t = alpha + (1 - alpha) * s^2 along the tangent, "
                       "alpha_b = alpha; tangent angle counter-clockwise from +X toward +Y (up the image)"),
        "image_origin": "row 0 = top of the sample (world +y) = glTF v 0",
        "units": units,
        "albedo_scale": albedo_scale,
    }


def _merge(base, update):
    """Recursive dict merge, ``update`` winning on leaves."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


# --- the schema: a tiny subset of JSON Schema as nested tuples ------------------

def _obj(required=None, optional=None, values=None):
    return ("object", required or {}, optional or {}, values)


_STR, _NUM, _BOOL, _ANY_OBJ = ("string",), ("number",), ("boolean",), _obj()
_MAP_NAMES = ("diffuse", "specular", "roughness", "normal", "anisotropy")
_FILE = _obj(required={"path": ("path",), "format": ("enum", ("png", "exr")),
                       "encoding": ("enum", FILE_ENCODINGS)},
             optional={"channels": _STR, "bits": ("enum", (8, 16, 32))})
_SCHEMA = _obj(
    required={
        "format": ("enum", (FORMAT,)),
        "format_version": ("enum", (FORMAT_VERSION,)),
        "software": _obj(required={"name": _STR, "version": _STR}),
        "created": _STR,
        "model": _STR,
        "size": _obj(required={"width": ("positive",), "height": ("positive",)}),
        "anisotropic": _BOOL,
        "conventions": _obj(required={
            "colour": _STR,
            "normals": _obj(required={"convention": ("enum", NORMAL_CONVENTIONS), "encoding": _STR}),
            "albedo_scale": _obj(required={"calibrated": _BOOL}),
            "units": _STR,
        }),
        "maps": _obj(values=_obj(required={"files": ("list", _FILE)}, optional={"clipped_fraction": _NUM})),
        "files": ("list", ("path",)),
    },
    optional={
        "gltf": _obj(required={"path": ("path",), "textures": _obj(values=("path",)),
                               "specular_color_factor": _NUM, "ior": _NUM}),
        "capture": _ANY_OBJ, "method": _ANY_OBJ, "timings": _obj(values=_NUM), "quality": _ANY_OBJ,
    },
)


def _check(value, spec, where):
    kind = spec[0]
    if kind == "object":
        if not isinstance(value, dict):
            raise ManifestError(f"{where}: must be an object, got {type(value).__name__}")
        _, required, optional, values = spec
        for key, sub in required.items():
            if key not in value:
                raise ManifestError(f"{where}.{key}: required key is missing")
            _check(value[key], sub, f"{where}.{key}")
        for key, sub in optional.items():
            if key in value:
                _check(value[key], sub, f"{where}.{key}")
        if values is not None:
            for key, item in value.items():
                _check(item, values, f"{where}.{key}")
    elif kind == "list":
        if not isinstance(value, list):
            raise ManifestError(f"{where}: must be a list, got {type(value).__name__}")
        for i, item in enumerate(value):
            _check(item, spec[1], f"{where}[{i}]")
    elif kind == "enum":
        if value not in spec[1] or isinstance(value, bool) != any(isinstance(v, bool) for v in spec[1]):
            raise ManifestError(f"{where}: must be one of {list(spec[1])}, got {value!r}")
    elif kind == "path":
        parts = pathlib.PurePosixPath(value).parts if isinstance(value, str) else ()
        if not parts or value.startswith("/") or ".." in parts or "\\" in value:
            raise ManifestError(f"{where}: must be a relative path inside the result, got {value!r}")
    elif kind == "positive":
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ManifestError(f"{where}: must be a positive integer, got {value!r}")
    else:
        types = {"string": str, "number": (int, float), "boolean": bool}[kind]
        if not isinstance(value, types) or (kind != "boolean" and isinstance(value, bool)):
            raise ManifestError(f"{where}: must be a {kind}, got {type(value).__name__}")
