"""The cache of synthetic benchmark captures under ``<out>/captures/<case>_<rows>x<cols>/``.

Each folder holds a capture written by :func:`server.synth.write_capture` and
``bench_key.json``, the key it was made from (case, parameters, seed, size);
the capture is reused while the key matches and regenerated otherwise.
"""

from __future__ import annotations

import json
from pathlib import Path

from server.synth import read_capture, synth_capture, write_capture

from tools.bench.report import jsonable


def cached_capture(out, case, size):
    """The capture of benchmark case ``case`` at ``size``, read from the cache or made and cached.

    Parameters
    ----------
    out : path
        Benchmark output folder.
    case : server.synth.BenchmarkCase
        An entry of :func:`server.synth.standard_benchmark_set`.
    size : (int, int)
        (rows, cols) of the capture.

    Returns
    -------
    capture : SynthCapture
        The capture, with its photo files in ``out/captures/<case>_<rows>x<cols>``.
    """
    folder = Path(out) / "captures" / f"{case.name}_{size[0]}x{size[1]}"
    key = jsonable({"case": case.name, "params": case.params, "seed": case.seed, "size": list(size)})
    key_file = folder / "bench_key.json"
    if key_file.is_file() and json.loads(key_file.read_text()) == key:
        return read_capture(folder)
    material = case.material_fn(tuple(size), rng=case.seed, **case.params)
    capture = synth_capture(material, rng=case.seed)
    write_capture(capture, folder)
    key_file.write_text(json.dumps(key))
    return capture
