"""The benchmark runner: every registered method on synthetic and real captures.

Run ``python -m tools.bench --help`` from the repository root. Outputs, in
``--out`` (default ``bench_out/``): ``bench.json``, ``bench.md`` and the error
maps (:mod:`tools.bench.report`), and under ``captures/`` the synthetic
captures, generated once and reused (:mod:`tools.bench.cache`).

One module per concern:

- :mod:`tools.bench.registry` -- what it runs: the product's methods (through :func:`server.reconstruct.reconstruct`), their ablations (:data:`ABLATIONS`) and the trivial answers (:data:`BASELINES`);
- :mod:`tools.bench.baselines` -- the photos as the albedo and the best homogeneous material, the figures a real method must beat;
- :mod:`tools.bench.inputs` -- the synthetic cases and the real photos (``tests/data/real``);
- :mod:`tools.bench.cache` -- the cache of synthetic captures, one per case and capture seed (``--seeds``);
- :mod:`tools.bench.measure` -- time and peak memory of one call in a fresh process;
- :mod:`tools.bench.evaluate` -- quality figures and error maps of one result (under a fitted flash where the method has one);
- :mod:`tools.bench.perceptual` -- LPIPS of renders under the held-out lights (this benchmark's and the multi-flash one's);
- :mod:`tools.bench.ratios` -- the ratios to the trivial answers, the tile-method targets and their summary per case and family;
- :mod:`tools.bench.report` -- ``bench.json``, ``bench.md`` (with the ratios and the targets) and the error-map images;
- :mod:`tools.bench.runner` -- :func:`run_bench`, the whole run;
- :mod:`tools.bench.downloads` -- the download-size case (``--downloads``): result.zip, material.glb and a job's disk use for a 12 MP pair through the job runner;
- :mod:`tools.bench.cli` -- the command line.

Sizes on the command line are ``WIDTHxHEIGHT`` (:func:`server.command_line.parse_size`);
the Python API takes ``size`` as (rows, cols).
"""

from tools.bench.cli import QUICK_MATERIALS, QUICK_REAL_MAX_SIDE, QUICK_SIZE, build_parser, main
from tools.bench.evaluate import ERROR_MAP_VMAX, comparable, evaluate, input_flash
from tools.bench.inputs import CLIPPED, DEFAULT_REAL, PHOTOS, Inputs, real_inputs, synthetic_inputs
from tools.bench.ratios import TARGETS, baseline_ratios, judged, target_summary
from tools.bench.registry import ABLATIONS, BASELINES, Baseline, add_ablation, describe, names, run
from tools.bench.report import markdown, write_report
from tools.bench.runner import DEFAULT_OUT, DEFAULT_SIZE, run_bench

__all__ = [
    "CLIPPED",
    "DEFAULT_OUT",
    "DEFAULT_REAL",
    "DEFAULT_SIZE",
    "ERROR_MAP_VMAX",
    "ABLATIONS",
    "BASELINES",
    "Baseline",
    "Inputs",
    "PHOTOS",
    "QUICK_MATERIALS",
    "QUICK_REAL_MAX_SIDE",
    "QUICK_SIZE",
    "TARGETS",
    "add_ablation",
    "baseline_ratios",
    "build_parser",
    "comparable",
    "describe",
    "evaluate",
    "input_flash",
    "judged",
    "main",
    "markdown",
    "names",
    "real_inputs",
    "run",
    "run_bench",
    "synthetic_inputs",
    "target_summary",
    "write_report",
]
