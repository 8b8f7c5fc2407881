"""Contact sheet of result folders: one row per result, for reports.

Each row shows the result's ``overlay.png`` (the one-shot method's photo beside
the photo with the fitted tile rendered into every tile's place; other
methods' rows start with ``preview_relight.png`` instead), then
``preview_maps.png`` above ``preview_relight.png``, with a caption from the
manifest: the folder's name, the method, its wall time and its warnings.

Usage::

    python tools/contact_sheet.py SHEET.jpg RESULT_FOLDER [RESULT_FOLDER ...] [--row-height PX]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

from server.export import file_name

MANIFEST, PREVIEW_MAPS, PREVIEW_RELIGHT = file_name("manifest"), file_name("preview_maps"), file_name("preview_relight")
"""The result files a row is made of (server.export.RESULT_FILES)."""
OVERLAY = file_name("extra_image_png", extra="overlay")
"""The one-shot method's extra image: its photo beside the re-rendered tile."""

CAPTION_PX = 14
GAP_PX = 8
BACKGROUND = (24, 24, 24)
CAPTION_COLOUR = (235, 235, 235)


def caption(folder):
    """One caption line from ``folder/svbrdf.json``: name, method, seconds, warning codes."""
    folder = Path(folder)
    manifest = json.loads((folder / MANIFEST).read_text())
    method = manifest.get("method", {})
    timings = manifest.get("timings", {})
    seconds = sum(timings.get(k, 0.0) for k in ("checks_s", "fit_s", "export_s"))
    warnings = [w["code"] for w in method.get("warnings", [])]
    parts = [folder.name, method.get("name", ""), f"{seconds:.0f} s" if seconds else "",
             "warnings: " + (", ".join(warnings) if warnings else "none")]
    return "  |  ".join(p for p in parts if p)


def _read(path):
    with Image.open(path) as image:
        return image.convert("RGB")


def _scaled(image, height):
    return image.resize((max(1, round(image.width * height / image.height)), height), Image.Resampling.LANCZOS)


def result_row(folder, *, row_height=256):
    """The row image of one result folder: (overlay or relighting) | maps over relighting, with a caption.

    Parameters
    ----------
    folder : path
        A result folder (``server.export`` layout) holding ``preview_maps.png``
        and ``preview_relight.png``, optionally ``overlay.png``.
    row_height : int
        Height in pixels of the pictures, caption excluded.

    Returns
    -------
    PIL.Image.Image
        RGB image of height ``row_height + CAPTION_PX + GAP_PX``.
    """
    folder = Path(folder)
    missing = [n for n in (MANIFEST, PREVIEW_MAPS, PREVIEW_RELIGHT) if not (folder / n).is_file()]
    if missing:
        raise FileNotFoundError(f"{folder} is not a result folder: missing {', '.join(missing)}")
    relight, maps = _read(folder / PREVIEW_RELIGHT), _read(folder / PREVIEW_MAPS)
    lead = _read(folder / OVERLAY) if (folder / OVERLAY).is_file() else relight
    lead = _scaled(lead, row_height)
    half = (row_height - GAP_PX) // 2
    maps, relight = _scaled(maps, half), _scaled(relight, half)
    width = lead.width + GAP_PX + max(maps.width, relight.width)
    row = Image.new("RGB", (width, CAPTION_PX + GAP_PX + row_height), BACKGROUND)
    ImageDraw.Draw(row).text((0, 0), caption(folder), fill=CAPTION_COLOUR, font=ImageFont.load_default())
    top = CAPTION_PX + GAP_PX // 2
    row.paste(lead, (0, top))
    row.paste(maps, (lead.width + GAP_PX, top))
    row.paste(relight, (lead.width + GAP_PX, top + half + GAP_PX))
    return row


def contact_sheet(folders, *, row_height=256):
    """Rows of :func:`result_row` stacked top to bottom, left-aligned, as one RGB image."""
    rows = [result_row(f, row_height=row_height) for f in folders]
    if not rows:
        raise ValueError("folders must name at least one result folder")
    sheet = Image.new("RGB", (max(r.width for r in rows), sum(r.height for r in rows)), BACKGROUND)
    top = 0
    for row in rows:
        sheet.paste(row, (0, top))
        top += row.height
    return sheet


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sheet", type=Path, help="image file to write (.jpg or .png)")
    parser.add_argument("folders", type=Path, nargs="+", help="result folders, one row each, in this order")
    parser.add_argument("--row-height", type=int, default=256, help="picture height per row in pixels (default 256)")
    args = parser.parse_args(argv)
    try:
        sheet = contact_sheet(args.folders, row_height=args.row_height)
        sheet.save(args.sheet, quality=88)
    except (OSError, ValueError) as error:
        print(f"contact_sheet: {error}", file=sys.stderr)
        return 2
    print(f"wrote {args.sheet} ({sheet.width} x {sheet.height})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
