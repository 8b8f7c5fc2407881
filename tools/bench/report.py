"""The benchmark's outputs: ``bench.json``, ``bench.md`` and the error-map images.

- ``bench.json``: settings, machine, the method registry and one record per
  (method, input) run: wall time, memory, the method's own ``info``, and the
  quality figures of :mod:`tools.bench.evaluate`;
- ``bench.md``: one markdown table per method and input family (:func:`markdown`);
- ``ratios`` of a run on a synthetic input: its errors over those of the
  trivial answers on the same input (:func:`baseline_ratios`; for tile
  methods, of the low-passed relighting), below 1 where it beats them;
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


PHOTO_BASELINE = "photo-as-albedo"
"""The "just use the photo" baseline of the relighting ratio."""
HOMOGENEOUS_BASELINE = "best-homogeneous"
"""The "one material everywhere" baseline of the relighting ratio."""
FLAT_BASELINES = ("photo-as-albedo", "flash-as-albedo", "best-homogeneous")
"""Baselines with flat normals: any of them gives the flat-normal error of an input."""


def baseline_ratios(runs):
    """Each run's errors over the trivial answers' on the same input (synthetic inputs).

    Pixel methods:

    - ``relit_vs_photo_as_albedo``: relighting relative RMSE (after the
      radiance scale, ``metrics.relighting.relative_rmse_scaled``) over that
      of :data:`PHOTO_BASELINE`;
    - ``relit_vs_best_homogeneous``: the same over :data:`HOMOGENEOUS_BASELINE`'s;
    - ``normal_vs_flat``: mean normal angle error over that of flat normals
      (the first of :data:`FLAT_BASELINES` run on the input; they are all flat).

    Tile methods, whose maps are not aligned with the truth (the baselines
    are pixel methods; the low-passed figure compares either kind):

    - ``lowpass_vs_photo_as_albedo``: low-pass relighting error (after the
      radiance scale, ``metrics.lowpass_relighting.lowpass_rel_rmse_scaled``)
      over that of :data:`PHOTO_BASELINE`;
    - ``lowpass_vs_best_homogeneous``: the same over :data:`HOMOGENEOUS_BASELINE`'s.

    A ratio is None where the baseline did not run (or failed) on that input.

    Parameters
    ----------
    runs : list of dict
        Run records of :func:`tools.bench.run_bench`.

    Returns
    -------
    list of dict or None
        One entry per run, None for runs that are not successful runs on synthetic inputs.
    """
    def key(run):
        return run["input"], tuple(run.get("size") or ())

    done = {}
    for run in runs:
        if run.get("status") == "ok" and run.get("source") == "synthetic":
            done.setdefault(key(run), {})[run["method"]] = run
    relit = lambda run: _get(run, "metrics", "relighting", "relative_rmse_scaled")
    lowpass = lambda run: _get(run, "metrics", "lowpass_relighting", "lowpass_rel_rmse_scaled")
    normal = lambda run: _get(run, "metrics", "maps", "normal_angle_mean_deg")

    def ratio(value, reference):
        if value is None or reference is None or not math.isfinite(value) or not reference > 0:
            return None
        return value / reference

    def over(figure, run, same, baseline):
        return ratio(figure(run), figure(same[baseline]) if baseline in same else None)

    out = []
    for run in runs:
        same = done.get(key(run), {})
        if same.get(run["method"]) is not run:
            out.append(None)
        elif run.get("kind", "pixel") == "pixel":
            flat = next((normal(same[n]) for n in FLAT_BASELINES if n in same and normal(same[n]) is not None), None)
            out.append({"relit_vs_photo_as_albedo": over(relit, run, same, PHOTO_BASELINE),
                        "relit_vs_best_homogeneous": over(relit, run, same, HOMOGENEOUS_BASELINE),
                        "normal_vs_flat": ratio(normal(run), flat)})
        else:
            out.append({"lowpass_vs_photo_as_albedo": over(lowpass, run, same, PHOTO_BASELINE),
                        "lowpass_vs_best_homogeneous": over(lowpass, run, same, HOMOGENEOUS_BASELINE)})
    return out


def _num(value, digits=3):
    """``digits`` significant digits (whole numbers from 1000 up); n/a for missing values."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:.0f}" if abs(value) >= 10 ** digits else f"{value:.{digits}g}"


def _get(run, *keys):
    value = run
    for key in keys:
        value = value.get(key) if isinstance(value, dict) else None
    return value


def _raw_scaled(*keys):
    """Column getter: the raw figure at ``keys`` and its ``_scaled`` sibling."""
    return lambda run: (_get(run, *keys), _get(run, *keys[:-1], keys[-1] + "_scaled"))


def _figures(*paths):
    return lambda run: tuple(_get(run, *path) for path in paths)


_COST = [("time s", _figures(("wall_time_s",)), "plain"),
         ("peak RSS MiB (+call)", _figures(("peak_rss_mib",), ("peak_rss_increase_mib",)), "memory")]
_STAT = ("metrics", "statistics")
_LOWPASS = _raw_scaled("metrics", "lowpass_relighting", "lowpass_rel_rmse")
COLUMNS = {
    ("pixel", "synthetic"): [
        ("diffuse RMSE", _raw_scaled("metrics", "maps", "diffuse_rmse"), "plain"),
        ("specular RMSE", _raw_scaled("metrics", "maps", "specular_rmse"), "plain"),
        ("roughness MAE", _figures(("metrics", "maps", "roughness_mae")), "plain"),
        ("normal ° mean / p95", _figures(("metrics", "maps", "normal_angle_mean_deg"),
                                         ("metrics", "maps", "normal_angle_p95_deg")), "plain"),
        ("relit rel. RMSE", _raw_scaled("metrics", "relighting", "relative_rmse"), "plain"),
        ("low-pass relit rel. RMSE", _LOWPASS, "plain"),
        ("flash re-render rel. RMSE", _raw_scaled("metrics", "input_rerender", "relative_rmse"), "plain"),
        ("relit / photo-as-albedo", _figures(("ratios", "relit_vs_photo_as_albedo")), "plain"),
        ("relit / best-homogeneous", _figures(("ratios", "relit_vs_best_homogeneous")), "plain"),
        ("normal ° / flat", _figures(("ratios", "normal_vs_flat")), "plain"),
        ("beats photo / homog. / flat", _figures(("ratios", "relit_vs_photo_as_albedo"),
                                                 ("ratios", "relit_vs_best_homogeneous"),
                                                 ("ratios", "normal_vs_flat")), "beats"),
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
        ("low-pass / photo-as-albedo", _figures(("ratios", "lowpass_vs_photo_as_albedo")), "plain"),
        ("low-pass / homog.", _figures(("ratios", "lowpass_vs_best_homogeneous")), "plain"),
        ("beats photo / homog.", _figures(("ratios", "lowpass_vs_photo_as_albedo"),
                                          ("ratios", "lowpass_vs_best_homogeneous")), "beats"),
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
    if style == "text":
        return " / ".join("n/a" if v is None else str(v) for v in values)
    return " / ".join(_num(v) for v in values)


def _table(columns, runs):
    """Markdown lines of a table of ``runs``, with a row of means when there are several."""
    header = ["input"] + [c[0] for c in columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    values = [[getter(run) for _, getter, _ in columns] for run in runs]
    for run, row in zip(runs, values):
        label = run["input"] + (f" ({run['size'][1]}x{run['size'][0]})" if run["source"] == "real" else "")
        lines.append("| " + " | ".join([label] + [_cell(v, c[2]) for v, c in zip(row, columns)]) + " |")
    if len(runs) > 1:
        means = []
        for index, (_, _, style) in enumerate(columns):
            if style == "text":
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


def markdown(report):
    """The markdown report (``bench.md``) of a :func:`tools.bench.run_bench` result."""
    s = report["settings"]
    runs_with_ratios = [run if ratios is None else {**run, "ratios": ratios}
                        for run, ratios in zip(report["runs"], baseline_ratios(report["runs"]))]
    lines = ["# Benchmark", "",
             f"Created {report['created']} on {report['machine']['platform']} ({report['machine']['cpus']} CPUs), "
             f"Python {report['machine']['python']}, numpy {report['machine']['numpy']}.", "",
             f"Synthetic: {len(s['materials'])} materials of `server.synth.standard_benchmark_set` at "
             f"{s['size'][1]}x{s['size'][0]} (width x height), default phone degradations, 4 held-out shots. "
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
             "(`server.metrics.lowpass_relighting_errors`). Ratios (synthetic): for pixel methods the scaled "
             "relighting error over that of photo-as-albedo and of best-homogeneous on the same input, and the "
             "mean normal error over that of flat normals; for tile methods the scaled low-pass relighting error "
             "over those of photo-as-albedo and best-homogeneous; below 1 (`yes`) the method beats that trivial "
             "answer, n/a where the baseline was not run. `flash`: the input flash of the re-rendering, the "
             "method's `fitted` one or the `nominal` one at the camera.", ""]
    for name, meta in report["methods"].items():
        runs = [r for r in runs_with_ratios if r["method"] == name]
        lines += [f"## {name}", "", f"{meta['kind']} method, takes {photo_words(meta['photos'])}: "
                  f"{meta['description']}.", ""]
        for source, title in (("synthetic", "Synthetic"), ("real", "Real (no ground truth)")):
            done = [r for r in runs if r["status"] == "ok" and r["source"] == source]
            if done:
                lines += [f"{title}:", ""] + _table(COLUMNS[meta["kind"], source], done) + [""]
        for r in runs:
            if r["status"] != "ok":
                lines.append(f"- **failed** on `{r['input']}`: {r['error']}")
        if not runs:
            lines.append("No input had the photos this method needs.")
        lines.append("")
    return "\n".join(lines)
