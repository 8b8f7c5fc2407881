"""The result files: which export format writes which file, its name, what it is, its media type and label.

:data:`RESULT_FILES` is the one table of the files :func:`server.export.export_result`
writes; the writers take their file names from it, the jobs API describes
a job's files with it (:func:`describe`) and :func:`result_files` predicts
the files of an export from its arguments. Rows in writing order:

===========================  ============================  ============  ============  ===============
key                          name                          role          written by    when
===========================  ============================  ============  ============  ===============
``diffuse_png``              ``diffuse.png``               map           png8, png16
``specular_png``             ``specular.png``              map           png8, png16
``roughness_png``            ``roughness.png``             map           png8, png16
``normal_png``               ``normal.png``                map           png8, png16
``anisotropy_png``           ``anisotropy.png``            map           png8, png16   anisotropic
``diffuse_exr``              ``diffuse.exr``               map           exr
``specular_exr``             ``specular.exr``              map           exr
``roughness_exr``            ``roughness.exr``             map           exr
``normal_exr``               ``normal.exr``                map           exr
``anisotropy_exr``           ``anisotropy.exr``            map           exr           anisotropic
``anisotropy_rotation_exr``  ``anisotropy_rotation.exr``   map           exr           anisotropic
``normal_opengl_png``        ``normal_opengl.png``         texture       gltf          directx
``metallic_roughness_png``   ``metallicRoughness.png``     texture       gltf
``gltf``                     ``material.gltf``             model         gltf
``gltf_bin``                 ``material.bin``              model         gltf
``glb``                      ``material.glb``              model         gltf
``preview_relight``          ``preview_relight.png``       preview       every export
``preview_maps``             ``preview_maps.png``          preview       every export
``extra_image_png``          ``{extra}.png``               extra_image   every export  extra_images
``extra_image_exr``          ``{extra}.exr``               extra_image   exr           extra_images
``extra_result``             ``{extra}/{file}``            extra_result  every export  extra_results
``manifest``                 ``svbrdf.json``               manifest      every export
``zip``                      ``result.zip``                archive       every export  zip
``zip_full``                 ``result_full.zip``           archive       every export  full_resolution
===========================  ============================  ============  ============  ===============

Roles (:data:`ROLES`): ``map`` holds one SVBRDF map (``map`` names it),
``texture`` a map re-encoded for the glTF, ``model`` the glTF files,
``preview`` a picture for people, ``manifest`` the description of the result
(:mod:`.manifest`), ``archive`` a zip of other files, ``extra_image`` a
method's per-pixel image (``{extra}`` is its name, e.g. ``confidence``) and
``extra_result`` a file of a method's sub-result folder (e.g.
``master_tile/diffuse.png``; ``{file}`` is a name of this table, and the
file joins ``result.zip`` as that file would).
``result.zip`` holds every file with ``in_zip``, ``result_full.zip`` (maps
at their full size) every file with ``in_full_zip``; ``download`` marks the
files offered as downloads, in table order.

Examples
--------
>>> file_name("glb"), map_file_name("anisotropy_rotation", "exr")
('material.glb', 'anisotropy_rotation.exr')
>>> info = describe("master_tile/normal.png")
>>> info.role, info.map, info.extra, info.label
('extra_result', 'normal', 'master_tile', 'Master tile: Normal map (PNG)')
>>> result_files(("png8",), anisotropic=False, zip=False)
['diffuse.png', 'specular.png', 'roughness.png', 'normal.png', 'preview_relight.png', 'preview_maps.png', \
'svbrdf.json']
"""

from __future__ import annotations

import dataclasses
import pathlib

ROLES = ("map", "texture", "model", "preview", "extra_image", "extra_result", "manifest", "archive")
"""What a result file is (see the module docstring)."""

CONDITIONS = (None, "anisotropic", "directx", "extra_images", "extra_results", "zip", "full_resolution")
"""When a row's file is written, beyond its format: always (None), for anisotropic maps, with
``normal_convention="directx"``, once per extra image or extra result, with ``zip``, with ``full_resolution``."""

PNG_FORMATS = ("png8", "png16")
"""The export formats that write the PNG rows (exactly one of them is in every export)."""


@dataclasses.dataclass(frozen=True)
class ResultFile:
    """One row of :data:`RESULT_FILES`, or one file of a result described by it (:func:`describe`).

    Attributes
    ----------
    key : str
        Stable identifier of the row.
    name : str
        File name relative to the result folder; in the rows of extra images
        and extra results ``{extra}`` stands for the extra's name and
        ``{file}`` for a file name of the sub-result.
    role : str
        One of :data:`ROLES`.
    formats : tuple of str
        The export formats any of which writes it (``()``: every export).
    when : str or None
        One of :data:`CONDITIONS`.
    media_type : str
        The HTTP ``Content-Type`` of the file.
    label : str
        What the file is, in words for the people downloading it.
    map : str or None
        For maps, the :class:`~server.material.SVBRDF` map it stores
        (``anisotropy_rotation`` for the rotation EXR); for glTF textures the
        map they re-encode.
    in_zip, in_full_zip : bool
        Member of ``result.zip`` / ``result_full.zip``.
    download : bool
        Offered as a download of its own.
    extra : str or None
        In a described file: the name of its extra image or extra result.
    """

    key: str
    name: str
    role: str
    formats: tuple = ()
    when: str | None = None
    media_type: str = "image/png"
    label: str = ""
    map: str | None = None
    in_zip: bool = True
    in_full_zip: bool = False
    download: bool = False
    extra: str | None = None

    @property
    def kind(self):
        """The file's extension without the dot: ``png``, ``exr``, ``gltf``, ``zip``, ..."""
        return pathlib.PurePosixPath(self.name).suffix[1:]


def _map(map_name, label, kind, *, when=None, stem=None):
    """The row of a map file (PNG at the export's depth, or float EXR)."""
    png = kind == "png"
    return ResultFile(
        key=f"{map_name}_{kind}", name=f"{stem or map_name}.{kind}", role="map",
        formats=PNG_FORMATS if png else ("exr",), when=when, media_type="image/png" if png else "image/x-exr",
        label=f"{label} ({'PNG' if png else 'EXR, float'})", map=map_name, in_full_zip=True)


_MAP_LABELS = {"diffuse": "Diffuse colour", "specular": "Specular colour", "roughness": "Roughness",
               "normal": "Normal map", "anisotropy": "Anisotropy"}

RESULT_FILES = (
    *(_map(name, label, "png", when="anisotropic" if name == "anisotropy" else None)
      for name, label in _MAP_LABELS.items()),
    *(_map(name, label, "exr", when="anisotropic" if name == "anisotropy" else None)
      for name, label in _MAP_LABELS.items()),
    _map("anisotropy_rotation", "Anisotropy rotation, radians", "exr", when="anisotropic"),
    ResultFile("normal_opengl_png", "normal_opengl.png", "texture", ("gltf",), "directx",
               label="Normal map, OpenGL, for the glTF (PNG)", map="normal", in_full_zip=True),
    ResultFile("metallic_roughness_png", "metallicRoughness.png", "texture", ("gltf",),
               label="glTF metallic-roughness texture (PNG)", map="roughness", in_full_zip=True),
    ResultFile("gltf", "material.gltf", "model", ("gltf",), media_type="model/gltf+json",
               label="glTF material (.gltf, with material.bin and the PNGs)", in_full_zip=True),
    ResultFile("gltf_bin", "material.bin", "model", ("gltf",), media_type="application/octet-stream",
               label="glTF geometry (.bin)", in_full_zip=True),
    ResultFile("glb", "material.glb", "model", ("gltf",), media_type="model/gltf-binary",
               label="3D material (.glb) for Blender and glTF viewers", in_zip=False, download=True),
    ResultFile("preview_relight", "preview_relight.png", "preview",
               label="Preview: the photo and the material under other lights"),
    ResultFile("preview_maps", "preview_maps.png", "preview", label="Preview: the maps side by side"),
    ResultFile("extra_image_png", "{extra}.png", "extra_image", when="extra_images",
               label="{Extra} (PNG)", in_full_zip=True),
    ResultFile("extra_image_exr", "{extra}.exr", "extra_image", ("exr",), "extra_images", media_type="image/x-exr",
               label="{Extra} (EXR, float)", in_full_zip=True),
    ResultFile("extra_result", "{extra}/{file}", "extra_result", when="extra_results", media_type="",
               label="{Extra}: {label}"),
    ResultFile("manifest", "svbrdf.json", "manifest", media_type="application/json",
               label="Manifest: what each file is (JSON)", in_full_zip=True),
    ResultFile("zip", "result.zip", "archive", when="zip", media_type="application/zip",
               label="All maps as PNG files (.zip)", in_zip=False, download=True),
    ResultFile("zip_full", "result_full.zip", "archive", when="full_resolution", media_type="application/zip",
               label="All maps at the photo's full resolution (.zip)", in_zip=False, download=True),
)
"""The result files, in writing order (see the module docstring)."""

_BY_KEY = {row.key: row for row in RESULT_FILES}
_BY_NAME = {row.name: row for row in RESULT_FILES if "{" not in row.name}


def result_file(key):
    """The row of :data:`RESULT_FILES` with this ``key``; ValueError for an unknown key."""
    try:
        return _BY_KEY[key]
    except KeyError:
        raise ValueError(f"key must be one of {sorted(_BY_KEY)}, got {key!r}") from None


def file_name(key, *, extra=None):
    """The file name of row ``key``; ``extra`` fills ``{extra}`` in the rows of extra images.

    Raises
    ------
    ValueError
        For an unknown key, or ``extra`` missing, given for a fixed name, or
        not a plain identifier.
    """
    row = result_file(key)
    if row.key == "extra_result":
        raise ValueError("extra result files are named '<extra>/<file>': join the extra's name and a file name")
    if ("{extra}" in row.name) != (extra is not None):
        raise ValueError(f"extra must be given exactly for the rows of extra images, got extra={extra!r} "
                         f"for {key!r}")
    if extra is not None and not (isinstance(extra, str) and extra.isidentifier()):
        raise ValueError(f"extra must be a plain identifier, got {extra!r}")
    return row.name.format(extra=extra) if extra is not None else row.name


def map_file_name(map_name, kind):
    """The file of SVBRDF map ``map_name`` in ``kind`` ``"png"`` or ``"exr"``, e.g. ``diffuse.png``."""
    row = _BY_KEY.get(f"{map_name}_{kind}")
    if row is None or row.role != "map":
        maps = sorted({r.map for r in RESULT_FILES if r.role == "map" and r.kind == kind})
        raise ValueError(f"map_name must be one of {maps} for kind {kind!r}, got {map_name!r}")
    return row.name


def map_names(kind="png"):
    """The SVBRDF maps that have a file of ``kind`` (``"png"`` or ``"exr"``), in table order."""
    return tuple(row.map for row in RESULT_FILES if row.role == "map" and row.kind == kind)


def downloads():
    """The rows offered as downloads, in the order offered (the first is the one-tap download)."""
    return tuple(row for row in RESULT_FILES if row.download)


def describe(name):
    """The row of a result file, with its concrete ``name`` (and ``label``, ``extra``), or None.

    Parameters
    ----------
    name : str
        A path relative to the result folder, as :func:`server.export.export_result`
        returns and the manifest lists them (``diffuse.png``,
        ``confidence.exr``, ``master_tile/normal.png``, ...).

    Returns
    -------
    ResultFile or None
        None for a name the table has no row for.
    """
    if not isinstance(name, str):
        return None
    if name in _BY_NAME:
        return _BY_NAME[name]
    path = pathlib.PurePosixPath(name)
    if len(path.parts) == 2 and path.parts[0].isidentifier() and "\\" not in name:
        inner = describe(path.parts[1])
        if inner is None or inner.role in ("archive", "extra_result"):
            return None
        row = _BY_KEY["extra_result"]
        return dataclasses.replace(row, name=name, media_type=inner.media_type, map=inner.map,
                                   in_zip=inner.in_zip, extra=path.parts[0],
                                   label=row.label.format(Extra=_words(path.parts[0]), label=inner.label))
    if len(path.parts) == 1 and path.stem.isidentifier() and path.stem not in _MAP_LABELS:
        row = _BY_KEY.get(f"extra_image_{path.suffix[1:]}")
        if row is not None:
            return dataclasses.replace(row, name=name, extra=path.stem,
                                       label=row.label.format(Extra=_words(path.stem)))
    return None


def _words(identifier):
    """``master_tile`` -> ``Master tile``."""
    text = identifier.replace("_", " ")
    return text[:1].upper() + text[1:]


def result_files(formats=("png16", "gltf"), *, anisotropic, normal_convention="opengl", zip=True,
                 full_resolution=False, extra_images=(), extra_results=None):
    """The names of the files :func:`server.export.export_result` writes, in writing order.

    Parameters
    ----------
    formats : sequence of str
        The export's ``formats`` (``server.export.FORMATS``).
    anisotropic : bool
        Whether the maps are anisotropic.
    normal_convention : {"opengl", "directx"}
    zip, full_resolution : bool
        The export's options of those names.
    extra_images : sequence of str
        Names of the extra images.
    extra_results : dict, optional
        Name of each extra result -> whether its maps are anisotropic.

    Returns
    -------
    list of str
        Paths relative to the result folder, as the export returns them.
    """
    formats, extra_results = set(formats), dict(extra_results or {})
    met = {None: True, "anisotropic": anisotropic, "directx": normal_convention == "directx",
           "zip": zip, "full_resolution": full_resolution}
    names, pending_images = [], []
    for row in RESULT_FILES:
        if row.formats and not formats & set(row.formats):
            continue
        if row.when == "extra_images":
            pending_images.append(row)
            continue
        if pending_images:  # the images of one extra are written together, then the next extra's
            names += [image.name.format(extra=extra) for extra in extra_images for image in pending_images]
            pending_images = []
        if row.when == "extra_results":
            for extra, sub_anisotropic in extra_results.items():
                names += [f"{extra}/{name}" for name in result_files(
                    formats, anisotropic=sub_anisotropic, normal_convention=normal_convention, zip=False)]
        elif met[row.when]:
            names.append(row.name)
    return names


def in_table_order(names):
    """``names`` (a result's files) sorted as :data:`RESULT_FILES` lists their rows, then by name.

    Names the table does not know come last, by name.
    """
    index = {row.key: i for i, row in enumerate(RESULT_FILES)}
    def key(name):
        row = describe(name)
        return (index[row.key] if row is not None else len(index), name)
    return sorted(names, key=key)


def zip_members(names):
    """The names among ``names`` (a result's files) that ``result.zip`` holds, in order."""
    return [name for name in names if (row := describe(name)) is not None and row.in_zip]


def full_zip_members(names):
    """The names among ``names`` (a result's files) that ``result_full.zip`` holds at full size, in order."""
    return [name for name in names if (row := describe(name)) is not None and row.in_full_zip]
