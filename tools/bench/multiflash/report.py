"""The multi-flash benchmark's outputs: ``multiflash.json``, ``multiflash.md`` and ``contact_sheet.png``.

- ``multiflash.json``: settings, machine, and one record per (case, answer)
  (:func:`tools.bench.multiflash.runner.run_case`);
- ``multiflash.md`` (:func:`markdown`): medians over families and seeds per
  K and answer, per family at one K (:data:`~tools.bench.multiflash.runner.SHEET_K`
  or the nearest run), with the ratios to the best trivial answer of each
  case, and the method's registration figures per K (over the photos other
  than the reference);
- ``contact_sheet.png`` (:func:`contact_sheet`): for one seed at that K, a
  row per family: the truth's diffuse (sRGB), normal (``0.5 (n + 1)``) and
  roughness maps, then each answer's on the truth grid (its diffuse times its
  fitted albedo scale), its texels outside the scored region darkened.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np

from server.capture import linear_to_srgb

from tools.bench.report import jsonable

TILE_PX = 128
"""Side of one map in the contact sheet."""
_LABEL_PX = 18
_COLUMNS = (("lpips", "LPIPS", 3), ("relit_rel_rmse", "relit rel. RMSE", 3),
            ("relit_lowpass_rel_rmse", "low-pass rel. RMSE", 3), ("normal_error_deg", "normal err. (deg)", 2),
            ("diffuse_rmse_scaled", "diffuse RMSE", 4), ("covered_fraction", "covered", 2))
_RATIOS = (("lpips", "LPIPS / best trivial"), ("relit_rel_rmse", "relit / best trivial"))
_REGISTRATION = (("camera_direction_error_deg", "camera dir. err. (deg)", 2),
                 ("distance_ratio_error", "distance ratio err.", 4),
                 ("misregistration_rms_px", "misreg. RMS (px @1024)", 2),
                 ("misregistration_p95_px", "misreg. p95 (px @1024)", 2))


@dataclasses.dataclass
class SheetRow:
    """One contact-sheet row: its label, the truth's tiles and answer name -> tiles (:func:`sheet_tiles`)."""

    label: str
    truth: list
    answers: dict


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _cell(value, digits):
    return "-" if value is None else f"{value:.{digits}f}"


def _summary_table(runs, group):
    """Rows of medians: ``group(run) -> key``, ordered as first seen."""
    keys, by_key = [], {}
    for run in runs:
        key = group(run)
        if key not in by_key:
            keys.append(key)
            by_key[key] = []
        by_key[key].append(run)
    header = ["", "answer", "runs"] + [words for _, words, _ in _COLUMNS] + [w for _, w in _RATIOS] + [
        "wall (s)", "peak RSS (MiB)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key in keys:
        group_runs = by_key[key]
        ok = [r for r in group_runs if "figures" in r]
        cells = [str(key[0]), key[1], f"{len(ok)}/{len(group_runs)}"]
        cells += [_cell(_median(r["figures"].get(name) for r in ok), digits) for name, _, digits in _COLUMNS]
        cells += [_cell(_median((r.get("ratios") or {}).get(name) for r in ok), 2) for name, _ in _RATIOS]
        cells += [_cell(_median(r.get("wall_time_s") for r in ok), 1), _cell(_median(r.get("peak_rss_mib")
                                                                                      for r in ok), 0)]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _registration_table(runs):
    method = [r for r in runs if r["kind"] == "method" and r.get("registration")]
    ks = sorted({r["k"] for r in method})
    header = ["K", "cases"] + [words for _, words, _ in _REGISTRATION] + ["frame scale (units/m)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for k in ks:
        at_k = [r for r in method if r["k"] == k]
        photos = [p for r in at_k for i, p in enumerate(r["registration"]["photos"])
                  if i != int((r.get("info") or {}).get("registration", {}).get("reference", 0))]
        frames = [(r["registration"].get("frame") or {}).get("scale") for r in at_k]
        cells = [str(k), str(len(at_k))] + [_cell(_median(p.get(name) for p in photos), digits)
                                            for name, _, digits in _REGISTRATION] + [_cell(_median(frames), 4)]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def markdown(report):
    """The benchmark's markdown summary (module notes)."""
    runs = report["runs"]
    settings = report["settings"]
    sheet_k = settings.get("sheet", {}).get("k")
    width, height = settings["photo_size"]
    lines = [f"# Multi-flash benchmark ({report['created']})", "",
             f"Method `{settings['method']}`, {width} x {height} photos, families {', '.join(settings['families'])}, "
             f"K {settings['ks']}, seeds {settings['seeds']}. Figures are medians over families and seeds, over "
             "the truth texels every answer of a case covers; ratios are to the best trivial answer of each case "
             "(below 1 beats them all).", "", "## Per K", ""]
    lines += _summary_table(sorted(runs, key=lambda r: r["k"]), lambda r: (r["k"], r["answer"]))
    lines += ["", f"## Per family at K = {sheet_k}", ""]
    lines += _summary_table([r for r in runs if r["k"] == sheet_k], lambda r: (r["family"], r["answer"]))
    if any(r["kind"] == "method" and r.get("registration") for r in runs):
        lines += ["", "## Registration of the method (photos other than the reference)", ""]
        lines += _registration_table(runs)
    failed = [r for r in runs if r["status"] != "ok"]
    if failed:
        lines += ["", "## Failed runs", ""] + [f"- {r['case']} {r['answer']}: {r['error']}" for r in failed]
    return "\n".join(lines) + "\n"


def sheet_tiles(maps, scored, albedo_scale=None):
    """Diffuse (sRGB, times ``albedo_scale`` where given), normal and roughness of ``maps`` as
    (TILE_PX, TILE_PX, 3) uint8 RGB, unscored texels dark."""
    scale = 1.0 if albedo_scale is None else float(albedo_scale)
    shown = [np.asarray(linear_to_srgb(np.clip(scale * maps.diffuse, 0.0, 1.0)), np.float32),
             0.5 * (maps.normal + 1.0), np.repeat(maps.roughness[..., None], 3, axis=-1)]
    shade = np.where(scored, 1.0, 0.3)[..., None]
    return [np.round(255 * cv2.resize(np.clip(image * shade, 0, 1).astype(np.float32), (TILE_PX, TILE_PX),
                                      interpolation=cv2.INTER_AREA)).astype(np.uint8) for image in shown]


def _label(text, width):
    strip = np.full((_LABEL_PX, width, 3), 255, np.uint8)
    cv2.putText(strip, text, (3, _LABEL_PX - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return strip


def contact_sheet(rows, answers):
    """The contact sheet (module notes) as an (H, W, 3) uint8 RGB image; None without rows."""
    if not rows:
        return None
    blank = [np.zeros((TILE_PX, TILE_PX, 3), np.uint8)] * 3
    lines = []
    for row in rows:
        blocks = [np.vstack([_label(f"{row.label}: truth", 3 * TILE_PX), np.hstack(row.truth)])]
        for name in answers:
            tiles = row.answers.get(name, blank)
            blocks.append(np.vstack([_label(name, 3 * TILE_PX), np.hstack(tiles)]))
        lines.append(np.hstack([np.pad(b, ((0, 4), (0, 4), (0, 0)), constant_values=255) for b in blocks]))
    return np.vstack(lines)


def write_report(out, report, sheet_rows):
    """Write ``multiflash.json``, ``multiflash.md`` and (with rows) ``contact_sheet.png`` into ``out``.

    Returns
    -------
    report : dict
        ``report`` in plain JSON types (:func:`tools.bench.report.jsonable`), as written.
    """
    out = Path(out)
    report = jsonable(report)
    (out / "multiflash.json").write_text(json.dumps(report, indent=1, allow_nan=False))
    (out / "multiflash.md").write_text(markdown(report))
    names = list(dict.fromkeys(r["answer"] for r in report["runs"]))
    image = contact_sheet(sheet_rows, names)
    if image is not None and not cv2.imwrite(str(out / "contact_sheet.png"), image[..., ::-1]):
        raise OSError(f"could not write {out / 'contact_sheet.png'}")
    return report
