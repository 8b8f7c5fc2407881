"""The benchmark's judgement of a run: ratios to the trivial answers, the targets, the per-family summary.

Every figure here is a ratio of a run's error to a trivial answer's
(:data:`tools.bench.registry.BASELINES`) on the same synthetic input (case,
size and capture seed), below 1 where the run beats it:

- ``relit_vs_photo_as_albedo``, ``relit_vs_best_homogeneous`` (pixel
  methods): relighting relative RMSE after the radiance scale
  (``metrics.relighting.relative_rmse_scaled``) over :data:`PHOTO_BASELINE`'s
  and :data:`HOMOGENEOUS_BASELINE`'s;
- ``normal_vs_flat`` (pixel methods): mean normal angle error over that of
  flat normals (the first of :data:`FLAT_BASELINES` run on the input);
- ``lowpass_vs_photo_as_albedo``, ``lowpass_vs_best_homogeneous``,
  ``lowpass_vs_flash_crop_tile`` (every method): the low-passed relighting
  error after its radiance scale
  (``metrics.lowpass_relighting.lowpass_rel_rmse_scaled``, which compares
  tiles and aligned maps alike) over those of :data:`PHOTO_BASELINE`,
  :data:`HOMOGENEOUS_BASELINE` and :data:`CROP_BASELINE`;
- ``lpips_vs_best_homogeneous``, ``lpips_vs_flash_crop_tile`` and
  ``lpips_vs_best_trivial`` (every method): the LPIPS of the held-out
  renders (``metrics.lpips.lpips``) over that of each of
  :data:`TRIVIAL_BASELINES` and over the smaller of the two (None unless
  both ran).

A ratio is None where its baseline did not run (or failed) on that input.
The :data:`TARGETS` of the tile methods hold where a ratio is at most its limit.
:func:`target_summary` gathers them per method: per case (the mean over
capture seeds and the per-seed values) and per family (the material
function's family, ``SVBRDF.metadata["family"]``; the mean over its cases of
their means over seeds).
"""

from __future__ import annotations

import math

import numpy as np

PHOTO_BASELINE = "photo-as-albedo"
"""The "just use the photo" baseline."""
HOMOGENEOUS_BASELINE = "best-homogeneous"
"""The "one material everywhere" baseline."""
CROP_BASELINE = "flash-crop-tile"
"""The "a crop of the photo as the tile" baseline."""
TRIVIAL_BASELINES = (HOMOGENEOUS_BASELINE, CROP_BASELINE)
"""The trivial answers whose smaller LPIPS is the best trivial answer's."""
FLAT_BASELINES = ("photo-as-albedo", "flash-as-albedo", "best-homogeneous")
"""Baselines with flat normals: any of them gives the flat-normal error of an input."""
TARGETS = {"lowpass_vs_best_homogeneous": 0.8, "lpips_vs_best_trivial": 0.7}
"""The tile methods' goal, ratio name -> largest ratio that meets it: the low-pass relit error at most
0.8 x the best homogeneous material's, LPIPS at most 0.7 x the best trivial answer's."""
SUMMARY_FIGURES = {"lowpass": ("metrics", "lowpass_relighting", "lowpass_rel_rmse_scaled"),
                   "lpips": ("metrics", "lpips", "lpips"),
                   **{name: ("ratios", name) for name in TARGETS}}
"""Figures of :func:`target_summary`: name -> keys into a run record."""

_LOWPASS = ("metrics", "lowpass_relighting", "lowpass_rel_rmse_scaled")
_LPIPS = ("metrics", "lpips", "lpips")
_RELIT = ("metrics", "relighting", "relative_rmse_scaled")
_NORMAL = ("metrics", "maps", "normal_angle_mean_deg")


def lookup(record, *keys):
    """``record[k0][k1]...``, None where a level is missing or not a dict."""
    value = record
    for key in keys:
        value = value.get(key) if isinstance(value, dict) else None
    return value


def input_key(run):
    """What makes two runs' inputs the same: (input name, size, capture seed)."""
    return run["input"], tuple(run.get("size") or ()), run.get("seed", 0)


def _finite(value):
    return value is not None and math.isfinite(value)


def _ratio(value, reference):
    if not _finite(value) or not _finite(reference) or not reference > 0:
        return None
    return value / reference


def baseline_ratios(runs):
    """Each run's errors over the trivial answers' on the same input (module notes).

    Parameters
    ----------
    runs : list of dict
        Run records of :func:`tools.bench.run_bench`.

    Returns
    -------
    list of dict or None
        One entry per run, None for runs that are not successful runs on synthetic inputs.
    """
    done = {}
    for run in runs:
        if run.get("status") == "ok" and run.get("source") == "synthetic":
            done.setdefault(input_key(run), {})[run["method"]] = run

    out = []
    for run in runs:
        same = done.get(input_key(run), {})
        if same.get(run["method"]) is not run:
            out.append(None)
            continue

        def over(keys, baseline):
            return _ratio(lookup(run, *keys), lookup(same[baseline], *keys) if baseline in same else None)

        trivial = [lookup(same[name], *_LPIPS) if name in same else None for name in TRIVIAL_BASELINES]
        ratios = {}
        if run.get("kind", "pixel") == "pixel":
            flat = next((lookup(same[n], *_NORMAL) for n in FLAT_BASELINES
                         if n in same and lookup(same[n], *_NORMAL) is not None), None)
            ratios.update(relit_vs_photo_as_albedo=over(_RELIT, PHOTO_BASELINE),
                          relit_vs_best_homogeneous=over(_RELIT, HOMOGENEOUS_BASELINE),
                          normal_vs_flat=_ratio(lookup(run, *_NORMAL), flat))
        ratios.update(lowpass_vs_photo_as_albedo=over(_LOWPASS, PHOTO_BASELINE),
                      lowpass_vs_best_homogeneous=over(_LOWPASS, HOMOGENEOUS_BASELINE),
                      lowpass_vs_flash_crop_tile=over(_LOWPASS, CROP_BASELINE),
                      lpips_vs_best_homogeneous=over(_LPIPS, HOMOGENEOUS_BASELINE),
                      lpips_vs_flash_crop_tile=over(_LPIPS, CROP_BASELINE),
                      lpips_vs_best_trivial=_ratio(lookup(run, *_LPIPS), min(trivial) if all(
                          _finite(v) for v in trivial) else None))
        out.append(ratios)
    return out


def targets(ratios):
    """Whether each of :data:`TARGETS` holds for a run's ``ratios``: name -> bool, None where the ratio is None."""
    return {name: None if ratios.get(name) is None else bool(ratios[name] <= limit)
            for name, limit in TARGETS.items()}


def judged(runs):
    """Copies of ``runs`` with ``ratios`` (:func:`baseline_ratios`) and ``targets`` (:func:`targets`) where they apply."""
    out = []
    for run, ratios in zip(runs, baseline_ratios(runs)):
        out.append(run if ratios is None else {**run, "ratios": ratios, "targets": targets(ratios)})
    return out


def _mean(values):
    values = [v for v in values if _finite(v)]
    return float(np.mean(values)) if values else None


def target_summary(runs):
    """The targets per method, per case and per family, over capture seeds (module notes).

    Parameters
    ----------
    runs : list of dict
        Run records with their ``ratios`` (:func:`judged`).

    Returns
    -------
    dict
        ``targets`` (:data:`TARGETS`) and ``methods``: method name ->
        ``{"cases": {case: entry}, "families": {family: entry}}``. A case
        entry has ``family``, ``seeds`` (the capture seeds run), ``per_seed``
        (figure name of :data:`SUMMARY_FIGURES` -> one value per seed),
        ``mean`` (figure -> mean over seeds), ``holds`` (target -> whether
        the mean meets it) and ``seeds_holding`` (target -> how many seeds
        meet it). A family entry has ``cases``, ``runs``, ``mean`` (the mean
        over its cases of their means), ``holds`` and ``runs_holding``.
        Methods, cases and families are in the order first run.
    """
    methods = {}
    for run in runs:
        if run.get("status") == "ok" and run.get("source") == "synthetic" and "ratios" in run:
            cases = methods.setdefault(run["method"], {})
            cases.setdefault(run["input"], []).append(run)
    summary = {}
    for method, cases in methods.items():
        case_entries, families = {}, {}
        for case, case_runs in cases.items():
            values = {name: [lookup(r, *keys) for r in case_runs] for name, keys in SUMMARY_FIGURES.items()}
            mean = {name: _mean(v) for name, v in values.items()}
            family = case_runs[0].get("family") or "n/a"
            case_entries[case] = {
                "family": family, "seeds": [r.get("seed", 0) for r in case_runs], "per_seed": values, "mean": mean,
                "holds": targets(mean),
                "seeds_holding": {name: sum(bool((r.get("targets") or {}).get(name)) for r in case_runs)
                                  for name in TARGETS}}
            families.setdefault(family, []).append(case)
        family_entries = {}
        for family, names in families.items():
            entries = [case_entries[name] for name in names]
            mean = {name: _mean([e["mean"][name] for e in entries]) for name in SUMMARY_FIGURES}
            family_entries[family] = {
                "cases": names, "runs": sum(len(e["seeds"]) for e in entries), "mean": mean,
                "holds": targets(mean),
                "runs_holding": {name: sum(e["seeds_holding"][name] for e in entries) for name in TARGETS}}
        summary[method] = {"cases": case_entries, "families": family_entries}
    return {"targets": dict(TARGETS), "methods": summary}
