"""The table of result files (server.export.RESULT_FILES) is complete: the export writes exactly what it says."""

import ast
import itertools
import json
import pathlib
import re
import zipfile

import pytest

from server.export import (FORMATS, RESULT_FILES, ROLES, describe, downloads, export_result, file_name,
                           full_zip_members, in_table_order, map_file_name, map_names, result_file, result_files,
                           zip_members)
from server.export._files import CONDITIONS

from .conftest import random_svbrdf

ROOT = pathlib.Path(__file__).resolve().parents[2]

FORMAT_SETS = [(depth, *extra) for depth in ("png8", "png16")
               for extra in ([], ["exr"], ["gltf"], ["exr", "gltf"])]
"""Every accepted ``formats``: one PNG depth, with or without EXR and glTF."""

OPTION_CASES = {
    "isotropic": dict(anisotropic=False),
    "anisotropic-directx-full": dict(anisotropic=True, normal_convention="directx", full_resolution=True,
                                     extra_images=("confidence",)),
    "no-zip-extras": dict(anisotropic=False, zip=False, extra_images=("confidence", "overlay"),
                          extra_results={"tile": True}),
    "everything": dict(anisotropic=True, full_resolution=True, extra_images=("confidence",),
                       extra_results={"master_tile": False, "expanded": True}),
}

SHAPE = (8, 12)


def _export(tmp_path, formats, case, rng):
    """Run export_result for ``case`` of OPTION_CASES; returns (written, the result_files prediction)."""
    options = dict(OPTION_CASES[case])
    anisotropic = options.pop("anisotropic")
    images = {name: rng.uniform(0, 1, SHAPE) for name in options.get("extra_images", ())}
    results = {name: random_svbrdf(rng, anisotropic=aniso, shape=(4, 6))
               for name, aniso in options.get("extra_results", {}).items()}
    kwargs = {k: v for k, v in options.items() if k not in ("extra_images", "extra_results")}
    written = export_result(random_svbrdf(rng, anisotropic=anisotropic, shape=SHAPE), tmp_path, formats=formats,
                            extra_images=images, extra_results=results, **kwargs)
    predicted = result_files(formats, anisotropic=anisotropic, **options)
    return written, predicted


@pytest.mark.parametrize("case", OPTION_CASES)
@pytest.mark.parametrize("formats", FORMAT_SETS, ids="+".join)
def test_the_export_writes_exactly_the_files_of_the_table(tmp_path, rng, formats, case):
    written, predicted = _export(tmp_path, formats, case, rng)
    assert list(written) == predicted
    on_disk = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file())
    assert on_disk == sorted(predicted)
    for name in predicted:
        info = describe(name)
        assert info is not None and info.name == name and info.role in ROLES
        assert info.label and "{" not in info.label and info.media_type
        assert (info.media_type == "image/png") == name.endswith(".png")
    manifest = json.loads((tmp_path / file_name("manifest")).read_text())
    assert manifest["files"] == [name for name in predicted if describe(name).role != "archive"]
    if file_name("zip") in written:
        assert zipfile.ZipFile(written[file_name("zip")]).namelist() == zip_members(manifest["files"])
    if file_name("zip_full") in written:
        members = zipfile.ZipFile(written[file_name("zip_full")]).namelist()
        assert members == full_zip_members(predicted) and members


def test_every_row_is_written_by_some_export():
    keys = set()
    for formats, convention, flag in itertools.product(FORMAT_SETS, ("opengl", "directx"), (False, True)):
        names = result_files(formats, anisotropic=flag, normal_convention=convention, zip=flag,
                             full_resolution=flag, extra_images=("confidence",), extra_results={"tile": flag})
        assert len(names) == len(set(names))
        keys |= {describe(name).key for name in names}
    assert keys == {row.key for row in RESULT_FILES}


def test_the_rows_are_consistent():
    assert len({row.key for row in RESULT_FILES}) == len(RESULT_FILES)
    assert len({row.name for row in RESULT_FILES}) == len(RESULT_FILES)
    for row in RESULT_FILES:
        assert row.role in ROLES and row.when in CONDITIONS and set(row.formats) <= set(FORMATS)
        assert row.label and result_file(row.key) is row
        if "{" not in row.name:
            assert describe(row.name) is row and file_name(row.key) == row.name
        assert (row.map is not None) == (row.role in ("map", "texture"))
    assert [row.name for row in downloads()] == ["material.glb", "result.zip", "result_full.zip"]
    assert map_names("png") == ("diffuse", "specular", "roughness", "normal", "anisotropy")
    assert map_names("exr") == map_names("png") + ("anisotropy_rotation",)


def test_names_and_descriptions():
    assert map_file_name("normal", "exr") == "normal.exr"
    assert file_name("extra_image_png", extra="confidence") == "confidence.png"
    confidence = describe("confidence.exr")
    assert (confidence.role, confidence.extra, confidence.media_type) == ("extra_image", "confidence", "image/x-exr")
    tile = describe("master_tile/material.glb")
    assert (tile.role, tile.extra, tile.in_zip, tile.download) == ("extra_result", "master_tile", False, False)
    assert describe("master_tile/svbrdf.json").media_type == "application/json"
    names = ["svbrdf.json", "tile/diffuse.png", "normal.png", "confidence.png", "x.txt", "diffuse.png", "material.glb"]
    assert in_table_order(names) == ["diffuse.png", "normal.png", "material.glb", "confidence.png", "tile/diffuse.png",
                                     "svbrdf.json", "x.txt"]
    for name in ("result.txt", "a/b/c.png", "../diffuse.png", "tile/result.zip", "x/y/z", "", None, "bad name.png"):
        assert describe(name) is None
    with pytest.raises(ValueError, match="key must be one of"):
        file_name("diffuse")
    with pytest.raises(ValueError, match="extra must be given"):
        file_name("extra_image_png")
    with pytest.raises(ValueError, match="extra must be given"):
        file_name("glb", extra="x")
    with pytest.raises(ValueError, match="plain identifier"):
        file_name("extra_image_png", extra="../x")
    with pytest.raises(ValueError, match="map_name must be one of"):
        map_file_name("anisotropy_rotation", "png")


# --- no second copy of the names --------------------------------------------------------------------

FIXED_NAMES = {row.name for row in RESULT_FILES if "{" not in row.name}
TABLE = ROOT / "server" / "export" / "_files.py"
PYTHON_SOURCES = [p for folder in ("server/export", "server/jobs", "server/web", "tools")
                  for p in sorted((ROOT / folder).rglob("*.py")) if p != TABLE]


def _string_literals(path):
    """The string constants of a module that are not docstrings."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                  and node.body and isinstance(node.body[0], ast.Expr)
                  and isinstance(node.body[0].value, ast.Constant)}
    return [node.value for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings]


@pytest.mark.parametrize("path", PYTHON_SOURCES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_python_code_takes_result_file_names_from_the_table(path):
    assert sorted(FIXED_NAMES & set(_string_literals(path))) == []


@pytest.mark.parametrize("path", sorted((ROOT / "client_web").glob("*.js")), ids=lambda p: p.name)
def test_the_viewer_takes_result_file_names_from_the_api(path):
    literals = set(re.findall(r"""["'`]([^"'`\n]*)["'`]""", path.read_text(encoding="utf-8")))
    suffixes = tuple({pathlib.PurePosixPath(name).suffix for name in FIXED_NAMES} - {".png"})
    assert sorted(FIXED_NAMES & literals) == []
    assert sorted(text for text in literals if text.endswith(suffixes)) == []
