"""Load benchmark of the web service (not a test): status polling latency while jobs run.

Starts ``svbrdf serve`` on a free loopback port with its embedded defaults and
a fresh data directory, submits reconstruction jobs of a synthetic capture,
then runs N concurrent clients that poll ``GET /api/v1/jobs/{id}`` for a
bounded time, and reports the latency percentiles and the failures::

    .venv/bin/python tools/bench_service.py                 # 50 clients, 30 s, twoshot jobs
    .venv/bin/python tools/bench_service.py --clients 50 --duration 20 --jobs 2 --json out.json

Only loopback addresses are used; every loop is bounded in count and time.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import requests

REPO = Path(__file__).resolve().parents[1]


def synthetic_pair(size=(384, 512), seed=0):
    """JPEG bytes of a synthetic flash / no-flash pair that passes the input checks."""
    from PIL import Image

    from server.capture import linear_to_srgb
    from server.material import Camera
    from server.synth import MATERIALS, synth_capture

    height, width = size
    capture = synth_capture(MATERIALS["leather"](size, rng=seed), camera=Camera.from_focal_35mm(width, height, 28.0),
                            rng=seed, n_heldout=0)

    def jpeg(linear):
        buf = io.BytesIO()
        Image.fromarray(np.round(linear_to_srgb(np.clip(linear, 0, 1)) * 255).astype(np.uint8)).save(buf, "JPEG",
                                                                                                     quality=92)
        return buf.getvalue()

    return jpeg(capture.flash), jpeg(capture.noflash)


def start_server(data_dir, threads, jobs):
    # every job comes from this one client: allow them all at once (the per-client limit, MAX_ACTIVE_JOBS)
    env = dict(os.environ, SVBRDF_SERVER_THREADS=str(threads), SVBRDF_MAX_ACTIVE_JOBS=str(max(jobs, 1)))
    proc = subprocess.Popen([sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1", "--port", "0",
                             "--data-dir", str(data_dir)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    deadline = time.monotonic() + 120
    for line in proc.stdout:
        if "listening on" in line:
            return proc, line.split("listening on ", 1)[1].split()[0].rstrip("/")
        if time.monotonic() > deadline:
            break
    proc.kill()
    raise RuntimeError("the server did not start")


def poll(url, ids, stop, out, think_s):
    session = requests.Session()
    i = 0
    while not stop.is_set():
        started = time.perf_counter()
        try:
            ok = session.get(f"{url}/api/v1/jobs/{ids[i % len(ids)]}", timeout=10).status_code == 200
        except requests.RequestException:
            ok = False
        out.append((time.perf_counter() - started, ok))
        i += 1
        if think_s:
            stop.wait(think_s)
    session.close()


def percentile(values, q):
    return float(np.percentile(values, q)) if values else float("nan")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, default=50, help="concurrent polling clients (default 50)")
    parser.add_argument("--duration", type=float, default=30.0, help="seconds of polling (default 30, at most 300)")
    parser.add_argument("--think", type=float, default=0.0, help="pause between a client's polls, s (default 0)")
    parser.add_argument("--jobs", type=int, default=2, help="jobs submitted before polling (default 2)")
    parser.add_argument("--method", default=None, help="reconstruction method (default: the server's default)")
    parser.add_argument("--threads", type=int, default=32, help="server request threads (default 32)")
    parser.add_argument("--json", type=Path, help="write the figures as JSON here")
    args = parser.parse_args(argv)
    duration = min(max(args.duration, 1.0), 300.0)
    flash, noflash = synthetic_pair()
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = start_server(Path(tmp) / "data", args.threads, args.jobs)
        try:
            ids = []
            for _ in range(args.jobs):
                fields = {"method": args.method} if args.method else {}
                r = requests.post(f"{url}/api/v1/jobs", files={"flash": ("f.jpg", flash), "noflash": ("n.jpg", noflash)},
                                  data=fields, timeout=60)
                r.raise_for_status()
                ids.append(r.json()["id"])
            stop = threading.Event()
            results = [[] for _ in range(args.clients)]
            threads = [threading.Thread(target=poll, args=(url, ids, stop, results[i], args.think), daemon=True)
                       for i in range(args.clients)]
            for t in threads:
                t.start()
            time.sleep(duration)
            stop.set()
            for t in threads:
                t.join(15)
            states = [requests.get(f"{url}/api/v1/jobs/{i}", timeout=30).json()["state"] for i in ids]
        finally:
            proc.terminate()
            proc.wait(30)
    samples = [s for r in results for s in r]
    latencies = [1000 * s for s, ok in samples if ok]
    failed = sum(1 for _, ok in samples if not ok)
    figures = {"clients": args.clients, "duration_s": duration, "think_s": args.think, "jobs": len(ids),
               "job_states_at_end": states, "requests": len(samples), "failed": failed,
               "throughput_rps": round(len(samples) / duration, 1),
               "p50_ms": round(percentile(latencies, 50), 2), "p95_ms": round(percentile(latencies, 95), 2),
               "p99_ms": round(percentile(latencies, 99), 2), "max_ms": round(max(latencies, default=float("nan")), 2),
               "mean_ms": round(statistics.fmean(latencies), 2) if latencies else None, "cpu_count": os.cpu_count()}
    print(json.dumps(figures, indent=2))
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
