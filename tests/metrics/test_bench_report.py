"""tools.bench.report (JSON, markdown, error-map images) and tools.bench.measure, on hand-made records."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image


def _report(runs):
    return {"created": "2026-01-01T00:00:00+00:00",
            "machine": {"platform": "Linux", "cpus": 2, "python": "3.11", "numpy": "2"},
            "settings": {"size": [96, 128], "materials": ["plastic_red"], "methods": ["m", "idle"],
                         "real_dir": None, "real_limit": None, "real_max_side": None},
            "methods": {"m": {"kind": "pixel", "photos": {"flash": {"min": 1, "max": 1}, "guide": "unused"}, "description": "a method"},
                        "idle": {"kind": "tile", "photos": {"flash": {"min": 1, "max": 1}, "guide": "required"}, "description": "never run"}},
            "runs": runs}


def _run(name, diffuse_rmse, wall):
    return {"method": "m", "input": name, "source": "synthetic", "size": [96, 128], "status": "ok",
            "wall_time_s": wall, "peak_rss_mib": 100.0, "peak_rss_increase_mib": 20.0,
            "metrics": {"maps": {"diffuse_rmse": diffuse_rmse, "diffuse_rmse_scaled": diffuse_rmse / 2}}}


def test_jsonable_gives_plain_json_types(bench):
    value = {1: (np.float32(0.5), np.int64(3), np.bool_(True)), "a": np.arange(2), "nan": float("nan"),
             "inf": np.float64(np.inf), "path": Path("x/y")}
    plain = bench.report.jsonable(value)
    assert plain == {"1": [0.5, 3, True], "a": [0, 1], "nan": None, "inf": None, "path": "x/y"}
    assert json.loads(json.dumps(plain, allow_nan=False)) == plain


def test_markdown_tables_means_failures_and_idle_methods(bench):
    failed = {"method": "m", "input": "leather_brown", "source": "synthetic", "size": [96, 128],
              "status": "error", "error": "ValueError: boom"}
    text = bench.markdown(_report([_run("plastic_red", 0.2, 1.0), _run("fabric_red_plain", 0.4, 3.0), failed]))
    assert "## m" in text and "pixel method, takes one flash photo: a method." in text
    assert "| plastic_red | 0.2 / 0.1 |" in text and "| fabric_red_plain | 0.4 / 0.2 |" in text
    assert "| **mean** | 0.3 / 0.15 |" in text and "| 2 | 100 (+20) |" in text   # mean time, memory
    assert "- **failed** on `leather_brown`: ValueError: boom" in text
    assert "## idle" in text and "No input had the photos this method needs." in text
    assert "at 128x96 (width x height)" in text and "Real: skipped." in text


def test_write_report_writes_what_it_returns(bench, tmp_path):
    report = _report([_run("plastic_red", np.float32(0.25), float("nan"))])
    written = bench.write_report(tmp_path, report)
    assert json.loads((tmp_path / "bench.json").read_text()) == written
    assert written["runs"][0]["wall_time_s"] is None
    assert (tmp_path / "bench.md").read_text() == bench.markdown(written)


def test_write_error_maps(bench, tmp_path):
    error = np.linspace(0.0, 1.0, 12, dtype=np.float32).reshape(3, 4)
    written = bench.report.write_error_maps(tmp_path, "m", "real/towel", {"diffuse": (error, 0.5),
                                                                          "relit": (error, None)})
    assert written == {"diffuse": {"file": "maps/m/real_towel/diffuse.png", "vmax": 0.5},
                       "relit": {"file": "maps/m/real_towel/relit.png", "vmax": None}}
    for entry in written.values():
        with Image.open(tmp_path / entry["file"]) as image:
            assert image.size == (4, 3) and image.mode == "RGB"


def test_measured_call_returns_the_output_and_its_cost(bench):
    output, measures = bench.measure.measured_call(np.ones, (256, 1024))     # 2 MiB
    assert output.shape == (256, 1024)
    assert measures["wall_time_s"] > 0 and measures["peak_rss_mib"] > 0 and measures["peak_rss_increase_mib"] >= 0
    assert measures["peak_rss_source"] in {"VmHWM", "ru_maxrss"}
    if sys.platform.startswith("linux"):
        assert bench.measure.status_mib("VmRSS") > 0
    assert bench.measure.status_mib("NoSuchField") is None


def _pixel_run(method, relit, normal, name="mosaic_gold_scales"):
    return {"method": method, "kind": "pixel", "input": name, "source": "synthetic", "size": [96, 128],
            "status": "ok", "wall_time_s": 1.0, "peak_rss_mib": 100.0, "peak_rss_increase_mib": 20.0,
            "metrics": {"relighting": {"relative_rmse": 2 * relit, "relative_rmse_scaled": relit},
                        "maps": {"normal_angle_mean_deg": normal}}}


def test_baseline_ratios_and_their_columns(bench):
    runs = [_pixel_run("photo-as-albedo", 0.5, 8.0), _pixel_run("best-homogeneous", 0.4, 8.0),
            _pixel_run("m", 0.2, 10.0), _pixel_run("m", 0.3, 4.0, name="plaster_fine_bumps")]
    ratios = bench.baseline_ratios(runs)
    relit = ("relit_vs_photo_as_albedo", "relit_vs_best_homogeneous", "normal_vs_flat")
    assert {k: ratios[0][k] for k in relit} == {"relit_vs_photo_as_albedo": 1.0, "relit_vs_best_homogeneous": 1.25,
                                                "normal_vs_flat": 1.0}
    assert {k: ratios[2][k] for k in relit} == pytest.approx({"relit_vs_photo_as_albedo": 0.4,
                                                              "relit_vs_best_homogeneous": 0.5, "normal_vs_flat": 1.25})
    assert set(ratios[3].values()) == {None}        # no baseline on that input
    assert ratios[2]["lowpass_vs_best_homogeneous"] is None and ratios[2]["lpips_vs_best_trivial"] is None
    report = _report(runs)
    report["methods"] = {name: {"kind": "pixel", "photos": {"flash": {"min": 1, "max": 1}, "guide": "unused"}, "description": name}
                         for name in ("photo-as-albedo", "best-homogeneous", "m")}
    text = bench.markdown(report)
    header = next(line for line in text.splitlines() if line.startswith("| input |"))
    for column in ("relit / photo-as-albedo", "relit / best-homogeneous", "normal ° / flat",
                   "beats photo / homog. / flat"):
        assert f" {column} |" in header
    own = text.split("## m\n")[1].splitlines()
    row = next(line for line in own if line.startswith("| mosaic_gold_scales |"))
    assert row.endswith("| 0.4 | 0.5 | 1.25 | yes / yes / no | n/a | n/a | n/a / n/a | 1 | 100 (+20) |")
    row = next(line for line in own if line.startswith("| plaster_fine_bumps |"))
    assert row.endswith("| n/a | n/a | n/a | n/a / n/a / n/a | n/a | n/a | n/a / n/a | 1 | 100 (+20) |")


def test_real_tables_say_which_flash(bench):
    real = {"method": "m", "input": "real/towel", "source": "real", "size": [96, 128], "status": "ok",
            "wall_time_s": 1.0, "peak_rss_mib": 100.0, "peak_rss_increase_mib": 20.0,
            "metrics": {"input_rerender": {"relative_rmse": 0.3, "relative_rmse_scaled": 0.2, "flash": "fitted"}}}
    text = bench.markdown(_report([real, {**real, "input": "real/other"}]))
    assert "| real/towel (128x96) | 0.3 / 0.2 | fitted | 1 | 100 (+20) |" in text
    assert "| **mean** | 0.3 / 0.2 |  | 1 | 100 (+20) |" in text


def _tile_run(method, lowpass, name="mosaic_gold_scales"):
    return {"method": method, "kind": "tile", "input": name, "source": "synthetic", "size": [96, 128],
            "status": "ok", "wall_time_s": 1.0, "peak_rss_mib": 100.0, "peak_rss_increase_mib": 20.0,
            "metrics": {"lowpass_relighting": {"lowpass_rel_rmse": 2 * lowpass, "lowpass_rel_rmse_scaled": lowpass},
                        "statistics": {}}}


def test_tile_methods_get_low_pass_ratios_and_columns(bench):
    photo, homogeneous = _pixel_run("photo-as-albedo", 0.5, 8.0), _pixel_run("best-homogeneous", 0.4, 8.0)
    photo["metrics"]["lowpass_relighting"] = {"lowpass_rel_rmse": 0.6, "lowpass_rel_rmse_scaled": 0.3}
    homogeneous["metrics"]["lowpass_relighting"] = {"lowpass_rel_rmse": 0.4, "lowpass_rel_rmse_scaled": 0.2}
    runs = [photo, homogeneous, _tile_run("t", 0.1), _tile_run("t", 0.1, name="plaster_fine_bumps"),
            {**_tile_run("t", 0.1, name="real/towel"), "source": "real"}]
    ratios = bench.baseline_ratios(runs)
    assert set(ratios[2]) == {"lowpass_vs_photo_as_albedo", "lowpass_vs_best_homogeneous",
                              "lowpass_vs_flash_crop_tile", "lpips_vs_best_homogeneous", "lpips_vs_flash_crop_tile",
                              "lpips_vs_best_trivial"}
    assert {k: ratios[2][k] for k in ("lowpass_vs_photo_as_albedo", "lowpass_vs_best_homogeneous")} == pytest.approx(
        {"lowpass_vs_photo_as_albedo": 1 / 3, "lowpass_vs_best_homogeneous": 0.5})
    assert set(ratios[3].values()) == {None}
    assert ratios[4] is None
    assert ratios[0]["relit_vs_photo_as_albedo"] == 1.0 and ratios[0]["relit_vs_best_homogeneous"] == 1.25
    report = _report(runs[:4])
    report["methods"] = {"photo-as-albedo": {"kind": "pixel", "photos": {"flash": {"min": 1, "max": 1}, "guide": "unused"}, "description": "photo"},
                         "best-homogeneous": {"kind": "pixel", "photos": {"flash": {"min": 1, "max": 1}, "guide": "unused"}, "description": "homog"},
                         "t": {"kind": "tile", "photos": {"flash": {"min": 1, "max": 1}, "guide": "unused"}, "description": "a tile method"}}
    text = bench.markdown(report)
    own = text.split("## t\n")[1].splitlines()
    header = next(line for line in own if line.startswith("| input |"))
    assert header.endswith("| low-pass relit rel. RMSE | LPIPS | low-pass / photo-as-albedo | low-pass / homog. "
                           "| low-pass / crop tile | LPIPS / homog. | LPIPS / crop tile | LPIPS / best trivial "
                           "| beats photo / homog. | targets <= 0.8 / <= 0.7 | time s | peak RSS MiB (+call) |")
    row = next(line for line in own if line.startswith("| mosaic_gold_scales |"))
    assert row.endswith("| 0.2 / 0.1 | n/a | 0.333 | 0.5 | n/a | n/a | n/a | n/a | yes / yes | yes / n/a | 1 "
                        "| 100 (+20) |")
    row = next(line for line in own if line.startswith("| plaster_fine_bumps |"))
    assert row.endswith("| 0.2 / 0.1 | n/a | n/a | n/a | n/a | n/a | n/a | n/a | n/a / n/a | n/a / n/a | 1 "
                        "| 100 (+20) |")
    pixel = text.split("## best-homogeneous\n")[1].split("## t\n")[0]
    assert "| low-pass relit rel. RMSE |" in pixel and "| 0.4 / 0.2 |" in pixel
