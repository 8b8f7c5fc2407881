"""Time and memory of one method call, in a fresh child process.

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
"""

from __future__ import annotations

import multiprocessing
import resource
import time
from concurrent.futures import ProcessPoolExecutor

from tools.bench.evaluate import comparable
from tools.bench.registry import ABLATIONS, describe, run


def status_mib(field):
    """A ``/proc/self/status`` memory field (e.g. ``"VmRSS"``) in MiB, or None where unavailable."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def reset_peak_rss():
    """Reset the kernel's peak-RSS mark (VmHWM) to the current RSS; False where unsupported."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return status_mib("VmHWM") is not None
    except OSError:
        return False


def _maxrss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measured_call(function, *args):
    """Call ``function(*args)`` in this process, measuring its wall time and peak RSS.

    Returns
    -------
    output : object
        What ``function`` returned.
    measures : dict
        ``wall_time_s``, ``peak_rss_mib``, ``peak_rss_increase_mib`` (MiB) and
        ``peak_rss_source`` (``"VmHWM"`` or ``"ru_maxrss"``), as in the module docstring.
    """
    exact = reset_peak_rss()
    before = status_mib("VmRSS") if exact else _maxrss_mib()
    start = time.perf_counter()
    output = function(*args)
    wall = time.perf_counter() - start
    peak = status_mib("VmHWM") if exact else _maxrss_mib()
    return output, {"wall_time_s": wall, "peak_rss_mib": peak, "peak_rss_increase_mib": peak - before,
                    "peak_rss_source": "VmHWM" if exact else "ru_maxrss"}


def _run_method(name, inputs, ablation, kind):
    """Child-process side: run ``name`` (:func:`tools.bench.registry.run`) under :func:`measured_call`."""
    result, measures = measured_call(lambda: run(name, inputs, ablation=ablation))
    svbrdf, info = comparable(result.svbrdf, result.info, kind)
    return svbrdf, info, measures


def run_isolated(name, inputs):
    """Run a benchmark name (:func:`tools.bench.registry.names`) on ``inputs`` in a fresh child process.

    Returns
    -------
    svbrdf : SVBRDF
        The result maps, made comparable with the truth (:func:`tools.bench.evaluate.comparable`).
    info : dict
        The method's ``info`` (long curves thinned).
    measures : dict
        As :func:`measured_call`.
    """
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_run_method, name, inputs, ABLATIONS.get(name), describe(name)["kind"]).result()
