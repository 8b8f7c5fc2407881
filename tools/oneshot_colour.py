"""Colour check of the one-shot method on the real single-flash photos, as a markdown table.

``OUT_ROOT`` holds one result folder per photo of ``tests/data/real/flash_single``
(``OUT_ROOT/<stem>``), made by ``svbrdf oneshot PHOTO --linear --focal35 43.46
-o OUT_ROOT/<stem>`` (the photos are linear; 43.46 mm is their 45-degree field
of view); ``--run`` makes them first. The table has, per photo, from the
manifest ``svbrdf.json``: the fit's wall time (``method.timings.fit_s``, else
the top-level ``timings.fit_s`` where :func:`server.reconstruct.reconstruct`
puts it), the final data loss (``method.levels[-1].data_end``), the chosen
tile size (``method.tile_choice``) and specular kind
(``method.specular_choice``), and the method's own colour difference
(``method.colour_check.delta_e2000``); "-" where the manifest has no such
entry. Beside it, the same difference computed here from the files
(:func:`tile_colour_delta_e`): CIEDE2000 between the mean linear RGB of the
photo's tiles at the working resolution and the mean of the result tile
re-rendered under the fitted flash at each tile's place, both sRGB-encoded
(:func:`server.capture.linear_to_srgb`) before :func:`skimage.color.rgb2lab`.
ΔE2000 of about 1 is a just noticeable difference; above 5 a colour looks
different side by side.

Usage (from the repository root)::

    python tools/oneshot_colour.py OUT_ROOT [--run] [--quick] [--sheet SHEET.jpg] [--photos DIR]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from server.metrics import delta_e2000

REPO = Path(__file__).resolve().parents[1]
"""The repository root."""
PHOTOS = REPO / "tests" / "data" / "real" / "flash_single"
"""The real single-flash photos (linear 256 x 256 PNGs)."""
FOCAL_35MM = 43.46
"""35 mm-equivalent focal length of the photos: a 45-degree field of view."""


def photos(folder=PHOTOS):
    """The ``*.png`` photos of ``folder``, sorted by name."""
    return sorted(Path(folder).glob("*.png"))


def oneshot_command(photo, folder, *, quick=False):
    """The ``svbrdf oneshot`` command line (as a list) for one photo, with this interpreter."""
    command = [sys.executable, "-m", "server.cli", "oneshot", str(photo), "--linear", "--focal35", str(FOCAL_35MM),
               "-o", str(folder), "--no-progress"]
    return command + (["--quick"] if quick else [])


def run_oneshot(photo, folder, *, quick=False):
    """Run ``svbrdf oneshot`` on one photo into ``folder``; returns (exit status, wall seconds, stderr's last line)."""
    started = time.perf_counter()
    done = subprocess.run(oneshot_command(photo, folder, quick=quick), cwd=REPO, capture_output=True, text=True)
    lines = done.stderr.strip().splitlines()
    return done.returncode, time.perf_counter() - started, lines[-1] if lines else ""


def _get(value, *keys):
    for key in keys:
        if isinstance(value, dict):
            value = value.get(key)
        elif isinstance(value, list) and isinstance(key, int) and -len(value) <= key < len(value):
            value = value[key]
        else:
            return None
    return value


def _choice(value, *keys):
    """A choice entry as short text: a plain value as it is, a dict by its first of ``keys``, else compact JSON."""
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    if isinstance(value, dict):
        for key in keys:
            if value.get(key) is not None:
                return value[key]
    return json.dumps(value, separators=(",", ":"))


def manifest_figures(manifest):
    """The table's figures from one result manifest (a dict); each is None where the manifest lacks it.

    Returns
    -------
    dict
        ``fit_s``, ``data_end``, ``tile`` (the chosen tile side, px at the
        working size), ``specular`` (the specular choice) and ``delta_e2000``
        (the method's own colour check).
    """
    method = manifest.get("method", {})
    fit_s = _get(method, "timings", "fit_s")
    return {"fit_s": fit_s if fit_s is not None else _get(manifest, "timings", "fit_s"),
            "data_end": _get(method, "levels", -1, "data_end"),
            "tile": _choice(method.get("tile_choice"), "tile", "tile_px", "size"),
            "specular": _choice(method.get("specular_choice"), "choice", "specular", "kind", "mode", "name"),
            "delta_e2000": _get(method, "colour_check", "delta_e2000")}


def tile_colour_delta_e(photo_path, folder, manifest=None):
    """ΔE2000 of the mean colour of the photo's tiles and of the result tile re-rendered there (module docstring).

    Parameters
    ----------
    photo_path : path
        The linear flash photo the result was made from.
    folder : path
        Its one-shot result folder (``svbrdf.json`` and the tile's maps).
    manifest : dict, optional
        The folder's manifest, if already read.

    Returns
    -------
    float or None
        None where the manifest lacks what the re-rendering needs (the tiles'
        places, their size, the working size, the fitted flash, the camera) or
        the maps are not one tile of that size.
    """
    from server.capture import load_photo
    from server.export import read_maps
    from server.material import Camera, PointLight, render

    folder = Path(folder)
    if manifest is None:
        manifest = json.loads((folder / "svbrdf.json").read_text())
    method, camera = manifest.get("method", {}), _get(manifest, "capture", "camera")
    tiles, size, working = method.get("tiles"), method.get("tile_size"), method.get("working_size")
    offset, intensity = _get(method, "highlight", "world_offset"), method.get("light_intensity")
    if None in (tiles, size, working, offset, intensity, camera) or not tiles:
        return None
    tile = read_maps(folder)
    if tile.shape != (int(size), int(size)):
        return None
    photo = load_photo(photo_path, colorspace="linear").linear
    rows, cols = (int(v) for v in working)
    if photo.shape[:2] != (rows, cols):
        import cv2

        photo = cv2.resize(np.asarray(photo, np.float32), (cols, rows), interpolation=cv2.INTER_AREA)
    working_camera = Camera(cols, rows, float(camera["focal_px"]) * cols / int(camera["width"]),
                            float(camera["distance"]))
    points = working_camera.surface_points()
    eye = np.array([offset[0], offset[1], working_camera.distance], np.float32)
    light = PointLight(tuple(float(v) for v in eye), float(intensity))
    photo_sum, render_sum = np.zeros(3), np.zeros(3)
    for place in tiles:
        row, col, side = int(place["row"]), int(place["col"]), int(size)
        window = slice(row, row + side), slice(col, col + side)
        photo_sum += np.asarray(photo[window], np.float64).reshape(-1, 3).mean(axis=0)
        render_sum += render(tile, points[window], eye, light, dtype=np.float64).reshape(-1, 3).mean(axis=0)
    return delta_e2000(photo_sum / len(tiles), render_sum / len(tiles))


def _cell(value, digits=3):
    """``digits`` significant digits (whole numbers from 1000 up), other values as text, "-" for missing ones."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.0f}" if abs(value) >= 10 ** digits else f"{value:.{digits}g}"
    return str(value)


def colour_table(out_root, photo_paths):
    """The markdown table (a str) of the result folders ``out_root/<stem>`` of ``photo_paths``."""
    lines = ["| photo | wall s (fit) | final data loss | tile px | specular | ΔE2000 (manifest) | ΔE2000 (files) |",
             "|---|---|---|---|---|---|---|"]
    for photo in photo_paths:
        folder = Path(out_root) / Path(photo).stem
        if not (folder / "svbrdf.json").is_file():
            lines.append(f"| {Path(photo).stem} | no result | - | - | - | - | - |")
            continue
        manifest = json.loads((folder / "svbrdf.json").read_text())
        figures = manifest_figures(manifest)
        try:
            independent = tile_colour_delta_e(photo, folder, manifest)
        except (OSError, ValueError, KeyError, TypeError) as error:
            print(f"oneshot_colour: {folder.name}: no independent colour check ({error})", file=sys.stderr)
            independent = None
        seconds = figures["fit_s"]
        cells = [f"{seconds:.1f}" if isinstance(seconds, (int, float)) else "-", _cell(figures["data_end"]),
                 _cell(figures["tile"]), _cell(figures["specular"]), _cell(figures["delta_e2000"]), _cell(independent)]
        lines.append("| " + " | ".join([folder.name] + cells) + " |")
    return "\n".join(lines)


def _contact_sheet():
    """:func:`tools.contact_sheet.contact_sheet`, loaded from this folder (``tools`` may be the installed namespace)."""
    spec = importlib.util.spec_from_file_location("_oneshot_colour_contact_sheet",
                                                  Path(__file__).with_name("contact_sheet.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.contact_sheet


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out_root", type=Path, help="folder of the result folders, one per photo (OUT_ROOT/<stem>)")
    parser.add_argument("--run", action="store_true", help="run svbrdf oneshot on every photo first")
    parser.add_argument("--quick", action="store_true", help="with --run: the quick preset")
    parser.add_argument("--sheet", type=Path, default=None,
                        help="also write a contact sheet of the result folders here (.jpg or .png)")
    parser.add_argument("--photos", type=Path, default=PHOTOS, help=f"folder of the photos (default {PHOTOS})")
    args = parser.parse_args(argv)
    paths = photos(args.photos)
    if not paths:
        print(f"oneshot_colour: no *.png photos in {args.photos}", file=sys.stderr)
        return 2
    if args.quick and not args.run:
        parser.error("--quick needs --run")
    if args.run:
        args.out_root.mkdir(parents=True, exist_ok=True)
        for photo in paths:
            status, seconds, last = run_oneshot(photo, args.out_root / photo.stem, quick=args.quick)
            note = "" if status == 0 else f", exit status {status}: {last}"
            print(f"oneshot_colour: {photo.stem} in {seconds:.0f} s{note}", file=sys.stderr)
    print(colour_table(args.out_root, paths))
    if args.sheet is not None:
        folders = [args.out_root / p.stem for p in paths if (args.out_root / p.stem / "svbrdf.json").is_file()]
        if not folders:
            print("oneshot_colour: no result folder for the contact sheet", file=sys.stderr)
            return 2
        try:
            sheet = _contact_sheet()(folders)
            sheet.save(args.sheet, quality=88)
        except (OSError, ValueError) as error:
            print(f"oneshot_colour: {error}", file=sys.stderr)
            return 2
        print(f"oneshot_colour: wrote {args.sheet} ({sheet.width} x {sheet.height})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
