"""The cache of synthetic benchmark captures under ``<out>/captures/<case>_<rows>x<cols>[_seed<k>]/``.

Each folder holds a capture written by :func:`server.synth.write_capture` and
``bench_key.json``, the key it was made from (case, parameters, seed, size,
capture seed); the capture is reused while the key matches and regenerated
otherwise.

Capture seeds: the material is always the case's (``material_fn(size,
rng=case.seed)``); capture seed k drives what :func:`server.synth.synth_capture`
draws (the no-flash photo's misalignment and both photos' sensor noise; the
held-out shots are fixed geometry). Seed 0 is the case's own seed, so the
standard set is unchanged; seed k > 0 is the independent stream
``numpy.random.default_rng([case.seed, k])`` (:func:`capture_rng`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from server.synth import read_capture, synth_capture, write_capture

from tools.bench.report import jsonable


def capture_rng(case, capture_seed=0):
    """What drives the capture of ``case`` with capture seed ``capture_seed`` (module notes): an int or a Generator.

    Raises
    ------
    ValueError
        If ``capture_seed`` is not a non-negative int.
    """
    if not isinstance(capture_seed, (int, np.integer)) or isinstance(capture_seed, bool) or capture_seed < 0:
        raise ValueError(f"capture_seed must be a non-negative int, got {capture_seed!r}")
    return case.seed if capture_seed == 0 else np.random.default_rng([case.seed, int(capture_seed)])


def cached_capture(out, case, size, capture_seed=0):
    """The capture of benchmark case ``case`` at ``size``, read from the cache or made and cached.

    Parameters
    ----------
    out : path
        Benchmark output folder.
    case : server.synth.BenchmarkCase
        An entry of :func:`server.synth.standard_benchmark_set`.
    size : (int, int)
        (rows, cols) of the capture.
    capture_seed : int
        Which capture of the case's material (module notes); 0 is the case's own.

    Returns
    -------
    capture : SynthCapture
        The capture, with its photo files in ``out/captures/<case>_<rows>x<cols>``
        (``_seed<k>`` appended for capture seed k > 0).
    """
    rng = capture_rng(case, capture_seed)
    suffix = f"_seed{capture_seed}" if capture_seed else ""
    folder = Path(out) / "captures" / f"{case.name}_{size[0]}x{size[1]}{suffix}"
    key = jsonable({"case": case.name, "params": case.params, "seed": case.seed, "size": list(size),
                    "capture_seed": capture_seed})
    key_file = folder / "bench_key.json"
    if key_file.is_file() and json.loads(key_file.read_text()) == key:
        return read_capture(folder)
    material = case.material_fn(tuple(size), rng=case.seed, **case.params)
    capture = synth_capture(material, rng=rng)
    write_capture(capture, folder)
    key_file.write_text(json.dumps(key))
    return capture
