__all__ = [
    "FORMATS",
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
]

from . import archive, exr, gltf, manifest, png, previews
from ._layout import NORMAL_CONVENTIONS
from .manifest import ManifestError, read_manifest

FORMATS: tuple[str, ...]
MANIFEST_NAME: str

def export_result(svbrdf, folder, *, photo=..., camera=..., manifest_extra=...,
                  formats=..., zip=..., normal_convention=...) -> dict: ...
def read_maps(folder, *, normal_convention=...): ...
