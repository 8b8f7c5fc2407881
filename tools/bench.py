#!/usr/bin/env python
"""The benchmark runner: every registered method on synthetic and real captures.

Run ``python tools/bench.py --help``. Outputs, in ``--out`` (default ``bench_out/``):

- ``bench.json``: settings, machine, the method registry and one record per
  (method, input) run: wall time, memory, the method's own ``info``, and the
  quality figures of :mod:`server.metrics`;
- ``bench.md``: one markdown table per method and input family;
- ``maps/<method>/<input>/*.png``: colour-coded error maps of pixel methods
  (:func:`server.metrics.error_image`, fixed scales in :data:`ERROR_MAP_VMAX`),
  after the fitted albedo and radiance scales: ``diffuse``, ``specular``,
  ``roughness``, ``normal_angle_deg``, ``anisotropy``, ``relighting`` (held-out
  shots) and ``input_rerender`` (the flash photo; also for real inputs);
- ``captures/<case>_<rows>x<cols>/``: the synthetic captures
  (:func:`server.synth.write_capture`), generated once and reused.

Inputs
------
*Synthetic*: every case of :func:`server.synth.standard_benchmark_set` (fixed
materials and seeds) at ``--size WIDTHxHEIGHT`` (as everywhere on the command line,
:func:`server.cli.parse_size`; the Python API takes ``size`` as (rows, cols)),
captured by :func:`server.synth.synth_capture`
with its default phone degradations and seeded by the case. Methods get the
photo files decoded by :func:`server.capture.load_photo`, exactly as an upload.
*Real*: ``../shared/data/real/`` beside the repository: ``flash_single/*.png``
(flash only, already linear, about 45 degrees field of view) and
``flash_pair_towel`` (``point.jpg`` flash, ``ambient.jpg`` no-flash, sRGB).
A method runs on every input that has the photos it ``needs``.

Figures
-------
Pixel methods on synthetic inputs: :func:`server.metrics.map_errors`,
:func:`server.metrics.relighting_errors` and :func:`server.metrics.statistics_errors`
under the capture's held-out shots (``SynthCapture.heldout``,
:func:`server.synth.heldout_geometry`), and ``input_rerender``: the
:func:`server.metrics.radiance_errors` of the result rendered under the input
flash against the flash photo, over the pixels no channel of which is clipped
(>= 0.99). Tile methods: :func:`server.metrics.statistics_errors`, and
``input_rerender`` as :func:`server.metrics.image_statistics_errors` of the tile
repeated over the photo and rendered under the flash, against the photo.
Real inputs have no ground truth, so only ``input_rerender`` is reported.
Photos are auto-exposed and flash power is unknown, so albedos are relative;
the ``*_scaled`` figures (after the least-squares global scale) are the ones
to compare, the raw ones are kept beside them.

Time and memory
---------------
Each run happens in a fresh child process (``multiprocessing`` "spawn"): the
method is imported and its inputs unpickled there, then ``wall_time_s`` is
the wall-clock time of the method call alone (``time.perf_counter``; a
method's lazy set-up such as loading a network counts). ``peak_rss_mib`` is
the child's peak resident set size during the call (Linux: the peak is reset
through ``/proc/self/clear_refs`` just before the call and read from
``VmHWM`` after it; elsewhere ``ru_maxrss``, which also covers the imports),
and ``peak_rss_increase_mib`` is that minus the resident size just before the
call: the memory the method itself needed, native (numpy, OpenCV,
onnxruntime) allocations included, which tracemalloc would miss.

Plugging in a method
--------------------
Add one entry to :data:`METHODS`: a :class:`Method` whose ``run`` takes an
:class:`Inputs` and returns an ``SVBRDF`` or ``(SVBRDF, info)`` (``info`` a
JSON-serialisable dict), declaring its ``kind`` ("pixel": maps aligned with
the flash photo, same size; "tile": a stationary tile of any size) and the
photos it ``needs`` ("flash", "noflash"). ``run`` must be importable by the
child process (a module-level function).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import multiprocessing
import os
import platform
import resource
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Callable

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:                  # run as a script from anywhere
    sys.path.insert(0, str(REPO))

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from server import metrics  # noqa: E402
from server.capture import AlignmentError, Photo, align_pair, focal_px, load_photo  # noqa: E402
from server.cli import parse_size  # noqa: E402
from server.material import SVBRDF, Camera, PointLight, flash_light, render  # noqa: E402
from server.synth import read_capture, standard_benchmark_set, synth_capture, write_capture  # noqa: E402
from server.twoshot import bench_run as twoshot_run  # noqa: E402
from server.oneshot import bench_run as oneshot_run  # noqa: E402

DEFAULT_OUT = Path("bench_out")
DEFAULT_SIZE = (768, 1024)
"""(rows, cols) of the synthetic captures: the reference size of the standard set."""
DEFAULT_REAL = REPO.parent / "shared" / "data" / "real"
QUICK_SIZE = (96, 128)
"""Smallest size at which server.capture.align_pair aligns most synthetic pairs."""
QUICK_MATERIALS = ("plastic_red", "fabric_red_plain")
QUICK_REAL_MAX_SIDE = 128
FLASH_SINGLE_FOV_DEG = 45.0
"""Field of view of the flash_single photos (their README: about 45 degrees)."""
CLIPPED = 0.99
"""Photo values at or above this are treated as clipped."""
ERROR_MAP_VMAX = {"diffuse": 0.25, "specular": 0.25, "roughness": 0.5, "normal_angle_deg": 30.0,
                  "anisotropy": 0.5}
"""Top of the colour scale of each error map; relighting and re-rendering maps
use the mean true (or photo) radiance, i.e. 100% relative error."""
KINDS = ("pixel", "tile")
PHOTOS = ("flash", "noflash")


@dataclasses.dataclass(frozen=True)
class Inputs:
    """What a method gets.

    Attributes
    ----------
    name : str
        Input name, e.g. ``"plastic_red"`` or ``"real/flash_pair_towel"``.
    camera : Camera
        The capture camera (for synthetic inputs, the true one).
    flash_light : PointLight
        The flash at its nominal intensity (1; the photo's exposure is unknown).
    flash, noflash : Photo or None
        The decoded photos; None where the input has no such photo.
    """

    name: str
    camera: Camera
    flash_light: PointLight
    flash: Photo | None
    noflash: Photo | None = None

    @property
    def available(self):
        """The photos this input has, as a frozenset of names."""
        return frozenset(name for name in PHOTOS if getattr(self, name) is not None)


@dataclasses.dataclass(frozen=True)
class Method:
    """A registered reconstruction method (see the module docstring)."""

    run: Callable
    kind: str
    needs: tuple
    description: str

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if not self.needs or set(self.needs) - set(PHOTOS):
            raise ValueError(f"needs must be a non-empty subset of {PHOTOS}, got {self.needs!r}")


# --- baselines ------------------------------------------------------------------------------

BASELINE_SPECULAR = 0.04
BASELINE_ROUGHNESS = 0.5


def _flash_shading(inputs):
    """Flash renderings of the baseline's constant specular alone and of a unit diffuse albedo alone.

    The renderer is affine in the diffuse albedo, so a baseline with diffuse D
    renders as ``specular + D * unit_diffuse`` under the flash.
    """
    camera = inputs.camera
    points, eye = camera.surface_points(), camera.position
    base = SVBRDF.constant((camera.height, camera.width), diffuse=0.0, specular=BASELINE_SPECULAR,
                           roughness=BASELINE_ROUGHNESS)
    specular = render(base, points, eye, inputs.flash_light)
    unit_diffuse = render(base.replace(diffuse=np.ones_like(base.diffuse)), points, eye, inputs.flash_light) - specular
    return base, specular, unit_diffuse


def _plausible_albedo(diffuse):
    """Scale a diffuse estimate down so that its 99.5th percentile is at most 1, then clip to [0, 1].

    With a nominal flash intensity and an auto-exposed photo the raw estimate
    has an arbitrary scale; this keeps the texture instead of clipping it.
    Returns the albedo and the factor applied.
    """
    top = float(np.percentile(diffuse, 99.5))
    factor = 1.0 / top if top > 1.0 else 1.0
    return np.clip(diffuse * factor, 0.0, 1.0), factor


def photo_as_albedo(inputs):
    """Baseline: the aligned no-flash photo as the diffuse albedo.

    The no-flash photo is aligned to the flash photo (:func:`server.capture.align_pair`;
    where that fails, a same-size photo is used unaligned and ``info`` says so)
    and scaled by the single factor s that best explains the flash photo
    (least squares over its unclipped, covered pixels) with constant specular
    F0 0.04, roughness 0.5 and flat normals; ``s * guide`` is brought to a
    plausible albedo scale (:func:`_plausible_albedo`), uncovered pixels get
    the mean. This is the "just use the photo" approach a real method must beat.
    """
    flash = inputs.flash.linear
    try:
        alignment = align_pair(inputs.flash, inputs.noflash)
        guide, covered = alignment.warped.astype(np.float64), alignment.mask
        report = {"method": alignment.method, "n_inliers": alignment.n_inliers,
                  "residual_px": alignment.residual_px, "correlation": alignment.correlation,
                  "overlap": alignment.overlap}
    except AlignmentError as exc:
        if inputs.noflash.linear.shape != flash.shape:
            raise
        guide, covered = np.asarray(inputs.noflash.linear, np.float64), np.ones(flash.shape[:2], bool)
        report = {"method": "none (unaligned photo used)", "error": str(exc)}
    base, specular, unit_diffuse = _flash_shading(inputs)
    valid = covered & np.all(flash < CLIPPED, axis=-1)
    shading = guide * unit_diffuse
    scale = float(np.sum(shading[valid] * (flash - specular)[valid]) / max(np.sum(shading[valid] ** 2), 1e-30))
    diffuse, factor = _plausible_albedo(scale * guide)
    diffuse[~covered] = diffuse[covered].mean(axis=0)
    info = {"guide_scale": scale, "albedo_normalisation": factor, "alignment": report}
    return base.replace(diffuse=diffuse, metadata={"method": "photo-as-albedo"}), info


def flash_as_albedo(inputs):
    """Baseline: the flash photo with its shading divided out, as the diffuse albedo.

    ``(flash - S) / U`` at a plausible albedo scale (:func:`_plausible_albedo`),
    with S the flash rendering of a constant specular F0 0.04, roughness 0.5,
    flat normals, and U that of a unit diffuse albedo: the highlight and any
    shading stay baked in.
    """
    base, specular, unit_diffuse = _flash_shading(inputs)
    flash = inputs.flash.linear
    diffuse = np.where(unit_diffuse > 0, (flash - specular) / np.maximum(unit_diffuse, 1e-12), 0.0)
    diffuse, factor = _plausible_albedo(np.maximum(diffuse, 0.0))
    info = {"albedo_normalisation": factor, "clipped_fraction": float(np.mean(np.any(flash >= CLIPPED, axis=-1)))}
    return base.replace(diffuse=diffuse, metadata={"method": "flash-as-albedo"}), info


def flash_crop_tile(inputs):
    """Tile baseline: the centred square crop (half the short side) of :func:`flash_as_albedo`."""
    maps, info = flash_as_albedo(inputs)
    rows, cols = maps.shape
    side = max(min(rows, cols) // 2, 1)
    top, left = (rows - side) // 2, (cols - side) // 2
    tile = maps.crop(slice(top, top + side), slice(left, left + side))
    return tile.replace(metadata={"method": "flash-crop-tile"}), info


METHODS = {
    "photo-as-albedo": Method(photo_as_albedo, "pixel", ("flash", "noflash"),
                              "aligned no-flash photo, scaled to explain the flash photo, as diffuse; "
                              "specular 0.04, roughness 0.5, flat normals"),
    "flash-as-albedo": Method(flash_as_albedo, "pixel", ("flash",),
                              "flash photo divided by the flash shading as diffuse; "
                              "specular 0.04, roughness 0.5, flat normals"),
    "flash-crop-tile": Method(flash_crop_tile, "tile", ("flash",),
                              "centre crop of flash-as-albedo as the tile"),
    "twoshot": Method(twoshot_run, "pixel", ("flash", "noflash"), "two-shot capture (server.twoshot), default settings"),
    "twoshot-norefine": Method(lambda inputs: twoshot_run(inputs, refine=False), "pixel", ("flash", "noflash"), "two-shot without the Heeger-Bergen refinement"),
    "twoshot-nopriors": Method(lambda inputs: twoshot_run(inputs, priors=0.0), "pixel", ("flash", "noflash"), "two-shot without priors (data term only)"),
    "oneshot": Method(oneshot_run, "tile", ("flash",), "one-shot capture (server.oneshot), default settings"),
    "oneshot-noprior": Method(lambda inputs: oneshot_run(inputs, prior_weight=0.0), "tile", ("flash",), "one-shot without the stationarity prior"),
    "oneshot-noprecond": Method(lambda inputs: oneshot_run(inputs, preconditioner="none"), "tile", ("flash",), "one-shot with pixel variables (no preconditioner)"),
    "oneshot-pyramid": Method(lambda inputs: oneshot_run(inputs, preconditioner="pyramid"), "tile", ("flash",), "one-shot with a Laplacian-pyramid preconditioner"),
    "oneshot-spectrum": Method(lambda inputs: oneshot_run(inputs, descriptor="spectrum"), "tile", ("flash",), "one-shot with a power-spectrum descriptor in place of VGG"),
}
"""The registry: method name -> :class:`Method`. Later methods add one line each."""


# --- inputs -----------------------------------------------------------------------------------

def synthetic_inputs(out, size, names=None):
    """The synthetic cases at ``size``: a list of ``(Inputs, SynthCapture)``, cached under ``out/captures``.

    A cached capture is reused when its key (case, parameters, seed, size) matches.
    """
    cases = standard_benchmark_set(size)
    if names is not None:
        known = {case.name for case in cases}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ValueError(f"unknown materials {unknown}; known: {sorted(known)}")
        cases = [case for case in cases if case.name in names]
    result = []
    for case in cases:
        folder = Path(out) / "captures" / f"{case.name}_{size[0]}x{size[1]}"
        key = _jsonable({"case": case.name, "params": case.params, "seed": case.seed, "size": list(size)})
        key_file = folder / "bench_key.json"
        if key_file.is_file() and json.loads(key_file.read_text()) == key:
            capture = read_capture(folder)
        else:
            material = case.material_fn(tuple(size), rng=case.seed, **case.params)
            capture = synth_capture(material, rng=case.seed)
            write_capture(capture, folder)
            key_file.write_text(json.dumps(key))
        colorspace = "srgb" if capture.degradations.srgb else "linear"
        ext = capture.degradations.extension
        photos = {name: load_photo(capture.files[name + ext], colorspace=colorspace, name=name + ext)
                  for name in PHOTOS}
        result.append((Inputs(case.name, capture.camera, capture.flash_light, **photos), capture))
    return result


def real_inputs(root, *, limit=None, max_side=None):
    """Inputs from ``root`` (``shared/data/real``): flash_single photos and the towel pair.

    ``limit`` keeps the first photos of each folder; ``max_side`` downscales
    photos whose long side is larger (area averaging), the camera with them.
    """
    root = Path(root)
    found = []
    single = sorted((root / "flash_single").glob("*.png"))[:limit]
    for path in single:
        photo = _downscaled(load_photo(path, colorspace="linear"), max_side)
        camera = Camera.from_fov(photo.width, photo.height, FLASH_SINGLE_FOV_DEG)
        found.append(Inputs(f"real/flash_single/{path.stem}", camera, flash_light(camera), photo))
    pair = root / "flash_pair_towel"
    if (pair / "point.jpg").is_file() and (pair / "ambient.jpg").is_file():
        flash = _downscaled(load_photo(pair / "point.jpg"), max_side)
        noflash = _downscaled(load_photo(pair / "ambient.jpg"), max_side)
        camera = Camera(flash.width, flash.height, focal_px(flash).px)
        found.append(Inputs("real/flash_pair_towel", camera, flash_light(camera), flash, noflash))
    return found


def _downscaled(photo, max_side):
    if max_side is None or max(photo.width, photo.height) <= max_side:
        return photo
    factor = max_side / max(photo.width, photo.height)
    size = (max(1, round(photo.width * factor)), max(1, round(photo.height * factor)))
    small = cv2.resize(np.asarray(photo.linear), size, interpolation=cv2.INTER_AREA)
    return Photo.from_array(small, colorspace="linear", exif=photo.exif, source_name=photo.source_name)


# --- running ----------------------------------------------------------------------------------

def _status_mib(field):
    """A ``/proc/self/status`` memory field in MiB, or None where unavailable."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _reset_peak_rss():
    """Reset the kernel's peak-RSS mark (VmHWM) to the current RSS; False where unsupported."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return _status_mib("VmHWM") is not None
    except OSError:
        return False


def _maxrss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _measured_call(name, inputs):
    """Child-process side: run one method, measuring wall time and peak RSS of the call."""
    method = METHODS[name]
    exact = _reset_peak_rss()
    before = _status_mib("VmRSS") if exact else _maxrss_mib()
    start = time.perf_counter()
    output = method.run(inputs)
    wall = time.perf_counter() - start
    peak = _status_mib("VmHWM") if exact else _maxrss_mib()
    svbrdf, info = output if isinstance(output, tuple) else (output, {})
    if not isinstance(svbrdf, SVBRDF):
        raise TypeError(f"method {name!r} returned {type(svbrdf).__name__}, not an SVBRDF")
    return svbrdf, dict(info), {"wall_time_s": wall, "peak_rss_mib": peak, "peak_rss_increase_mib": peak - before,
                                "peak_rss_source": "VmHWM" if exact else "ru_maxrss"}


def run_isolated(name, inputs):
    """Run method ``name`` on ``inputs`` in a fresh child process; returns ``(svbrdf, info, measures)``."""
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_measured_call, name, inputs).result()


def evaluate(method, result, inputs, capture=None):
    """Quality figures and error maps of one result; ``capture`` is the SynthCapture, None for real inputs.

    Returns ``(figures, maps)``: a dict of figure groups and a dict of
    (H, W) error maps with their colour-scale tops, ``name -> (map, vmax)``.
    """
    camera = inputs.camera
    points, eye = camera.surface_points(), camera.position
    photo = np.asarray(inputs.flash.linear)
    unclipped = np.all(photo < CLIPPED, axis=-1)
    figures, maps = {}, {}
    if method.kind == "pixel":
        if result.shape != photo.shape[:2]:
            raise ValueError(f"pixel method returned {result.shape} maps for a {photo.shape[:2]} photo")
        rerendered = render(result, points, eye, inputs.flash_light)
        figures["input_rerender"] = metrics.radiance_errors(rerendered, photo, mask=unclipped if unclipped.any() else None)
        scale = figures["input_rerender"]["radiance_scale"]
        maps["input_rerender"] = (np.sqrt(np.mean((scale * rerendered - photo) ** 2, axis=-1)), float(photo.mean()))
    else:
        tiled = metrics.tile_to_shape(result, photo.shape[:2])
        figures["input_rerender"] = metrics.image_statistics_errors(
            render(tiled, points, eye, inputs.flash_light), photo, min_period=min(64, *photo.shape[:2]))
    if capture is None:
        return figures, maps
    truth = capture.material
    geometries = [(np.asarray(shot.eye, np.float32), shot.light) for shot in capture.heldout]
    figures["statistics"] = metrics.statistics_errors(result, truth, points, geometries, min_period=_min_period(truth))
    if method.kind == "pixel":
        figures["maps"] = metrics.map_errors(result, truth)
        figures["relighting"] = metrics.relighting_errors(result, truth, points, geometries)
        level = float(np.mean([shot.image.mean() for shot in capture.heldout]))
        scaled = metrics.error_maps(result, truth, points=points, geometries=geometries,
                                    albedo_scale=figures["maps"]["albedo_scale"],
                                    radiance_scale=figures["relighting"]["radiance_scale"])
        for name, error in scaled.items():
            maps[name] = (error, ERROR_MAP_VMAX.get(name, level))
    return figures, maps


def _min_period(svbrdf):
    return min(64, *svbrdf.shape)


def run_bench(out=DEFAULT_OUT, *, methods=None, materials=None, size=DEFAULT_SIZE, real_dir=DEFAULT_REAL,
              real_limit=None, real_max_side=None, progress=True, settings=None):
    """Run the benchmark and write ``bench.json``, ``bench.md`` and the error maps into ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    methods : sequence of str, optional
        Names in :data:`METHODS`; all by default.
    materials : sequence of str, optional
        Case names of :func:`server.synth.standard_benchmark_set`; all by
        default, none with an empty sequence.
    size : (int, int)
        (rows, cols) of the synthetic captures.
    real_dir : path or None
        Folder of the real inputs; None skips them (so does a missing folder).
    real_limit : int, optional
        Use only the first photos of each real folder.
    real_max_side : int, optional
        Downscale real photos to this long side.
    progress : bool
        Show a tqdm progress bar.
    settings : dict, optional
        Extra provenance to record (e.g. the command line).

    Returns
    -------
    report : dict
        What ``bench.json`` holds.
    """
    names = list(METHODS) if methods is None else list(methods)
    unknown = [n for n in names if n not in METHODS]
    if unknown:
        raise ValueError(f"unknown methods {unknown}; known: {list(METHODS)}")
    size = tuple(int(v) for v in size)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    synthetic = synthetic_inputs(out, size, materials) if materials is None or len(materials) else []
    real = []
    if real_dir is not None and Path(real_dir).is_dir():
        real = [(inputs, None) for inputs in real_inputs(real_dir, limit=real_limit, max_side=real_max_side)]
    jobs = [(name, inputs, capture) for inputs, capture in synthetic + real for name in names
            if set(METHODS[name].needs) <= inputs.available]
    runs = []
    for name, inputs, capture in tqdm(jobs, desc="bench", unit="run", disable=not progress):
        runs.append(_one_run(out, name, inputs, capture))
    report = {
        "format": "svbrdf-capture benchmark", "version": 1,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "settings": {"size": list(size), "materials": [i.name for i, _ in synthetic],
                     "methods": names, "real_dir": None if real_dir is None else str(real_dir),
                     "real_limit": real_limit, "real_max_side": real_max_side, **(settings or {})},
        "machine": {"python": platform.python_version(), "numpy": np.__version__, "platform": platform.platform(),
                    "cpus": os.cpu_count()},
        "methods": {n: {"kind": METHODS[n].kind, "needs": list(METHODS[n].needs),
                        "description": METHODS[n].description} for n in names},
        "runs": runs,
    }
    report = _jsonable(report)
    (out / "bench.json").write_text(json.dumps(report, indent=1, allow_nan=False))
    (out / "bench.md").write_text(markdown(report))
    return report


def _one_run(out, name, inputs, capture):
    method = METHODS[name]
    record = {"method": name, "kind": method.kind, "input": inputs.name,
              "source": "real" if capture is None else "synthetic",
              "size": [inputs.flash.height, inputs.flash.width], "status": "ok", "error": None}
    try:
        result, info, measures = run_isolated(name, inputs)
        record.update(measures, info=info, result_size=list(result.shape))
        figures, maps = evaluate(method, result, inputs, capture)
        record["metrics"] = figures
        record["error_maps"] = _write_maps(out, name, inputs.name, maps)
    except Exception as exc:  # a failing method is a benchmark result, not a crash of the runner
        record.update(status="error", error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc(limit=8))
    return record


def _write_maps(out, method, input_name, maps):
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


def _jsonable(value):
    """Plain JSON types: numpy scalars and arrays converted, NaN and infinities as None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


# --- report -----------------------------------------------------------------------------------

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
COLUMNS = {
    ("pixel", "synthetic"): [
        ("diffuse RMSE", _raw_scaled("metrics", "maps", "diffuse_rmse"), "plain"),
        ("specular RMSE", _raw_scaled("metrics", "maps", "specular_rmse"), "plain"),
        ("roughness MAE", _figures(("metrics", "maps", "roughness_mae")), "plain"),
        ("normal ° mean / p95", _figures(("metrics", "maps", "normal_angle_mean_deg"),
                                         ("metrics", "maps", "normal_angle_p95_deg")), "plain"),
        ("relit rel. RMSE", _raw_scaled("metrics", "relighting", "relative_rmse"), "plain"),
        ("flash re-render rel. RMSE", _raw_scaled("metrics", "input_rerender", "relative_rmse"), "plain"),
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
        *_COST],
    ("pixel", "real"): [
        ("flash re-render rel. RMSE", _raw_scaled("metrics", "input_rerender", "relative_rmse"), "plain"),
        *_COST],
    ("tile", "real"): [
        ("flash re-render mean / std rel. (scaled)", _figures(("metrics", "input_rerender", "mean_error_scaled"),
                                                              ("metrics", "input_rerender", "std_error_scaled")),
         "plain"),
        ("flash re-render spectrum log-RMSE", _raw_scaled("metrics", "input_rerender", "spectrum_log_rmse"), "plain"),
        *_COST],
}
"""Markdown table columns per (method kind, input source): (header, getter, style)."""


def _cell(values, style):
    if style == "memory":
        return f"{_num(values[0], 0)} (+{_num(values[1], 0)})"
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
            column = np.array([[np.nan if v is None else v for v in row[index]] for row in values], np.float64)
            means.append(_cell(tuple(np.nanmean(column, axis=0)) if np.isfinite(column).any(axis=0).all()
                               else (None,) * column.shape[1], style))
        lines.append("| **mean** | " + " | ".join(means) + " |")
    return lines


def markdown(report):
    """The markdown report of a :func:`run_bench` result."""
    s = report["settings"]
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
             "process; memory is its peak RSS (+ the increase during the call).", ""]
    for name, meta in report["methods"].items():
        runs = [r for r in report["runs"] if r["method"] == name]
        lines += [f"## {name}", "", f"{meta['kind']} method, needs {' + '.join(meta['needs'])}: "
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


# --- command line -------------------------------------------------------------------------------

def _names(text):
    return [n.strip() for n in text.split(",") if n.strip()]


def build_parser():
    parser = argparse.ArgumentParser(
        prog="tools/bench.py",
        description="Run every registered SVBRDF method on the seeded synthetic benchmark captures "
                    "(server.synth.standard_benchmark_set) and on the real photos in ../shared/data/real/, "
                    "and write bench.json, bench.md and error-map images.",
        epilog=f"Methods: {', '.join(METHODS)}. Example: python tools/bench.py --quick")
    parser.add_argument("--quick", action="store_true",
                        help=f"tiny smoke run: {QUICK_SIZE[1]}x{QUICK_SIZE[0]} captures of {', '.join(QUICK_MATERIALS)}, "
                             f"the first real photo of each folder at <= {QUICK_REAL_MAX_SIDE} px "
                             "(explicit --size/--materials win)")
    parser.add_argument("--methods", type=_names, default=None, metavar="M[,M...]",
                        help="methods to run (default: all registered)")
    parser.add_argument("--materials", type=_names, default=None, metavar="NAME[,NAME...]",
                        help="synthetic cases to use (default: all; see --list); 'none' for real inputs only")
    parser.add_argument("--size", type=parse_size, default=None, metavar="WIDTHxHEIGHT",
                        help=f"size of the synthetic captures (default {DEFAULT_SIZE[1]}x{DEFAULT_SIZE[0]})")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT}/)")
    parser.add_argument("--real", type=Path, default=DEFAULT_REAL,
                        help="folder of the real inputs (default ../shared/data/real beside the repository)")
    parser.add_argument("--no-real", action="store_true", help="skip the real inputs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--list", action="store_true", help="list the methods and synthetic cases, and exit")
    return parser


def main(argv=None):
    """Command-line entry; returns the exit status (1 if any run failed)."""
    args = build_parser().parse_args(argv)
    size = args.size[::-1] if args.size else (QUICK_SIZE if args.quick else DEFAULT_SIZE)   # (rows, cols)
    if args.list:
        for name, method in METHODS.items():
            print(f"method   {name:20s} {method.kind:5s} needs {'+'.join(method.needs):14s} {method.description}")
        for case in standard_benchmark_set(size if args.size else DEFAULT_SIZE):
            print(f"material {case.name:20s} {case.material_fn.__name__} seed {case.seed}")
        return 0
    materials = args.materials or (list(QUICK_MATERIALS) if args.quick else None)
    if materials == ["none"]:
        materials = []
    report = run_bench(args.out, methods=args.methods, materials=materials, size=size,
                       real_dir=None if args.no_real else args.real,
                       real_limit=1 if args.quick else None,
                       real_max_side=QUICK_REAL_MAX_SIDE if args.quick else None,
                       progress=not args.no_progress, settings={"argv": sys.argv[1:] if argv is None else list(argv)})
    failed = [r for r in report["runs"] if r["status"] != "ok"]
    print(f"{len(report['runs'])} runs, {len(failed)} failed; wrote {args.out / 'bench.json'} and {args.out / 'bench.md'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
