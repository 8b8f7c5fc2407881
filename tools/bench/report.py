"""The benchmark's outputs: ``bench.json``, ``bench.md`` and the error-map images.

- ``bench.json``: settings, machine, the method registry and one record per
  (method, input) run: wall time, memory, the method's own ``info``, and the
  quality figures of :mod:`tools.bench.evaluate`;
- ``bench.md``: the tile-method targets per method, family and case, then one
  markdown table per method and input family (:func:`markdown`);
- ``ratios`` and ``targets`` of a run on a synthetic input: its errors over
  those of the trivial answers on the same input, below 1 where it beats
  them, and whether they meet the targets
  (:func:`tools.bench.ratios.judged`); ``summary``, the targets per method,
  case and family over capture seeds (:func:`tools.bench.ratios.target_summary`);
- ``maps/<method>/<input>/*.png``: colour-coded error maps
  (:func:`server.metrics.error_image`, fixed scales in
  :data:`tools.bench.evaluate.ERROR_MAP_VMAX`), by :func:`write_error_maps`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from server import metrics
from server.methods import PhotoNeeds

from tools.bench.ratios import TARGETS, judged, lookup, target_summary


def jsonable(value):
    """Plain JSON types: numpy scalars and arrays converted, NaN and infinities as None, paths as str."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


def write_report(out, report):
    """Write ``report`` as ``out/bench.json`` and its :func:`markdown` as ``out/bench.md``.

    Returns
    -------
    report : dict
        ``report`` in plain JSON types (:func:`jsonable`), as written.
    """
    report = jsonable(report)
    (Path(out) / "bench.json").write_text(json.dumps(report, indent=1, allow_nan=False))
    (Path(out) / "bench.md").write_text(markdown(report))
    return report


def write_error_maps(out, method, input_name, maps):
    """Write error maps as colour-coded PNGs under ``out/maps/<method>/<input>/``.

    Parameters
    ----------
    out : path
        Benchmark output folder.
    method, input_name : str
        The run's method and input names (a ``/`` in the input name becomes ``_``).
    maps : dict
        ``name -> ((H, W) error map, colour-scale top)``; a missing or
        non-positive top scales to the map's own maximum.

    Returns
    -------
    written : dict
        ``name -> {"file": path relative to out, "vmax": top}``.

    Raises
    ------
    OSError
        If an image cannot be written.
    """
    folder = Path(out) / "maps" / method / input_name.replace("/", "_")
    written = {}
    for name, (error, vmax) in maps.items():
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{name}.png"
        image = metrics.error_image(error, vmax=vmax if vmax and vmax > 0 else None)
        if not cv2.imwrite(str(path), image[..., ::-1]):
            raise OSError(f"could not write {path}")
        written[name] = {"file": str(path.relative_to(out)), "vmax": vmax}
    return written


def _num(value, digits=3):
    """``digits`` significant digits (whole numbers from 1000 up); n/a for missing values."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:.0f}" if abs(value) >= 10 ** digits else f"{value:.{digits}g}"


def _raw_scaled(*keys):
    """Column getter: the raw figure at ``keys`` and its ``_scaled`` sibling."""
    return lambda run: (lookup(run, *keys), lookup(run, *keys[:-1], keys[-1] + "_scaled"))


def _figures(*paths):
    return lambda run: tuple(lookup(run, *path) for path in paths)


_COST = [("time s", _figures(("wall_time_s",)), "plain"),
         ("peak RSS MiB (+call)", _figures(("peak_rss_mib",), ("peak_rss_increase_mib",)), "memory")]
_STAT = ("metrics", "statistics")
_LOWPASS = _raw_scaled("metrics", "lowpass_relighting", "lowpass_rel_rmse")
_LPIPS = ("LPIPS", _figures(("metrics", "lpips", "lpips")), "plain")
_TRIVIAL = [("low-pass / homog.", _figures(("ratios", "lowpass_vs_best_homogeneous")), "plain"),
            ("LPIPS / best trivial", _figures(("ratios", "lpips_vs_best_trivial")), "plain")]
_TARGETS = ("targets " + " / ".join(f"<= {limit:g}" for limit in TARGETS.values()),
            _figures(*(("targets", name) for name in TARGETS)), "holds")
COLUMNS = {
    ("pixel", "synthetic"): [
        ("diffuse RMSE", _raw_scaled("metrics", "maps", "diffuse_rmse"), "plain"),
        ("specular RMSE", _raw_scaled("metrics", "maps", "specular_rmse"), "plain"),
        ("roughness MAE", _figures(("metrics", "maps", "roughness_mae")), "plain"),
        ("normal ° mean / p95", _figures(("metrics", "maps", "normal_angle_mean_deg"),
                                         ("metrics", "maps", "normal_angle_p95_deg")), "plain"),
        ("relit rel. RMSE", _raw_scaled("metrics", "relighting", "relative_rmse"), "plain"),
        ("low-pass relit rel. RMSE", _LOWPASS, "plain"),
        _LPIPS,
        ("flash re-render rel. RMSE", _raw_scaled("metrics", "input_rerender", "relative_rmse"), "plain"),
        ("relit / photo-as-albedo", _figures(("ratios", "relit_vs_photo_as_albedo")), "plain"),
        ("relit / best-homogeneous", _figures(("ratios", "relit_vs_best_homogeneous")), "plain"),
        ("normal ° / flat", _figures(("ratios", "normal_vs_flat")), "plain"),
        ("beats photo / homog. / flat", _figures(("ratios", "relit_vs_photo_as_albedo"),
                                                 ("ratios", "relit_vs_best_homogeneous"),
                                                 ("ratios", "normal_vs_flat")), "beats"),
        *_TRIVIAL, _TARGETS,
        *_COST],
    ("tile", "synthetic"): [
        ("diffuse mean / std (scaled)", _figures(_STAT + ("diffuse_mean_abs_scaled",),
                                                 _STAT + ("diffuse_std_abs_scaled",)), "plain"),
        ("specular mean / std (scaled)", _figures(_STAT + ("specular_mean_abs_scaled",),
                                                  _STAT + ("specular_std_abs_scaled",)), "plain"),
        ("roughness mean / std", _figures(_STAT + ("roughness_mean_abs",), _STAT + ("roughness_std_abs",)), "plain"),
        ("normal std", _figures(_STAT + ("normal_std_abs",)), "plain"),
        ("relit mean rel.", _raw_scaled(*_STAT, "relit_mean_rel"), "plain"),
        ("relit std rel.", _raw_scaled(*_STAT, "relit_std_rel"), "plain"),
        ("relit spectrum log-RMSE", _raw_scaled(*_STAT, "relit_spectrum_log_rmse"), "plain"),
        ("low-pass relit rel. RMSE", _LOWPASS, "plain"),
        _LPIPS,
        ("low-pass / photo-as-albedo", _figures(("ratios", "lowpass_vs_photo_as_albedo")), "plain"),
        ("low-pass / homog.", _figures(("ratios", "lowpass_vs_best_homogeneous")), "plain"),
        ("low-pass / crop tile", _figures(("ratios", "lowpass_vs_flash_crop_tile")), "plain"),
        ("LPIPS / homog.", _figures(("ratios", "lpips_vs_best_homogeneous")), "plain"),
        ("LPIPS / crop tile", _figures(("ratios", "lpips_vs_flash_crop_tile")), "plain"),
        ("LPIPS / best trivial", _figures(("ratios", "lpips_vs_best_trivial")), "plain"),
        ("beats photo / homog.", _figures(("ratios", "lowpass_vs_photo_as_albedo"),
                                          ("ratios", "lowpass_vs_best_homogeneous")), "beats"),
        _TARGETS,
        *_COST],
    ("pixel", "real"): [
        ("flash re-render rel. RMSE", _raw_scaled("metrics", "input_rerender", "relative_rmse"), "plain"),
        ("flash", _figures(("metrics", "input_rerender", "flash")), "text"),
        *_COST],
    ("tile", "real"): [
        ("flash re-render mean / std rel. (scaled)", _figures(("metrics", "input_rerender", "mean_error_scaled"),
                                                              ("metrics", "input_rerender", "std_error_scaled")),
         "plain"),
        ("flash re-render spectrum log-RMSE", _raw_scaled("metrics", "input_rerender", "spectrum_log_rmse"), "plain"),
        ("flash", _figures(("metrics", "input_rerender", "flash")), "text"),
        *_COST],
}
"""Markdown table columns per (method kind, input source): (header, getter, style)."""


def _cell(values, style):
    if style == "memory":
        return f"{_num(values[0], 0)} (+{_num(values[1], 0)})"
    if style == "beats":
        return " / ".join("n/a" if v is None or not math.isfinite(v) else ("yes" if v < 1 else "no") for v in values)
    if style == "holds":
        return " / ".join("n/a" if v is None else ("yes" if v else "no") for v in values)
    if style == "text":
        return " / ".join("n/a" if v is None else str(v) for v in values)
    return " / ".join(_num(v) for v in values)


def _label(run, seeds):
    """A run's row label: the input, with its size (real) or its capture seed (of several)."""
    if run["source"] == "real":
        return f"{run['input']} ({run['size'][1]}x{run['size'][0]})"
    return run["input"] + (f" (seed {run.get('seed', 0)})" if seeds > 1 else "")


def _table(columns, runs, seeds=1):
    """Markdown lines of a table of ``runs``, with a row of means when there are several."""
    header = ["input"] + [c[0] for c in columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    values = [[getter(run) for _, getter, _ in columns] for run in runs]
    for run, row in zip(runs, values):
        label = _label(run, seeds)
        lines.append("| " + " | ".join([label] + [_cell(v, c[2]) for v, c in zip(row, columns)]) + " |")
    if len(runs) > 1:
        means = []
        for index, (_, _, style) in enumerate(columns):
            if style in ("text", "holds"):
                means.append("")
                continue
            column = np.array([[np.nan if v is None else v for v in row[index]] for row in values], np.float64)
            means.append(_cell(tuple(np.nanmean(column, axis=0)) if np.isfinite(column).any(axis=0).all()
                               else (None,) * column.shape[1], style))
        lines.append("| **mean** | " + " | ".join(means) + " |")
    return lines


def photo_words(photos):
    """The photos of a ``photos`` dict (:meth:`server.methods.PhotoNeeds.as_dict`) in a few words.

    >>> photo_words({"flash": {"min": 1, "max": 1}, "guide": "required"})
    'one flash photo and a no-flash photo'
    """
    flash, guide = photos["flash"], photos["guide"]
    return PhotoNeeds(flash["min"], flash["max"], guide).describe()


_SUMMARY_COLUMNS = (("low-pass relit", "lowpass"), ("LPIPS", "lpips"),
                    ("low-pass / homog.", "lowpass_vs_best_homogeneous"),
                    ("LPIPS / best trivial", "lpips_vs_best_trivial"))
"""Figures of the targets tables: (header, figure name of :data:`tools.bench.ratios.SUMMARY_FIGURES`)."""
_TARGET_WORDS = {"lowpass_vs_best_homogeneous": "low-pass / homog.", "lpips_vs_best_trivial": "LPIPS / best trivial"}


def _holds(holds, count, total):
    return f"{'n/a' if holds is None else ('yes' if holds else 'no')} ({count}/{total})"


def targets_lines(summary):
    """Markdown lines of the targets per family and per case (a :func:`tools.bench.ratios.target_summary`)."""
    limits = summary["targets"]
    target_headers = [f"{_TARGET_WORDS[name]} <= {limit:g}" for name, limit in limits.items()]
    family_header = ["method", "family", "cases", "runs"] + [h for h, _ in _SUMMARY_COLUMNS] + target_headers
    case_header = ["method", "case", "family", "seeds"] + [h for h, _ in _SUMMARY_COLUMNS] + target_headers
    families = ["| " + " | ".join(family_header) + " |", "|" + "---|" * len(family_header)]
    cases = ["| " + " | ".join(case_header) + " |", "|" + "---|" * len(case_header)]
    for method, entry in summary["methods"].items():
        for family, row in entry["families"].items():
            cells = [method, family, str(len(row["cases"])), str(row["runs"])]
            cells += [_num(row["mean"][name]) for _, name in _SUMMARY_COLUMNS]
            cells += [_holds(row["holds"][name], row["runs_holding"][name], row["runs"]) for name in limits]
            families.append("| " + " | ".join(cells) + " |")
        for case, row in entry["cases"].items():
            several = len(row["seeds"]) > 1
            cells = [method, case, row["family"], ", ".join(str(k) for k in row["seeds"])]
            cells += [_num(row["mean"][name]) + (f" ({', '.join(_num(v) for v in row['per_seed'][name])})"
                                                 if several else "") for _, name in _SUMMARY_COLUMNS]
            cells += [_holds(row["holds"][name], row["seeds_holding"][name], len(row["seeds"])) for name in limits]
            cases.append("| " + " | ".join(cells) + " |")
    return (["Per family (means over its cases of their means over capture seeds; runs meeting the target "
             "in brackets):", ""] + families
            + ["", "Per case (means over capture seeds, per seed in brackets where there are several; seeds "
               "meeting the target in brackets):", ""] + cases)


def markdown(report):
    """The markdown report (``bench.md``) of a :func:`tools.bench.run_bench` result."""
    s = report["settings"]
    seeds = s.get("seeds", 1)
    runs_judged = judged(report["runs"])
    summary = target_summary(runs_judged)
    lines = ["# Benchmark", "",
             f"Created {report['created']} on {report['machine']['platform']} ({report['machine']['cpus']} CPUs), "
             f"Python {report['machine']['python']}, numpy {report['machine']['numpy']}.", "",
             f"Synthetic: {len(s['materials'])} materials of `server.synth.standard_benchmark_set` at "
             f"{s['size'][1]}x{s['size'][0]} (width x height), default phone degradations, 4 held-out shots, "
             f"{seeds} capture seed{'s' if seeds > 1 else ''} (sensor noise and misalignment; the material is "
             "the case's). "
             + ("Real: skipped." if s["real_dir"] is None else
                f"Real: `{s['real_dir']}`" + (f", first {s['real_limit']} per folder" if s["real_limit"] else "")
                + (f", long side <= {s['real_max_side']} px" if s["real_max_side"] else "") + "."), "",
             "Figures `a / b` are raw / after the least-squares global scale (albedo for maps, radiance for "
             "renderings); albedos are relative, so the scaled figure is the one to compare. Colour errors are "
             "in albedo units, relative errors are over the mean true radiance, `relit` is under the held-out "
             "shots, `flash re-render` is the result under the input flash against the flash photo. Tile "
             "columns are mean absolute differences of per-map mean / standard deviation (albedos scaled) and "
             "texture statistics of relit images (`server.metrics`). Time is the method call alone in a fresh "
             "process; memory is its peak RSS (+ the increase during the call). `low-pass relit` (pixel and "
             "tile methods, synthetic): sqrt(sum (s E - T)^2 / sum T^2) of the held-out renderings after a "
             "Gaussian low pass (sigma = long side / 16), a tile shifted to its best phase (`tile_phase`) and "
             "repeated over the truth, so the highlight's shape and the regional colours are compared "
             "(`server.metrics.lowpass_relighting_errors`). `LPIPS` (synthetic): LPIPS-VGG of the held-out "
             "renderings, the tile placed the same way and at the low-pass figure's radiance scale s, exposed "
             "to the truth's mean, sRGB-encoded, at 256 px on the long side (`tools.bench.perceptual`). "
             "Ratios (synthetic, on the same input and capture seed): for pixel methods the scaled "
             "relighting error over that of photo-as-albedo and of best-homogeneous, and the mean normal error "
             "over that of flat normals; for every method the scaled low-pass relighting error over those of "
             "photo-as-albedo, best-homogeneous and flash-crop-tile (`crop tile`), and LPIPS over those of "
             "best-homogeneous, flash-crop-tile and the smaller of the two (`best trivial`); below 1 (`yes`) "
             "the method beats that trivial answer, n/a where the baseline was not run. `targets` (tile methods): "
             "low-pass / homog. <= 0.8 and LPIPS / best trivial <= 0.7. `flash`: the input flash of the "
             "re-rendering, the method's `fitted` one or the `nominal` one at the camera.", ""]
    if summary["methods"]:
        lines += ["## Targets (tile methods)", ""] + targets_lines(summary) + [""]
    for name, meta in report["methods"].items():
        runs = [r for r in runs_judged if r["method"] == name]
        lines += [f"## {name}", "", f"{meta['kind']} method, takes {photo_words(meta['photos'])}: "
                  f"{meta['description']}.", ""]
        for source, title in (("synthetic", "Synthetic"), ("real", "Real (no ground truth)")):
            done = [r for r in runs if r["status"] == "ok" and r["source"] == source]
            if done:
                lines += [f"{title}:", ""] + _table(COLUMNS[meta["kind"], source], done, seeds) + [""]
        for r in runs:
            if r["status"] != "ok":
                lines.append(f"- **failed** on `{r['input']}`: {r['error']}")
        if not runs:
            lines.append("No input had the photos this method needs.")
        lines.append("")
    return "\n".join(lines)
