"""tools.bench: the LPIPS figure, the ratios to the trivial answers, the tile-method targets and their summary, --seeds."""

import json
import os

import numpy as np
import pytest

from server.capture import Photo
from server.synth import MATERIALS, synth_capture

LPIPS_GRAPH = os.path.isfile(os.path.join(os.environ.get("SVBRDF_ONNX_MODELS", "onnx_models"), "lpips_vgg.onnx"))
needs_lpips = pytest.mark.skipif(not LPIPS_GRAPH, reason="the LPIPS graph is not exported "
                                                         "(SVBRDF_ONNX_MODELS/lpips_vgg.onnx)")


@pytest.fixture(scope="module")
def small(bench):
    """A 96 x 128 paint capture and its inputs."""
    capture = synth_capture(MATERIALS["paint"]((96, 128), rng=0), rng=0)
    inputs = bench.Inputs("paint", capture.camera, capture.flash_light, Photo.from_array(capture.flash))
    return inputs, capture


@needs_lpips
def test_lpips_is_zero_for_the_truth_at_any_albedo_scale_and_large_for_grey(bench, small):
    inputs, capture = small
    truth = capture.material
    figures, _ = bench.evaluate("pixel", truth, inputs, capture)
    assert figures["lpips"]["lpips"] < 1e-4 and figures["lpips"]["tiled"] is False
    half = truth.replace(diffuse=0.5 * truth.diffuse, specular=0.5 * truth.specular)   # Fresnel: not quite half
    figures, _ = bench.evaluate("pixel", half, inputs, capture)
    assert figures["lpips"]["radiance_scale"] == figures["lowpass_relighting"]["radiance_scale"]
    assert figures["lpips"]["radiance_scale"] == pytest.approx(2.0, rel=0.02)
    assert figures["lpips"]["lpips"] < 0.02
    grey = truth.replace(diffuse=np.full_like(truth.diffuse, truth.diffuse.mean()))
    tile = truth.crop(slice(10, 58), slice(20, 68))
    figures_grey, _ = bench.evaluate("pixel", grey, inputs, capture)
    figures_tile, _ = bench.evaluate("tile", tile, inputs, capture)
    assert figures_tile["lpips"]["tiled"] is True
    assert figures_tile["lpips"]["tile_shift"] == figures_tile["lowpass_relighting"]["tile_shift"]
    assert 0.05 < figures_grey["lpips"]["lpips"] and 0.0 < figures_tile["lpips"]["lpips"] < 1.0


def test_lpips_is_none_without_the_graph(bench, small, monkeypatch, tmp_path):
    monkeypatch.setenv("SVBRDF_ONNX_MODELS", str(tmp_path))
    inputs, capture = small
    figures, _ = bench.evaluate("tile", capture.material.crop(slice(0, 48), slice(0, 48)), inputs, capture)
    assert figures["lpips"]["lpips"] is None and "not found" in figures["lpips"]["error"]
    assert figures["lowpass_relighting"]["lowpass_rel_rmse_scaled"] >= 0


def _run(method, kind, case, seed, lowpass, lpips, family="periodic_mosaic"):
    return {"method": method, "kind": kind, "input": case, "source": "synthetic", "size": [96, 128], "seed": seed,
            "family": family, "status": "ok", "wall_time_s": 1.0, "peak_rss_mib": 100.0,
            "peak_rss_increase_mib": 20.0,
            "metrics": {"lowpass_relighting": {"lowpass_rel_rmse": 2 * lowpass, "lowpass_rel_rmse_scaled": lowpass},
                        "lpips": {"lpips": lpips}, "statistics": {}}}


def _runs():
    """Two seeds of two mosaic cases and one seed of a plastic: the trivial answers and a tile method ``t``."""
    runs = []
    for case, family, seeds in (("mosaic_a", "periodic_mosaic", (0, 1)), ("mosaic_b", "periodic_mosaic", (0, 1)),
                                ("plastic", "bumpy_plastic", (0,))):
        for seed in seeds:
            runs += [_run("best-homogeneous", "pixel", case, seed, 0.2, 0.5, family),
                     _run("flash-crop-tile", "tile", case, seed, 0.4, 0.4, family)]
    t = {("mosaic_a", 0): (0.10, 0.20), ("mosaic_a", 1): (0.18, 0.30),      # low-pass, LPIPS
         ("mosaic_b", 0): (0.14, 0.32), ("mosaic_b", 1): (0.14, 0.24), ("plastic", 0): (0.3, 0.2)}
    runs += [_run("t", "tile", case, seed, *values, "bumpy_plastic" if case == "plastic" else "periodic_mosaic")
             for (case, seed), values in t.items()]
    return runs


def test_ratios_to_each_trivial_answer_and_the_best(bench):
    runs = _runs()
    ratios = bench.baseline_ratios(runs)
    first = runs.index(next(r for r in runs if r["method"] == "t"))
    assert ratios[first] == pytest.approx({
        "lowpass_vs_photo_as_albedo": None, "lowpass_vs_best_homogeneous": 0.5, "lowpass_vs_flash_crop_tile": 0.25,
        "lpips_vs_best_homogeneous": 0.4, "lpips_vs_flash_crop_tile": 0.5, "lpips_vs_best_trivial": 0.5})
    # the seeds are separate inputs: seed 1 of mosaic_a is compared with the baselines of seed 1 only
    runs[1]["metrics"]["lpips"]["lpips"] = 0.8          # flash-crop-tile, mosaic_a, seed 0
    ratios = bench.baseline_ratios(runs)
    assert ratios[first]["lpips_vs_best_trivial"] == pytest.approx(0.4)        # now best-homogeneous's 0.5
    assert ratios[first + 1]["lpips_vs_best_trivial"] == pytest.approx(0.75)   # seed 1: 0.3 / 0.4
    del runs[0]["metrics"]["lpips"]                                           # best-homogeneous has no LPIPS
    ratios = bench.baseline_ratios(runs)
    assert ratios[first]["lpips_vs_best_trivial"] is None and ratios[first]["lpips_vs_flash_crop_tile"] is not None


def test_targets_per_case_and_family_over_seeds(bench):
    runs = bench.judged(_runs())
    t = [r for r in runs if r["method"] == "t"]
    assert [r["targets"] for r in t] == [
        {"lowpass_vs_best_homogeneous": True, "lpips_vs_best_trivial": True},      # 0.5, 0.5
        {"lowpass_vs_best_homogeneous": False, "lpips_vs_best_trivial": False},    # 0.9, 0.75
        {"lowpass_vs_best_homogeneous": True, "lpips_vs_best_trivial": False},     # 0.7, 0.8
        {"lowpass_vs_best_homogeneous": True, "lpips_vs_best_trivial": True},      # 0.7, 0.6
        {"lowpass_vs_best_homogeneous": False, "lpips_vs_best_trivial": True}]     # 1.5, 0.5
    summary = bench.target_summary(runs)
    assert summary["targets"] == {"lowpass_vs_best_homogeneous": 0.8, "lpips_vs_best_trivial": 0.7}
    mine = summary["methods"]["t"]
    a = mine["cases"]["mosaic_a"]
    assert a["family"] == "periodic_mosaic" and a["seeds"] == [0, 1]
    assert a["per_seed"]["lowpass_vs_best_homogeneous"] == pytest.approx([0.5, 0.9])
    assert a["per_seed"]["lpips"] == pytest.approx([0.2, 0.3])
    assert a["mean"] == pytest.approx({"lowpass": 0.14, "lpips": 0.25, "lowpass_vs_best_homogeneous": 0.7,
                                       "lpips_vs_best_trivial": 0.625})
    assert a["holds"] == {"lowpass_vs_best_homogeneous": True, "lpips_vs_best_trivial": True}
    assert a["seeds_holding"] == {"lowpass_vs_best_homogeneous": 1, "lpips_vs_best_trivial": 1}
    mosaic = mine["families"]["periodic_mosaic"]
    assert mosaic["cases"] == ["mosaic_a", "mosaic_b"] and mosaic["runs"] == 4
    assert mosaic["mean"]["lowpass_vs_best_homogeneous"] == pytest.approx(0.7)
    assert mosaic["mean"]["lpips_vs_best_trivial"] == pytest.approx((0.625 + 0.7) / 2)
    assert mosaic["holds"] == {"lowpass_vs_best_homogeneous": True, "lpips_vs_best_trivial": True}
    assert mosaic["runs_holding"] == {"lowpass_vs_best_homogeneous": 3, "lpips_vs_best_trivial": 2}
    assert mine["families"]["bumpy_plastic"]["holds"] == {"lowpass_vs_best_homogeneous": False,
                                                          "lpips_vs_best_trivial": True}
    assert summary["methods"]["best-homogeneous"]["families"]["periodic_mosaic"]["holds"][
        "lowpass_vs_best_homogeneous"] is False                                 # 1 > 0.8


def test_markdown_shows_the_targets_per_family_and_case(bench):
    meta = {"photos": {"flash": {"min": 1, "max": 1}, "guide": "unused"}, "description": "x"}
    report = {"created": "2026-01-01T00:00:00+00:00",
              "machine": {"platform": "Linux", "cpus": 2, "python": "3.11", "numpy": "2"},
              "settings": {"size": [96, 128], "materials": ["mosaic_a", "mosaic_b", "plastic"], "seeds": 2,
                           "methods": ["best-homogeneous", "flash-crop-tile", "t"], "real_dir": None,
                           "real_limit": None, "real_max_side": None},
              "methods": {"best-homogeneous": {"kind": "pixel", **meta}, "flash-crop-tile": {"kind": "tile", **meta},
                          "t": {"kind": "tile", **meta}},
              "runs": _runs()}
    text = bench.markdown(report)
    assert "2 capture seeds" in text
    targets = text.split("## Targets (tile methods)\n")[1].split("\n## ")[0].splitlines()
    assert "| t | periodic_mosaic | 2 | 4 | 0.14 | 0.265 | 0.7 | 0.662 | yes (3/4) | yes (2/4) |" in targets
    assert "| t | bumpy_plastic | 1 | 1 | 0.3 | 0.2 | 1.5 | 0.5 | no (0/1) | yes (1/1) |" in targets
    assert ("| t | mosaic_a | periodic_mosaic | 0, 1 | 0.14 (0.1, 0.18) | 0.25 (0.2, 0.3) | 0.7 (0.5, 0.9) "
            "| 0.625 (0.5, 0.75) | yes (1/2) | yes (1/2) |") in targets
    own = text.split("## t\n")[1].splitlines()
    row = next(line for line in own if line.startswith("| mosaic_a (seed 1) |"))
    assert "| 0.36 / 0.18 | 0.3 | n/a | 0.9 | 0.45 | 0.6 | 0.75 | 0.75 | n/a / yes | no / no |" in row


def test_seeds_end_to_end(bench, tmp_path):
    with pytest.raises(SystemExit):
        bench.build_parser().parse_args(["--seeds", "0"])
    status = bench.main(["--methods", "best-homogeneous,flash-crop-tile", "--materials", "plastic_red",
                         "--size", "256x192", "--no-real", "--no-progress", "--seeds", "2", "--out", str(tmp_path)])
    assert status == 0
    report = json.loads((tmp_path / "bench.json").read_text())
    assert report["settings"]["seeds"] == 2 and report["settings"]["materials"] == ["plastic_red"]
    runs = {(r["method"], r["seed"]): r for r in report["runs"]}
    assert set(runs) == {(m, k) for m in ("best-homogeneous", "flash-crop-tile") for k in (0, 1)}
    assert {r["family"] for r in runs.values()} == {"bumpy_plastic"}
    for (method, seed), run in runs.items():
        assert run["status"] == "ok", run.get("traceback")
        lpips = run["metrics"]["lpips"]
        assert (lpips["lpips"] is not None) == LPIPS_GRAPH
        assert lpips["radiance_scale"] == run["metrics"]["lowpass_relighting"]["radiance_scale"] or not LPIPS_GRAPH
        assert run["ratios"]["lowpass_vs_best_homogeneous"] == pytest.approx(
            run["metrics"]["lowpass_relighting"]["lowpass_rel_rmse_scaled"]
            / runs["best-homogeneous", seed]["metrics"]["lowpass_relighting"]["lowpass_rel_rmse_scaled"])
    if LPIPS_GRAPH:
        tile = runs["flash-crop-tile", 1]
        best = min(runs[m, 1]["metrics"]["lpips"]["lpips"] for m in ("best-homogeneous", "flash-crop-tile"))
        assert tile["ratios"]["lpips_vs_best_trivial"] == pytest.approx(tile["metrics"]["lpips"]["lpips"] / best)
        assert tile["metrics"]["lpips"]["tiled"] is True
    case = report["summary"]["methods"]["flash-crop-tile"]["cases"]["plastic_red"]
    assert case["seeds"] == [0, 1] and len(case["per_seed"]["lowpass"]) == 2
    assert case["per_seed"]["lowpass"][0] != case["per_seed"]["lowpass"][1]     # other noise, other answer
    first, second = (tmp_path / "captures" / name for name in ("plastic_red_192x256", "plastic_red_192x256_seed1"))
    assert (first / "capture.json").is_file() and (second / "capture.json").is_file()
    assert json.loads((second / "bench_key.json").read_text())["capture_seed"] == 1
    text = (tmp_path / "bench.md").read_text()
    assert "## Targets (tile methods)" in text and "| plastic_red (seed 1) |" in text
