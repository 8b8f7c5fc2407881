"""The multi-flash benchmark run: every case's capture, the method and the trivial answers, mapped and scored.

Per case (:mod:`tools.bench.multiflash.cases`): the hand-held capture is
written under ``captures/<case>/`` (photos, ``capture.json``, ``truth.json``,
``gt/``); the method runs on the photo files exactly as a user's upload,
``server.reconstruct.reconstruct(method, photos, guide=..., focal_35mm=...)``
(the guide where the method takes one; the ``capture.json`` only with
``geometry=True``), in a fresh
child process that measures its wall time and peak memory
(:func:`tools.bench.measure.measured_call`); so does two-shot on photo 0
and the guide. The other trivial answers (:mod:`tools.bench.multiflash.trivial`)
and the optional oracle (:mod:`tools.bench.multiflash.oracle`) run here.

Every answer is mapped onto the truth grid (:mod:`tools.bench.multiflash.mapping`):
through its ``info["registration"]`` where it has one, else as maps on
photo 0's pixel grid (two-shot), else it is on the truth grid already. All
answers of a case are scored (:mod:`tools.bench.multiflash.scoring`) over
the same texels: those every answer but the oracle covers. An answer's
``ratios`` are its figures over the best trivial answer's on that case
(below 1: better than every trivial answer).
"""

from __future__ import annotations

import datetime
import multiprocessing
import os
import platform
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from server.methods import METHODS
from server.reconstruct import reconstruct
from server.synth import geometry_document, write_handheld

from tools.bench.evaluate import comparable
from tools.bench.measure import measured_call
from tools.bench.multiflash.cases import cases as all_cases, make_capture
from tools.bench.multiflash.mapping import onto_truth, registration_figures, truth_to_result
from tools.bench.multiflash.oracle import oracle_result
from tools.bench.multiflash.report import SheetRow, sheet_tiles, write_report
from tools.bench.multiflash.scoring import FIGURES, score
from tools.bench.multiflash.trivial import best_homogeneous, mean_photo, rectify

DEFAULT_OUT = Path("bench_out") / "multiflash"
"""Output folder, relative to the working directory."""
DEFAULT_KS = (2, 3, 5, 9)
DEFAULT_SEEDS = (0, 1, 2)
DEFAULT_PHOTO_SIZE = (1024, 768)
"""(width, height) of the photos."""
METHOD = "multiflash"
TRIVIAL = ("mean-photo", "best-homogeneous", "twoshot")
"""The trivial answers, by name."""
ORACLE = "oracle"
SHEET_K = 5
"""K of the contact sheet and of the per-family table (the nearest K run where it was not)."""


def _pipeline_child(method, photos, guide, focal_35mm, geometry):
    """Child-process side: ``reconstruct`` under :func:`measured_call`; the maps made GGX."""
    result, measures = measured_call(lambda: reconstruct(method, photos, guide=guide, geometry=geometry,
                                                         focal_35mm=focal_35mm)[0])
    svbrdf, info = comparable(result.svbrdf, result.info, "pixel")
    return svbrdf, info, dict(result.extra_images), measures


def run_pipeline(method, photos, guide, focal_35mm, geometry=None):
    """Run a photo method through ``reconstruct`` in a fresh child process (``geometry``: a ``capture.json`` dict).

    Returns
    -------
    svbrdf : SVBRDF
        GGX maps.
    info : dict
        The method's report (long curves thinned, :func:`tools.bench.evaluate.comparable`).
    extra_images : dict
    measures : dict
        ``wall_time_s``, ``peak_rss_mib``, ``peak_rss_increase_mib``, ``peak_rss_source``.
    """
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_pipeline_child, method, [str(p) for p in photos],
                           None if guide is None else str(guide), focal_35mm, geometry).result()


def _placement(info, capture):
    """P, truth texel -> result texel, of an answer not on the truth grid (module notes)."""
    registration = info.get("registration") if isinstance(info, dict) else None
    if registration and registration.get("texel_to_photo"):
        ref = int(registration.get("reference", 0))
        return truth_to_result(registration["texel_to_photo"][ref], capture.shots[ref].homography)
    return capture.shots[0].homography / capture.shots[0].homography[2, 2]


def _answer(name, kind, produce, capture):
    """Run one answer: ``produce() -> (svbrdf, info, extra_images, measures, on_truth_grid)``; map it onto the truth."""
    record = {"answer": name, "kind": kind, "status": "ok", "error": None}
    try:
        svbrdf, info, extra, measures, on_truth = produce()
    except Exception as error:                                   # a failing answer is a result, not a crash
        record.update(status="failed", error=f"{type(error).__name__}: {error}",
                      traceback=traceback.format_exc(limit=8))
        return record, None
    shape = capture.material.shape
    placement = np.eye(3) if on_truth else _placement(info, capture)
    maps, covered = onto_truth(svbrdf, placement, shape, extra.get("photo_share"))
    record.update(measures, result_shape=list(svbrdf.shape), info=info, truth_to_result=placement.tolist())
    registration = info.get("registration") if isinstance(info, dict) else None
    if registration and registration.get("texel_to_photo"):
        record["registration"] = registration_figures(registration, capture, placement, covered, svbrdf.shape)
    return record, (maps, covered)


def _local(function, capture, rectified):
    def produce():
        (svbrdf, info), measures = measured_call(function, capture, rectified)
        return svbrdf, info, {}, measures, True
    return produce


def _pipeline(method, photos, guide, focal_35mm, geometry=None):
    def produce():
        svbrdf, info, extra, measures = run_pipeline(method, photos, guide, focal_35mm, geometry)
        return svbrdf, info, extra, measures, False
    return produce


def _oracle(capture):
    def produce():
        result, measures = measured_call(oracle_result, capture)
        return result.svbrdf, result.info, result.extra_images, measures, False
    return produce


def run_case(case, out, *, photo_size, method=METHOD, trivial=TRIVIAL, oracle=False, lpips=True, geometry=False):
    """Capture, run, map and score one case (module notes).

    Parameters
    ----------
    case : Case
    out : path
        The benchmark's output folder; the capture is written to ``captures/<case>/`` in it.
    photo_size, method, trivial, oracle, lpips, geometry
        As for :func:`run_multiflash`.

    Returns
    -------
    records : list of dict
        One per answer: ``case``, ``family``, ``material``, ``k``, ``seed``, ``capture_s`` (the capture's
        generation time, seconds), ``answer``, ``kind``
        (``"method"``, ``"trivial"`` or ``"oracle"``), ``status``, ``error``, the measures, ``result_shape``,
        ``figures`` (:func:`tools.bench.multiflash.scoring.score`), ``registration`` where reported,
        ``ratios``.
    sheet : SheetRow
        The truth's and the answers' maps on the truth grid as contact-sheet tiles.
    """
    started = time.perf_counter()
    capture = make_capture(case, photo_size)
    capture_s = time.perf_counter() - started
    folder = Path(write_handheld(capture, Path(out) / "captures" / case.name))
    photos = [folder / shot.file for shot in capture.shots]
    guide = folder / capture.guide.file
    focal = capture.focal_35mm
    jobs = []
    if method is not None:
        takes_guide = METHODS[method].photos.guide != "unused"
        known = geometry_document(capture) if geometry else None
        jobs.append((method, "method", _pipeline(method, photos, guide if takes_guide else None, focal, known)))
    rectified = rectify(capture) if {"mean-photo", "best-homogeneous"} & set(trivial) else None
    local = {"mean-photo": mean_photo, "best-homogeneous": best_homogeneous}
    for name in trivial:
        produce = _pipeline("twoshot", photos[:1], guide, focal) if name == "twoshot" else _local(
            local[name], capture, rectified)
        jobs.append((name, "trivial", produce))
    if oracle:
        jobs.append((ORACLE, "oracle", _oracle(capture)))
    answers = [_answer(name, kind, produce, capture) for name, kind, produce in jobs]
    masks = [mapped[1] for (record, mapped) in answers if mapped is not None and record["kind"] != "oracle"]
    common = np.logical_and.reduce(masks) if masks else np.ones(capture.material.shape, bool)
    truth = capture.material
    records, sheet = [], SheetRow(case.material, sheet_tiles(truth, np.ones(truth.shape, bool)), {})
    for record, mapped in answers:
        base = {"case": case.name, "family": case.family, "material": case.material, "k": case.k, "seed": case.seed,
                "capture_s": capture_s}
        if mapped is not None:
            maps, covered = mapped
            scored = covered & common if (covered & common).any() else covered
            record["figures"] = dict(score(maps, scored, capture, lpips=lpips), covered_fraction=float(covered.mean()),
                                     scored_fraction=float(scored.mean()))
            sheet.answers[record["answer"]] = sheet_tiles(maps, scored, record["figures"]["albedo_scale"])
        records.append({**base, **record})
    _ratios(records)
    return records, sheet


def _ratios(records):
    """Each scored answer's figures over the best trivial answer's of the same case."""
    trivial = [r for r in records if r["kind"] == "trivial" and "figures" in r]
    for record in records:
        if "figures" not in record:
            continue
        ratios = {}
        for figure in FIGURES:
            values = [r["figures"][figure] for r in trivial if r["figures"].get(figure) is not None]
            value = record["figures"].get(figure)
            best = min(values) if values else None
            ratios[figure] = value / best if value is not None and best else None
        record["ratios"] = ratios


def run_multiflash(out=DEFAULT_OUT, *, families=None, ks=DEFAULT_KS, seeds=DEFAULT_SEEDS,
                   photo_size=DEFAULT_PHOTO_SIZE, method=METHOD, trivial=TRIVIAL, oracle=False, lpips=True,
                   geometry=False, progress=True, settings=None):
    """Run the multi-flash benchmark and write ``multiflash.json``, ``multiflash.md`` and ``contact_sheet.png``.

    Parameters
    ----------
    out : path
        Output folder (created); the captures go under ``captures/``.
    families : sequence of str, optional
        Families of :data:`server.synth.MATERIALS`; all by default.
    ks, seeds : sequence of int
        Numbers of flash photos and seeds.
    photo_size : (int, int)
        (width, height) of the photos.
    method : str or None
        The photo method under test (a key of :data:`server.methods.METHODS`); None runs the trivial answers
        (and the oracle) alone.
    trivial : sequence of str
        Trivial answers, a subset of :data:`TRIVIAL`.
    oracle : bool
        Also score the oracle (the truth on another grid: the scoring's own floor).
    lpips : bool
        Compute the LPIPS figures.
    geometry : bool
        Give the method the capture's ``capture.json`` (the true cameras and flashes, metres).
    progress : bool
        Show a progress bar.
    settings : dict, optional
        Extra provenance to record (e.g. the command line).

    Returns
    -------
    report : dict
        What ``multiflash.json`` holds.

    Raises
    ------
    ValueError
        An unknown method, trivial answer or family.
    """
    if method is not None and method not in METHODS:
        raise ValueError(f"unknown method {method!r}; registered: {', '.join(METHODS)}")
    unknown = [name for name in trivial if name not in TRIVIAL]
    if unknown:
        raise ValueError(f"unknown trivial answers {unknown}; known: {', '.join(TRIVIAL)}")
    todo = all_cases(families, ks, seeds)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sheet_k = min(sorted({c.k for c in todo}), key=lambda k: (abs(k - SHEET_K), k)) if todo else None
    sheet_seed = min(int(s) for s in seeds) if todo else None
    runs, sheet = [], []
    for case in tqdm(todo, desc="multiflash", unit="case", disable=not progress):
        records, row = run_case(case, out, photo_size=photo_size, method=method, trivial=trivial, oracle=oracle,
                                lpips=lpips, geometry=geometry)
        runs.extend(records)
        if case.k == sheet_k and case.seed == sheet_seed:
            sheet.append(row)
    report = {
        "format": "svbrdf-capture multiflash benchmark", "version": 1,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "settings": {"families": sorted({c.family for c in todo}, key=[c.family for c in todo].index),
                     "ks": [int(k) for k in ks], "seeds": [int(s) for s in seeds], "photo_size": list(photo_size),
                     "method": method, "trivial": list(trivial), "oracle": oracle, "lpips": lpips,
                     "geometry": geometry,
                     "sheet": {"k": sheet_k, "seed": sheet_seed}, **(settings or {})},
        "machine": {"python": platform.python_version(), "numpy": np.__version__, "platform": platform.platform(),
                    "cpus": os.cpu_count()},
        "runs": runs,
    }
    return write_report(out, report, sheet)
