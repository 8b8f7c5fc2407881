"""Round-trip benchmark of the rig: simulate a non-stationary sample, solve, compare with the truth.

``svbrdf rig bench`` runs :func:`round_trip` and writes, into its output folder:

- ``bench.json``: settings, timings (simulation, solve by level and stage) and the figures;
- ``bench.md``: the same as a table;
- ``maps/*.png``: colour-coded error maps (:func:`server.metrics.error_image`, fixed scales
  :data:`ERROR_MAP_VMAX`) and the true / estimated maps side by side.

Figures: :func:`server.metrics.map_errors` over all texels; roughness MAE where the
specular is not negligible (:data:`SPECULAR_VISIBLE`: the true specular share of
the texel's DC measurement is at least 10%); and :func:`server.metrics.relighting_errors`
under :func:`unseen_lights`, point lights and views the rig never showed.
"""

from __future__ import annotations

import json
import os
import pathlib
import platform
import time

import cv2
import numpy as np
from PIL import Image

from server.metrics import error_image, error_maps, map_errors, relighting_errors
from server.material import PointLight

from . import model
from ._samples import SAMPLES
from .data import Measurements
from .method import Session, fit, load_session
from .patterns import FREQUENCIES
from .rig import default_rig, sample_points
from .simulate import capture, simulate
from .solve import from_svbrdf

ERROR_MAP_VMAX = {"diffuse": 0.1, "specular": 0.1, "roughness": 0.2, "normal_angle_deg": 10.0, "relighting": 0.05}
"""Top of the colour scale of each error map (map units; degrees; radiance)."""

SPECULAR_VISIBLE = 0.10
"""A texel's specular counts as not negligible where it makes at least this share of its true DC signal."""

NOISE = {"read_noise": 2.5e-4, "shot_noise": 2.5e-5, "ambient": 0.01}
"""Default photo noise: a 40k-electron sensor exposed so that white is about 1, ~10 e- read noise."""


def unseen_lights(*, distance=0.5, intensity=0.25):
    """Eight (eye, PointLight) pairs: head-on and oblique views under lights at 25-65 degrees elevation."""
    pairs = []
    for k, (elev, azim) in enumerate([(25, 0), (40, 60), (55, 130), (65, 200), (30, 250), (45, 300), (60, 20),
                                      (35, 160)]):
        e, a = np.radians(elev), np.radians(azim)
        light = PointLight((distance * np.cos(e) * np.cos(a), distance * np.cos(e) * np.sin(a), distance * np.sin(e)),
                           intensity)
        eye = (0.0, 0.0, 0.5) if k % 2 == 0 else (0.3 * np.cos(a + 2.5), 0.3 * np.sin(a + 2.5), 0.4)
        pairs.append((np.array(eye), light))
    return pairs


def round_trip(*, size=256, sample="mix", seed=1, sample_size_m=0.05, noise=None, simulate_size=None,
               solve_options=None, out=None, measurements=None):
    """Simulate, solve and score one sample; optionally write the report into ``out``.

    Parameters
    ----------
    size : int
        Texels per side.
    sample : str
        A key of :data:`~server.fourier.SAMPLES`.
    seed : int
        Seeds the sample and the noise.
    sample_size_m : float
        Width of the texel grid on the rig (metres).
    noise : dict, optional
        :func:`~server.fourier.simulate.capture` noise settings; default :data:`NOISE`; zero
        ``read_noise`` and ``shot_noise`` give noise-free measurements (sigma 1e-4 of the DC level).
    simulate_size : int, optional
        Simulate at this size and upsample (bilinear) the noise-free measurements and the true maps
        to ``size`` before the noise: a large solve at a fraction of the simulator's time (timing runs;
        the figures are then those of the upsampled truth).
    solve_options : dict, optional
        The method's options (:data:`server.fourier.options.OPTIONS`): the solve runs through the
        method's entry point (:func:`server.fourier.method.load_session` and ``fit``), as
        :func:`server.reconstruct.reconstruct` runs it.
    out : str or Path, optional
        Report folder.
    measurements : str or Path, optional
        A measurement file to reuse (written there when missing).

    Returns
    -------
    dict
        The report (what ``bench.json`` holds); ``stages`` is the per-stage time split
        (:func:`stage_split`).
    """
    if sample not in SAMPLES:
        raise ValueError(f"sample must be one of {sorted(SAMPLES)}, got {sample!r}")
    source = size if simulate_size is None else int(simulate_size)
    if not 8 <= source <= size:
        raise ValueError(f"simulate_size must be between 8 and size ({size}), got {simulate_size!r}")
    rig = default_rig()
    truth = SAMPLES[sample]((source, source), rng=seed)
    points = sample_points((size, size), sample_size_m)
    noise = dict(NOISE if noise is None else noise)
    t0 = time.perf_counter()
    cached = measurements is not None and pathlib.Path(measurements).is_file()
    if cached:
        meas = Measurements.load(measurements)
    else:
        z, dc = simulate(truth, rig, sample_points((source, source), sample_size_m))
        if source != size:
            z, dc = _resize(z.real, size) + 1j * _resize(z.imag, size), _resize(dc, size)
        noisy, sigma, valid = capture(z, dc, rng=seed, **noise)
        if not noise.get("read_noise") and not noise.get("shot_noise"):
            sigma = np.full(sigma.shape, max(1e-4 * float(np.mean(dc)), 1e-12), np.float32)
        meas = Measurements(noisy, FREQUENCIES, points, sigma, valid)
        if measurements is not None:
            meas.save(measurements)
    if source != size:
        normal = _resize(truth.normal, size)
        truth = truth.replace(diffuse=_resize(truth.diffuse, size), specular=_resize(truth.specular, size),
                              roughness=_resize(truth.roughness, size),
                              normal=normal / np.linalg.norm(normal, axis=-1, keepdims=True))
    sim_s = time.perf_counter() - t0
    cpu0 = time.process_time()
    session, _ = load_session(Session(meas, rig, sample))
    result = fit(session, **(solve_options or {}))
    solve_cpu = time.process_time() - cpu0
    est = result.svbrdf
    geometries = unseen_lights()
    figures = _figures(est, truth, points, geometries)
    visible = specular_visible(truth, rig, points)
    figures["specular_visible_fraction"] = float(visible.mean())
    if visible.any():
        figures["roughness_mae_specular_visible"] = float(np.mean(np.abs(est.roughness - truth.roughness)[visible]))
    figures["trivial"] = {name: _figures(answer, truth, points, geometries, relative=False)
                          for name, answer in trivial_answers(est).items()}
    if sample == "mix":
        rows, cols = truth.shape
        regions = {"label": (slice(0, rows // 2), slice(0, cols // 2)),
                   "tape": (slice(0, rows // 2), slice(cols // 2, cols)), "foil": (slice(rows // 2, rows), slice(None))}
        figures["regions"] = {}
        for name, (rs, cs) in regions.items():
            errs = map_errors(est.crop(rs, cs), truth.crop(rs, cs))
            rel = relighting_errors(est.crop(rs, cs), truth.crop(rs, cs), points[rs, cs], geometries)
            figures["regions"][name] = {"diffuse_rmse": errs["diffuse_rmse"], "specular_rmse": errs["specular_rmse"],
                                        "roughness_mae": errs["roughness_mae"],
                                        "normal_angle_mean_deg": errs["normal_angle_mean_deg"],
                                        "relighting_rmse": rel["rmse"], "relighting_relative_rmse": rel["relative_rmse"]}
    confidence = result.extra_images["confidence"]
    figures["confidence_mean"] = float(confidence.mean())
    report = {"sample": sample, "size": size, "simulate_size": source, "seed": seed, "noise": noise,
              "rig": rig.to_dict(), "simulation_s": None if cached else sim_s, "solve_s": result.info["time_s"],
              "solve_cpu_s": solve_cpu, "load_average": list(os.getloadavg()),
              "status": result.info["status"], "message": result.info["message"], "figures": figures,
              "solve": result.info, "machine": {"python": platform.python_version(), "cpu": platform.processor(),
                                                "cores": os.cpu_count()}}
    export_s = None
    if out is not None:
        from server.export import export_result

        t_export = time.perf_counter()
        export_result(result.svbrdf, pathlib.Path(out) / "result", formats=("png16",),
                      extra_images=result.extra_images,
                      manifest_extra={"method": {"name": "fourier", "status": result.info["status"],
                                                 "message": result.info["message"]},
                                      "capture": {"rig": rig.to_dict()}})
        export_s = time.perf_counter() - t_export
    report["stages"] = stage_split(result.info, export_s=export_s)
    if out is not None:
        write_report(report, result, truth, points, geometries, out)
    return report


def _figures(est, truth, points, geometries, *, relative=True):
    """Map errors and relighting errors (``relighting_*``) of an estimate."""
    figures = map_errors(est, truth)
    relight = relighting_errors(est, truth, points, geometries)
    figures.update({f"relighting_{k}": v for k, v in relight.items()})
    return figures


def trivial_answers(estimate):
    """Two answers that need no per-texel normals or reflectance, to score the solve against.

    ``flat_normals``: the estimate with every normal straight up; ``homogeneous``: one material,
    the mean of the estimate's maps (the mean normal, renormalised), everywhere.
    """
    flat = np.zeros(estimate.normal.shape, np.float32)
    flat[..., 2] = 1.0
    mean_normal = estimate.normal.reshape(-1, 3).mean(0)
    homogeneous = estimate.replace(
        diffuse=np.broadcast_to(estimate.diffuse.reshape(-1, 3).mean(0), estimate.diffuse.shape).copy(),
        specular=np.broadcast_to(estimate.specular.reshape(-1, 3).mean(0), estimate.specular.shape).copy(),
        roughness=np.full(estimate.roughness.shape, float(estimate.roughness.mean()), np.float32),
        normal=np.broadcast_to(mean_normal / np.linalg.norm(mean_normal), estimate.normal.shape).copy())
    return {"flat_normals": estimate.replace(normal=flat), "homogeneous": homogeneous}


def stage_split(info, *, export_s=None):
    """Wall seconds by stage of a solve's ``info``: prepare, each level (start, LM), covariance, export.

    Returns
    -------
    list of (str, float)
        ``("prepare", s)`` summed over the levels (model precomputation, weights, priors), then per
        level ``("level HxW: start", s)`` (initial grid search or guided upsampling),
        ``("level HxW: LM", s)`` (its frequency stages) and ``("level HxW: restarts", s)`` (the
        outliers' grid search and rerun, :func:`server.fourier.solve.solve`),
        ``("covariance and confidence", s)``,
        ``("export", s)`` when given, and ``("total solve", s)``.
    """
    rows = [("prepare", sum(lv["prepare_s"] for lv in info["levels"]))]
    for lv in info["levels"]:
        name = f"level {lv['shape'][0]}x{lv['shape'][1]}"
        rows += [(f"{name}: start", lv["init_s"]), (f"{name}: LM", sum(st["time_s"] for st in lv["stages"])),
                 (f"{name}: restarts", lv["restart_s"])]
    rows.append(("covariance and confidence", info["confidence_s"]))
    if export_s is not None:
        rows.append(("export", export_s))
    rows.append(("total solve", info["time_s"]))
    return rows


def _resize(arr, size):
    """Bilinear resize of (H, W, ...) to (size, size, ...)."""
    flat = np.asarray(arr, np.float64).reshape(arr.shape[0], arr.shape[1], -1)
    out = np.stack([cv2.resize(np.ascontiguousarray(flat[..., k]), (size, size), interpolation=cv2.INTER_LINEAR)
                    for k in range(flat.shape[-1])], axis=-1)
    return out.reshape((size, size) + arr.shape[2:])


def specular_visible(truth, rig, points):
    """(H, W) bool: where the true specular makes >= :data:`SPECULAR_VISIBLE` of the true DC signal."""
    dc = FREQUENCIES[:1]
    prep = model.prepare(rig, points, dc)
    u = from_svbrdf(truth).reshape(-1, len(model.PARAMS))
    total = np.abs(model.predict(prep, u)[:, 0]).mean(-1)
    u[:, model.DIFFUSE] = 0.0
    spec = np.abs(model.predict(prep, u)[:, 0]).mean(-1)
    return (spec >= SPECULAR_VISIBLE * np.maximum(total, 1e-30)).reshape(truth.shape)


def write_report(report, result, truth, points, geometries, out):
    """Write bench.json, bench.md and the map images into ``out``."""
    out = pathlib.Path(out)
    (out / "maps").mkdir(parents=True, exist_ok=True)
    maps = error_maps(result.svbrdf, truth, points=points, geometries=geometries)
    for name, err in maps.items():
        Image.fromarray(error_image(err, vmax=ERROR_MAP_VMAX.get(name))).save(out / "maps" / f"error_{name}.png")
    Image.fromarray(np.clip(result.extra_images["confidence"] * 255, 0, 255).astype(np.uint8)).save(out / "maps" / "confidence.png")
    for name in ("diffuse", "specular", "roughness", "normal"):
        pair = [_visual(getattr(m, name), name) for m in (truth, result.svbrdf)]
        Image.fromarray(np.concatenate(pair, axis=1)).save(out / "maps" / f"{name}_truth_vs_estimate.png")
    (out / "bench.json").write_text(json.dumps(report, indent=2, default=_json_default))
    f = report["figures"]
    rows = [("normal angle, mean (deg)", f["normal_angle_mean_deg"], "< 3"),
            ("normal angle, p95 (deg)", f["normal_angle_p95_deg"], ""),
            ("diffuse RMSE", f["diffuse_rmse"], "< 0.03"),
            ("specular RMSE", f["specular_rmse"], ""),
            ("roughness MAE (all texels)", f["roughness_mae"], ""),
            ("roughness MAE (specular visible)", f.get("roughness_mae_specular_visible", float("nan")), "< 0.08"),
            ("relighting RMSE (unseen lights)", f["relighting_rmse"], ""),
            ("relighting relative RMSE", f.get("relighting_relative_rmse", float("nan")), ""),
            ("mean confidence", f["confidence_mean"], "")]
    lines = [f"# Rig round trip: {report['sample']} {report['size']}x{report['size']}", "",
             f"simulation {report['simulation_s'] or 0:.0f} s, solve {report['solve_s']:.0f} s wall, "
             f"{report['solve_cpu_s']:.0f} s CPU (load average {report['load_average'][0]:.1f}), "
             f"status {report['status']} ({report['message']})", "", "| figure | value | goal |", "|---|---|---|"]
    lines += [f"| {name} | {value:.4g} | {goal} |" for name, value, goal in rows]
    lines += ["", "| trivial answer | normal angle, mean (deg) | diffuse RMSE | relighting RMSE |", "|---|---|---|---|"]
    lines += [f"| {name} | {t['normal_angle_mean_deg']:.2f} | {t['diffuse_rmse']:.4f} | {t['relighting_rmse']:.4f} |"
              for name, t in f["trivial"].items()]
    lines += ["", "| stage | wall (s) |", "|---|---|"] + [f"| {name} | {sec:.1f} |" for name, sec in report["stages"]]
    if "regions" in f:
        lines += ["", "| region | diffuse RMSE | specular RMSE | roughness MAE | normal (deg) | relighting RMSE | relative |",
                  "|---|---|---|---|---|---|---|"]
        lines += [f"| {name} | {r['diffuse_rmse']:.4f} | {r['specular_rmse']:.4f} | {r['roughness_mae']:.4f} | "
                  f"{r['normal_angle_mean_deg']:.2f} | {r['relighting_rmse']:.4f} | {r['relighting_relative_rmse']:.3f} |"
                  for name, r in f["regions"].items()]
    (out / "bench.md").write_text("\n".join(lines) + "\n")


def _visual(arr, name):
    from server.capture import linear_to_srgb

    a = np.asarray(arr, np.float64)
    if name == "normal":
        a = 0.5 * (a + 1)
    elif name in ("diffuse", "specular"):
        a = linear_to_srgb(np.clip(a, 0, 1))
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, -1)
    return np.clip(np.round(a * 255), 0, 255).astype(np.uint8)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
