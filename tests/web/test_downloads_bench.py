"""tools.bench.downloads: the download-size case runs a real job through the job runner and reports its sizes."""

import json

from tools.bench.downloads import cached_pair, download_sizes, markdown_line, write_downloads_report

QUICK = {"initial_iterations": 1, "final_iterations": 1, "match_iterations": 1, "refine": False,
         "photometric": False}


def test_a_small_pair_through_the_job_runner(tmp_path):
    report = download_sizes(tmp_path, size=(384, 512), options=QUICK)
    assert report["state"] == "succeeded", report["error"]
    assert list(report["downloads"]) == ["material.glb", "result.zip"]
    assert report["disk_bytes"] >= sum(report["downloads"].values()) + report["upload_bytes"]
    assert report["disk_within_limit"] and report["zip_within_limit"]
    assert report["largest_files"] and report["size"] == {"width": 512, "height": 384}
    flash, noflash = cached_pair(tmp_path, (384, 512))          # made once, then read from the cache
    assert (tmp_path / "captures" / "downloads_384x512" / "flash.jpg").read_bytes() == flash
    json_path, md_path = write_downloads_report(tmp_path / "report", report)
    assert json.loads(json_path.read_text())["downloads"] == report["downloads"]
    line = markdown_line(report)
    assert md_path.read_text() == line and "512x384 synthetic" in line and line.count("\n") == 3
