__all__ = [
    "DEFAULT_MAX_SIDE",
    "FORMATS",
    "FULL_ZIP_NAME",
    "GLB_NAME",
    "MANIFEST_NAME",
    "NORMAL_CONVENTIONS",
    "ManifestError",
    "archive",
    "export_result",
    "exr",
    "gltf",
    "manifest",
    "png",
    "previews",
    "read_manifest",
    "read_maps",
    "ZIP_NAME",
]

from . import archive, exr, gltf, manifest, png, previews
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
