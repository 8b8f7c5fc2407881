"""The download-size case: result.zip, material.glb and a job's disk use for a 12 MP phone pair.

A synthetic flash / no-flash pair of ``size`` (default 4032 x 3024, a 12 MP
phone photo; leather, JPEG quality 92, :func:`tools.bench_service.synthetic_pair`)
is submitted to a :class:`server.jobs.Jobs` of a fresh data directory and run
by its job runner (:meth:`server.jobs.Jobs.run`, what a worker does), at the
default settings unless ``options`` say otherwise. Reported: the uploaded
bytes, every download's bytes, the job folder's bytes on disk (inputs, result,
nothing else) and their ratio, the largest result files, the job's timings,
and the wall and CPU time of the run. The pair is made once and cached in
``<out>/captures/downloads_<rows>x<cols>/`` (making a 12 MP capture takes
minutes).

Run with ``python -m tools.bench --downloads`` (writes ``downloads.json`` and
``downloads.md`` in ``--out``).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from server.export import file_name

DOWNLOADS_SIZE = (3024, 4032)
"""(rows, cols) of the pair: a 12 MP phone photo."""

ZIP_LIMIT_BYTES = 150 * 10**6
"""The issue's bound on result.zip for a 12 MP pair at default settings."""

DISK_LIMIT_RATIO = 2.5
"""The issue's bound on a job's disk use over its downloads."""


def cached_pair(out, size=DOWNLOADS_SIZE, seed=0):
    """The JPEG bytes ``(flash, noflash)`` of the synthetic pair, from the cache or made and cached."""
    from tools.bench_service import synthetic_pair

    folder = Path(out) / "captures" / f"downloads_{size[0]}x{size[1]}"
    key = {"material": "leather", "seed": seed, "size": list(size), "quality": 92}
    key_file = folder / "bench_key.json"
    if key_file.is_file() and json.loads(key_file.read_text()) == key:
        return (folder / "flash.jpg").read_bytes(), (folder / "noflash.jpg").read_bytes()
    flash, noflash = synthetic_pair(size, seed=seed)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "flash.jpg").write_bytes(flash)
    (folder / "noflash.jpg").write_bytes(noflash)
    key_file.write_text(json.dumps(key))
    return flash, noflash


def download_sizes(out, *, size=DOWNLOADS_SIZE, options=None, data_dir=None):
    """Run one two-shot job on the pair through the job runner and measure its downloads and disk use.

    Parameters
    ----------
    out : path
        Benchmark output folder (for the cached pair).
    size : (int, int)
        (rows, cols) of the pair.
    options : dict, optional
        Job options (default: none, the service's defaults).
    data_dir : path, optional
        Data directory of the job service; default a temporary one, removed after.

    Returns
    -------
    dict
        ``state``, ``size``, ``options``, ``upload_bytes``, ``downloads``
        (name -> bytes), ``disk_bytes``, ``disk_over_downloads``,
        ``largest_files`` (the ten largest result files, name -> bytes),
        ``timings`` (the job's), ``wall_s``, ``cpu_s``, ``load`` (1-minute
        load average at the end) and the pass/fail of the two bounds.
    """
    from server.jobs import Jobs, Settings

    flash, noflash = cached_pair(out, size)
    with tempfile.TemporaryDirectory(prefix="svbrdf-downloads-") as scratch:
        jobs = Jobs(Settings(data_dir=str(data_dir or scratch), workers=0))
        try:
            started, cpu = time.perf_counter(), time.process_time()
            record = jobs.submit(flash=flash, noflash=noflash, options=options)
            jobs.run(record["id"], 1)
            wall_s, cpu_s = time.perf_counter() - started, time.process_time() - cpu
            done = jobs.get(record["id"])
            downloads = {d["name"]: d["bytes"] for d in jobs.downloads(done)}
            disk = jobs.disk_bytes(done["id"])
            result = jobs.jobs_dir / done["id"] / "result"
            files = {str(p.relative_to(result)): p.stat().st_size for p in result.rglob("*") if p.is_file()}
        finally:
            jobs.close()
    total = sum(downloads.values())
    return {
        "state": done["state"], "error": done["error"], "size": {"width": size[1], "height": size[0]},
        "options": options or {}, "upload_bytes": len(flash) + len(noflash), "downloads": downloads,
        "disk_bytes": disk, "disk_over_downloads": round(disk / total, 3) if total else None,
        "largest_files": dict(sorted(files.items(), key=lambda kv: -kv[1])[:10]),
        "timings": done["timings"], "wall_s": round(wall_s, 1), "cpu_s": round(cpu_s, 1),
        "load": round(os.getloadavg()[0], 2),
        "zip_within_limit": downloads.get(file_name("zip"), 0) <= ZIP_LIMIT_BYTES,
        "disk_within_limit": total > 0 and disk <= DISK_LIMIT_RATIO * total,
    }


def markdown_line(report):
    """One benchmark line (a markdown table row with its header) of :func:`download_sizes`."""
    mb = lambda n: f"{n / 1e6:.1f} MB" if n is not None else "-"
    d = report["downloads"]
    names = [file_name(key) for key in ("zip", "glb", "zip_full")]
    header = (f"| pair | options | upload | {' | '.join(names)} | job on disk | "
              "disk / downloads | wall / CPU | load |\n|---|---|---|---|---|---|---|---|---|---|")
    row = (f"| {report['size']['width']}x{report['size']['height']} synthetic | "
           f"{json.dumps(report['options']) if report['options'] else 'defaults'} | {mb(report['upload_bytes'])} | "
           f"{' | '.join(mb(d.get(name)) for name in names)} | "
           f"{mb(report['disk_bytes'])} | {report['disk_over_downloads']} | "
           f"{report['wall_s']} s / {report['cpu_s']} s | {report['load']} |")
    return f"{header}\n{row}\n"


def write_downloads_report(out, report):
    """Write ``downloads.json`` and ``downloads.md`` into ``out``; return their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = out / "downloads.json", out / "downloads.md"
    paths[0].write_text(json.dumps(report, indent=2) + "\n")
    paths[1].write_text(markdown_line(report))
    return paths
