"""Colour check of the one-shot method on the real single-flash photos, as a markdown table.

``OUT_ROOT`` holds one result folder per photo of ``tests/data/real/flash_single``
(``OUT_ROOT/<stem>``), made by ``svbrdf oneshot PHOTO --linear --focal35 43.46
-o OUT_ROOT/<stem>`` (the photos are linear; 43.46 mm is their 45-degree field
of view); ``--run`` makes them first. The table has, per photo, from the
manifest ``svbrdf.json``: the fit's wall time (``method.timings.fit_s``, else
the top-level ``timings.fit_s`` where :func:`server.reconstruct.reconstruct`
puts it), the final data loss (``method.levels[-1].data_end``), the chosen
tile and working size (``method.tile_choice``), the specular colour
(``method.specular_choice.mode``), and the method's colour check
(``method.colour_check.delta_e2000``: CIE Delta E 2000 between the mean colour
of the photo's tiles and of the tile re-rendered at their places under the
fitted flash, :func:`server.metrics.delta_e2000`; below 1 invisible, 2-3 seen
side by side); "-" where the manifest has no such entry.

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

from server.export import MANIFEST_NAME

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


def manifest_figures(manifest):
    """The table's figures from one result manifest (a dict); each is None where the manifest lacks it.

    Returns
    -------
    dict
        ``fit_s``, ``data_end``, ``tile`` (the chosen tile side, px at the
        working size), ``working_side``, ``specular`` ("grey" or "rgb") and
        ``delta_e2000`` (the method's colour check).
    """
    method = manifest.get("method", {})
    fit_s = _get(method, "timings", "fit_s")
    return {"fit_s": fit_s if fit_s is not None else _get(manifest, "timings", "fit_s"),
            "data_end": _get(method, "levels", -1, "data_end"),
            "tile": _get(method, "tile_choice", "tile"), "working_side": _get(method, "tile_choice", "working_side"),
            "specular": _get(method, "specular_choice", "mode"),
            "delta_e2000": _get(method, "colour_check", "delta_e2000")}


def _cell(value, digits=3):
    """``digits`` significant digits (whole numbers from 1000 up), other values as text, "-" for missing ones."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.0f}" if abs(value) >= 10 ** digits else f"{value:.{digits}g}"
    return str(value)


def colour_table(out_root, photo_paths):
    """The markdown table (a str) of the result folders ``out_root/<stem>`` of ``photo_paths``."""
    lines = ["| photo | wall s (fit) | final data loss | tile px | working side px | specular | ΔE2000 |",
             "|---|---|---|---|---|---|---|"]
    for photo in photo_paths:
        folder = Path(out_root) / Path(photo).stem
        if not (folder / MANIFEST_NAME).is_file():
            lines.append(f"| {Path(photo).stem} | no result | - | - | - | - | - |")
            continue
        figures = manifest_figures(json.loads((folder / MANIFEST_NAME).read_text()))
        seconds = figures["fit_s"]
        cells = [f"{seconds:.1f}" if isinstance(seconds, (int, float)) else "-", _cell(figures["data_end"]),
                 _cell(figures["tile"]), _cell(figures["working_side"]), _cell(figures["specular"]),
                 _cell(figures["delta_e2000"])]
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
        folders = [args.out_root / p.stem for p in paths if (args.out_root / p.stem / MANIFEST_NAME).is_file()]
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
