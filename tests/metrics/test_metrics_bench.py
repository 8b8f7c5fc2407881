"""Smoke tests of the benchmark runner tools.bench (tiny sizes; the real benchmark is not a test)."""

import json
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def test_bench_smoke_writes_json_markdown_and_maps(bench, tmp_path):
    report = bench.run_bench(tmp_path, methods=["photo-as-albedo", "flash-crop-tile", "best-homogeneous"],
                             materials=["plastic_red"], size=(384, 512), real_dir=None, progress=False)
    saved = json.loads((tmp_path / "bench.json").read_text())
    assert saved == report
    assert {"format", "version", "created", "settings", "machine", "methods", "runs"} <= set(saved)
    assert saved["settings"]["materials"] == ["plastic_red"] and saved["settings"]["size"] == [384, 512]
    runs = {run["method"]: run for run in saved["runs"]}
    assert set(runs) == {"photo-as-albedo", "flash-crop-tile", "best-homogeneous"}
    for run in runs.values():
        assert run["status"] == "ok", run.get("traceback")
        assert run["input"] == "plastic_red" and run["source"] == "synthetic"
        assert run["wall_time_s"] > 0 and run["peak_rss_mib"] > 0 and run["peak_rss_increase_mib"] >= 0
        assert {"statistics", "input_rerender"} <= set(run["metrics"])
    pixel = runs["photo-as-albedo"]
    assert {"diffuse_rmse", "specular_rmse", "roughness_mae", "normal_angle_mean_deg", "normal_angle_p95_deg",
            "albedo_scale", "diffuse_rmse_scaled"} <= set(pixel["metrics"]["maps"])
    assert len(pixel["metrics"]["relighting"]["per_light"]) == 4
    assert pixel["result_size"] == [384, 512] and "alignment" in pixel["info"]
    for entry in pixel["error_maps"].values():
        assert (tmp_path / entry["file"]).is_file()
    assert {"diffuse", "normal_angle_deg", "relighting", "input_rerender"} <= set(pixel["error_maps"])
    assert runs["flash-crop-tile"]["result_size"] == [192, 192]
    assert pixel["ratios"]["relit_vs_photo_as_albedo"] == 1.0 and pixel["ratios"]["normal_vs_flat"] == 1.0
    homogeneous = runs["best-homogeneous"]
    assert homogeneous["ratios"]["relit_vs_best_homogeneous"] == 1.0 and homogeneous["info"]["fit_size"] == [48, 64]
    tile = runs["flash-crop-tile"]
    for run in runs.values():   # pixel and tile methods alike
        lowpass = run["metrics"]["lowpass_relighting"]
        assert lowpass["sigma_px"] == 32.0 and lowpass["tiled"] == (run is tile) and len(lowpass["per_light"]) == 4
        assert 0 <= lowpass["lowpass_rel_rmse_scaled"] <= lowpass["lowpass_rel_rmse"] + 1e-12   # s is least squares
    lowpass_and_lpips = {"lowpass_vs_photo_as_albedo", "lowpass_vs_best_homogeneous", "lowpass_vs_flash_crop_tile",
                         "lpips_vs_best_homogeneous", "lpips_vs_flash_crop_tile", "lpips_vs_best_trivial"}
    assert set(tile["ratios"]) == lowpass_and_lpips
    assert tile["ratios"]["lowpass_vs_best_homogeneous"] == pytest.approx(
        tile["metrics"]["lowpass_relighting"]["lowpass_rel_rmse_scaled"]
        / homogeneous["metrics"]["lowpass_relighting"]["lowpass_rel_rmse_scaled"])
    assert set(pixel["ratios"]) == {"relit_vs_photo_as_albedo", "relit_vs_best_homogeneous", "normal_vs_flat",
                                    *lowpass_and_lpips}
    assert pixel["metrics"]["input_rerender"]["flash"] == "nominal"
    assert (tmp_path / "captures" / "plastic_red_384x512" / "capture.json").is_file()
    text = (tmp_path / "bench.md").read_text()
    assert "## photo-as-albedo" in text and "## flash-crop-tile" in text
    assert "| plastic_red |" in text and "diffuse RMSE" in text and "relit spectrum log-RMSE" in text
    assert "low-pass relit rel. RMSE" in text.split("## flash-crop-tile")[1] and "low-pass / homog." in text
    assert "low-pass relit rel. RMSE" in text.split("## photo-as-albedo")[1].split("## flash-crop-tile")[0]
    assert "at 512x384 (width x height)" in text


def test_bench_reuses_cached_captures(bench, tmp_path):
    first = bench.synthetic_inputs(tmp_path, (48, 64), ["leather_brown"])
    stamp = (tmp_path / "captures" / "leather_brown_48x64" / "capture.json").stat().st_mtime_ns
    second = bench.synthetic_inputs(tmp_path, (48, 64), ["leather_brown"])
    assert (tmp_path / "captures" / "leather_brown_48x64" / "capture.json").stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(first[0][0].flash.linear, second[0][0].flash.linear)
    np.testing.assert_array_equal(first[0][1].material.diffuse, second[0][1].material.diffuse)


def test_bench_rejects_unknown_names(bench, tmp_path):
    with pytest.raises(ValueError, match="unknown methods"):
        bench.run_bench(tmp_path, methods=["nope"], materials=[], real_dir=None, progress=False)
    with pytest.raises(ValueError, match="unknown materials"):
        bench.synthetic_inputs(tmp_path, (48, 64), ["nope"])


def test_bench_cli_help_and_list(bench, capsys):
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--help"])
    assert exit_info.value.code == 0
    assert "--quick" in capsys.readouterr().out
    assert bench.main(["--list"]) == 0
    listing = capsys.readouterr().out
    assert "photo-as-albedo" in listing and "plastic_red" in listing


def test_bench_size_is_width_by_height_like_the_cli(bench, monkeypatch, tmp_path, capsys):
    calls = []
    monkeypatch.setattr(bench.cli, "run_bench", lambda out, **options: calls.append(options) or {"runs": []})
    assert bench.main(["--size", "128x96", "--out", str(tmp_path), "--no-real", "--no-progress"]) == 0
    assert bench.main(["--quick", "--out", str(tmp_path), "--no-real", "--no-progress"]) == 0
    assert bench.main(["--out", str(tmp_path), "--no-real", "--no-progress"]) == 0
    assert [call["size"] for call in calls] == [(96, 128), bench.QUICK_SIZE, bench.DEFAULT_SIZE]   # (rows, cols)
    assert bench.DEFAULT_SIZE == (768, 1024)
    with pytest.raises(SystemExit):
        bench.main(["--size", "8x8"])
    assert "at least 16x16" in capsys.readouterr().err


def test_bench_real_inputs_load(bench):
    assert bench.DEFAULT_REAL == REPO / "tests" / "data" / "real"
    found = {inputs.name: inputs for inputs in bench.real_inputs(bench.DEFAULT_REAL, limit=1, max_side=64)}
    towel = found["real/flash_pair_towel"]
    assert towel.available == {"flash", "noflash"} and max(towel.flash.linear.shape[:2]) == 64
    single = [inputs for name, inputs in found.items() if name.startswith("real/flash_single/")]
    assert len(single) == 1 and single[0].available == {"flash"}
    assert single[0].camera.width == single[0].flash.width
