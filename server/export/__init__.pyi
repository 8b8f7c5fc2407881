__all__ = [
    "DEFAULT_MAX_SIDE",
    "FORMATS",
    "FULL_ZIP_NAME",
    "GLB_NAME",
    "MANIFEST_NAME",
    "NORMAL_CONVENTIONS",
    "RESULT_FILES",
    "ROLES",
    "ManifestError",
    "ResultFile",
    "archive",
    "describe",
    "downloads",
    "export_result",
    "exr",
    "file_name",
    "full_zip_members",
    "in_table_order",
    "gltf",
    "manifest",
    "map_file_name",
    "map_names",
    "png",
    "previews",
    "read_manifest",
    "read_maps",
    "result_file",
    "result_files",
    "ZIP_NAME",
    "zip_members",
]

from . import archive, exr, gltf, manifest, png, previews
from ._files import (RESULT_FILES, ROLES, ResultFile, describe, downloads, file_name, full_zip_members,
                     in_table_order, map_file_name, map_names, result_file, result_files, zip_members)
from ._layout import NORMAL_CONVENTIONS
from ._size import DEFAULT_MAX_SIDE
from .archive import FULL_ZIP_NAME, ZIP_NAME
from .manifest import ManifestError, read_manifest

FORMATS: tuple[str, ...]
GLB_NAME: str
MANIFEST_NAME: str

def export_result(svbrdf, folder, *, photo=..., camera=..., manifest_extra=...,
                  formats=..., zip=..., normal_convention=..., extra_images=..., extra_results=...,
                  max_side=..., full_resolution=...) -> dict: ...
def read_maps(folder, *, normal_convention=...): ...
