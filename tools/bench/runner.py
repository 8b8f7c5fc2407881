"""The benchmark run: every chosen method on every input that has the photos it needs."""

from __future__ import annotations

import datetime
import os
import platform
import traceback
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tools.bench.evaluate import evaluate
from tools.bench.inputs import DEFAULT_REAL, real_inputs, synthetic_inputs
from tools.bench.measure import run_isolated
from tools.bench.registry import describe, names as registered_names
from tools.bench.ratios import judged, target_summary
from tools.bench.report import write_error_maps, write_report

DEFAULT_OUT = Path("bench_out")
"""Output folder, relative to the working directory."""
DEFAULT_SIZE = (768, 1024)
"""(rows, cols) of the synthetic captures: the reference size of the standard set."""


def run_bench(out=DEFAULT_OUT, *, methods=None, materials=None, size=DEFAULT_SIZE, seeds=1, real_dir=DEFAULT_REAL,
              real_limit=None, real_max_side=None, progress=True, settings=None):
    """Run the benchmark and write ``bench.json``, ``bench.md`` and the error maps into ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    methods : sequence of str, optional
        Benchmark names (:func:`tools.bench.registry.names`); all by default.
    materials : sequence of str, optional
        Case names of :func:`server.synth.standard_benchmark_set`; all by
        default, none with an empty sequence.
    size : (int, int)
        (rows, cols) of the synthetic captures.
    seeds : int
        Capture seeds 0 .. seeds - 1 of every synthetic case
        (:mod:`tools.bench.cache`: sensor noise and misalignment drawn
        anew, the material the case's); seed 0 is the case's own.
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

    Raises
    ------
    ValueError
        If ``methods`` or ``materials`` holds an unknown name, or ``seeds`` is below 1.
    """
    known = registered_names()
    names = known if methods is None else list(methods)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown methods {unknown}; known: {known}")
    if not isinstance(seeds, (int, np.integer)) or seeds < 1:
        raise ValueError(f"seeds must be a positive int, got {seeds!r}")
    described = {name: describe(name) for name in names}
    size = tuple(int(v) for v in size)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    synthetic = [(inputs, capture, seed) for seed in range(seeds)
                 for inputs, capture in (synthetic_inputs(out, size, materials, capture_seed=seed)
                                         if materials is None or len(materials) else [])]
    real = []
    if real_dir is not None and Path(real_dir).is_dir():
        real = [(inputs, None, None) for inputs in real_inputs(real_dir, limit=real_limit, max_side=real_max_side)]
    jobs = [(name, inputs, capture, seed) for inputs, capture, seed in synthetic + real for name in names
            if inputs.noflash is not None or described[name]["photos"]["guide"] != "required"]
    runs = []
    for name, inputs, capture, seed in tqdm(jobs, desc="bench", unit="run", disable=not progress):
        runs.append(_one_run(out, name, described[name]["kind"], inputs, capture, seed))
    runs = judged(runs)
    report = {
        "format": "svbrdf-capture benchmark", "version": 1,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "settings": {"size": list(size), "materials": [i.name for i, _, seed in synthetic if seed == 0],
                     "seeds": seeds, "methods": names, "real_dir": None if real_dir is None else str(real_dir),
                     "real_limit": real_limit, "real_max_side": real_max_side, **(settings or {})},
        "machine": {"python": platform.python_version(), "numpy": np.__version__, "platform": platform.platform(),
                    "cpus": os.cpu_count()},
        "methods": described,
        "runs": runs,
        "summary": target_summary(runs),
    }
    return write_report(out, report)


def _one_run(out, name, kind, inputs, capture, seed):
    record = {"method": name, "kind": kind, "input": inputs.name,
              "source": "real" if capture is None else "synthetic",
              "size": [inputs.flash.height, inputs.flash.width], "status": "ok", "error": None}
    if capture is not None:
        record.update(seed=seed, family=capture.material.metadata.get("family"))
    try:
        result, info, measures = run_isolated(name, inputs)
        record.update(measures, info=info, result_size=list(result.shape))
        figures, maps = evaluate(kind, result, inputs, capture, info=info)
        record["metrics"] = figures
        record["error_maps"] = write_error_maps(out, name, inputs.name + (f"_seed{seed}" if seed else ""), maps)
    except Exception as exc:  # a failing method is a benchmark result, not a crash of the runner
        record.update(status="error", error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc(limit=8))
    return record
