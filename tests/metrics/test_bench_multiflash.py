"""tools.bench.multiflash: the mapping onto the truth, the scoring with an oracle, the trivial answers, the runner."""

import json
import os
import textwrap

import cv2
import numpy as np
import pytest

from server.material import SVBRDF, render
from server.methods import METHODS
from server.synth import Degradations, synth_handheld, texel_points

from tools.bench.multiflash import (Case, cases, in_plane_rotation, main, make_capture, onto_truth, oracle_grid,
                                    oracle_result, registration_figures, run_multiflash, score, truth_to_result)
from tools.bench.multiflash.trivial import best_homogeneous, mean_photo, rectify

PHOTO = (128, 96)


@pytest.fixture(scope="module")
def capture():
    """A plastic's hand-held capture: 3 photos of 128 x 96 px, a 64 x 64 truth, four held-out shots."""
    return make_capture(Case("bumpy_plastic", "plastic_red", 3, 0), PHOTO)


def _mapped(capture, result):
    registration = result.info["registration"]
    placement = truth_to_result(registration["texel_to_photo"][0], capture.shots[0].homography)
    maps, covered = onto_truth(result.svbrdf, placement, capture.material.shape, result.extra_images["photo_share"])
    return placement, maps, covered


def test_in_plane_rotation_of_a_turned_grid():
    theta = np.radians(25.0)
    turn = np.array([[np.cos(theta), np.sin(theta), 3.0], [-np.sin(theta), np.cos(theta), -2.0], [0, 0, 1]])
    np.testing.assert_allclose(in_plane_rotation(turn, (4, 5)), theta)   # rows run down: world +theta


def test_the_mapping_back_is_exactly_the_inverse_of_the_oracle_grid(capture):
    result = oracle_result(capture)
    q, _ = oracle_grid(capture.material.shape, capture.texel_size, result.svbrdf.shape, scale=0.5)
    placement, _, _ = _mapped(capture, result)
    product = placement @ q
    np.testing.assert_allclose(product / product[2, 2], np.eye(3), atol=1e-9)


def test_an_oracle_on_whole_texels_maps_back_exactly(capture):
    """A grid turned by 90 degrees and shifted by whole texels: every map comes back unchanged, normals turned back."""
    t = capture.texel_size
    result = oracle_result(capture, shape=(40, 32), scale=1.0, rotation_deg=90.0, shift_m=(3 * t, -5 * t))
    _, maps, covered = _mapped(capture, result)
    truth = capture.material
    assert 0.2 < covered.mean() < 0.7
    for name in ("diffuse", "specular", "roughness", "normal"):
        np.testing.assert_allclose(getattr(maps, name)[covered], getattr(truth, name)[covered], atol=2e-6)
    figures = score(maps, covered, capture, lpips=False)
    assert figures["relit_rel_rmse"] < 1e-4 and figures["normal_error_deg"] < 1e-3
    assert figures["radiance_scale"] == pytest.approx(1.0, abs=1e-4)


def test_the_oracle_scores_near_perfect_and_the_trivial_answers_worse(capture):
    _, maps, covered = _mapped(capture, oracle_result(capture))
    oracle = score(maps, covered, capture, lpips=False)
    assert oracle["relit_rel_rmse"] < 0.03 and oracle["relit_lowpass_rel_rmse"] < 0.005
    assert oracle["normal_error_deg"] < 0.3 and oracle["diffuse_rmse_scaled"] < 0.005
    rectified = rectify(capture)
    for answer in (mean_photo, best_homogeneous):
        maps, _ = answer(capture, rectified)
        trivial = score(maps, covered, capture, lpips=False)
        assert trivial["relit_rel_rmse"] > 5 * oracle["relit_rel_rmse"]
        assert trivial["normal_error_deg"] > 5 * oracle["normal_error_deg"]


@pytest.mark.skipif(not os.path.isfile(os.path.join(os.environ.get("SVBRDF_ONNX_MODELS", "onnx_models"),
                                                    "lpips_vgg.onnx")),
                    reason="the LPIPS graph is not exported (SVBRDF_ONNX_MODELS/lpips_vgg.onnx)")
def test_lpips_of_the_oracle_is_small_and_of_a_flat_grey_large(capture):
    _, maps, covered = _mapped(capture, oracle_result(capture))
    grey = SVBRDF.constant(capture.material.shape, diffuse=0.3)
    assert score(maps, covered, capture)["lpips"] < 0.1 < score(grey, covered, capture)["lpips"]


def test_registration_figures_of_the_oracle_are_zero_and_a_shift_shows(capture):
    result = oracle_result(capture)
    placement, _, covered = _mapped(capture, result)
    registration = result.info["registration"]
    figures = registration_figures(registration, capture, placement, covered, result.svbrdf.shape)
    assert figures["frame"]["scale"] == pytest.approx(1.0) and figures["frame"]["rotation_deg"] == pytest.approx(-30)
    for photo in figures["photos"]:
        assert photo["misregistration_rms_px"] < 1e-6 and photo["camera_direction_error_deg"] < 1e-6
        assert photo["distance_ratio_error"] < 1e-9
    moved = [np.asarray(m) for m in registration["texel_to_photo"]]
    moved[1] = np.array([[1.0, 0, 2.0], [0, 1, 0], [0, 0, 1]]) @ moved[1]        # photo 1 two pixels off
    off = registration_figures(dict(registration, texel_to_photo=moved), capture, placement, covered,
                               result.svbrdf.shape)
    assert off["photos"][1]["misregistration_rms_px"] == pytest.approx(2.0 * 1024 / PHOTO[0], rel=1e-6)
    assert off["photos"][2]["misregistration_rms_px"] < 1e-6


def test_rectified_photos_line_up_with_the_truth(capture):
    """Each photo on the truth grid looks like the truth's texture-space render from that camera, exposed."""
    rectified = rectify(capture)
    assert rectified.images.shape == (3,) + capture.material.shape + (3,)
    assert rectified.valid.mean() > 0.9
    points = texel_points(capture.material.shape, capture.texel_size)
    blur = lambda image: cv2.GaussianBlur(image.mean(axis=-1), (0, 0), 2.0)
    for image, valid, shot in zip(rectified.images, rectified.valid, capture.shots):
        expected = shot.exposure * render(capture.material, points, shot.C, shot.light)
        assert np.corrcoef(blur(image)[valid], blur(expected)[valid])[0, 1] > 0.9


def test_best_homogeneous_recovers_a_constant_material():
    material = SVBRDF.constant((48, 48), diffuse=(0.3, 0.2, 0.1), specular=0.04, roughness=0.35)
    cap = synth_handheld(material, n_photos=3, rng=1, photo_size=PHOTO, degrade=Degradations.none(),
                         guide=False, n_heldout=0)
    maps, info = best_homogeneous(cap, rectify(cap))
    assert info["roughness"] == pytest.approx(0.35, abs=0.02)
    ratio = np.asarray(info["diffuse"]) / np.mean(info["specular"])
    np.testing.assert_allclose(ratio, np.array([0.3, 0.2, 0.1]) / 0.04, rtol=0.05)
    exposures = np.array([s.exposure for s in cap.shots])
    np.testing.assert_allclose(info["gains"], exposures / exposures[0], rtol=0.02)


def test_mean_photo_recovers_a_diffuse_albedo():
    rows, cols = np.mgrid[0:48, 0:48] * (2 * np.pi / 24)           # smooth and periodic over the sample
    albedo = np.stack([0.3 + 0.15 * np.sin(cols) * np.cos(rows), 0.3 + 0.1 * np.cos(cols), np.full_like(cols, 0.2)],
                      axis=-1).astype(np.float32)
    material = SVBRDF.constant((48, 48), specular=0.0).replace(diffuse=albedo)
    cap = synth_handheld(material, n_photos=3, rng=1, photo_size=PHOTO, degrade=Degradations.none(),
                         guide=False, n_heldout=1)
    maps, info = mean_photo(cap, rectify(cap))
    scale = np.sum(maps.diffuse * albedo) / np.sum(maps.diffuse**2)
    inner = (slice(4, -4), slice(4, -4))
    assert np.sqrt(np.mean((scale * maps.diffuse - albedo)[inner] ** 2)) < 0.02
    exposures = np.array([s.exposure for s in cap.shots])
    np.testing.assert_allclose(info["gains"], exposures[0] / exposures, rtol=0.05)


STUB_OPTIONS = '''
from server.methods import PhotoNeeds

INPUTS = "photos"
PHOTOS = PhotoNeeds(flash_min=1, flash_max=12, guide="unused")
KIND = "pixel"
DESCRIPTION = "stub multi-flash: grey maps on photo 0's grid, every photo reported as photo 0"
OPTIONS = ()
STAGES = {"fit": "Making grey maps"}
'''

STUB_METHOD = '''
import numpy as np

from server.material import SVBRDF
from server.methods import FitResult


def fit(capture, *, progress=None):
    photo = capture.photo
    maps = SVBRDF.constant((photo.height, photo.width), diffuse=0.3, specular=0.04, roughness=0.5)
    photos = [{"name": str(i), "camera_position": [0.0, 0.0, 1.0], "distance_ratio": 1.0}
              for i in range(len(capture.flash))]
    registration = {"reference": 0, "texel_size": 1.0 / photo.width, "units": "reference distance",
                    "texel_to_photo": [np.eye(3).tolist()] * len(capture.flash), "photos": photos}
    return FitResult(maps, extra_images={"photo_share": np.ones(maps.shape, np.float32)},
                     info={"registration": registration, "geometry": capture.geometry is not None})
'''

STUB_COMMAND = '''
from server.command_line import photo_method_command

register = photo_method_command("mfstub", help="stub", description="A stub multi-flash method.",
                                summary=lambda result, written, output: "")
'''


@pytest.fixture
def stub(tmp_path_factory, monkeypatch):
    """A stub photo method ``mfstub`` in a temporary package with an entry point (the child processes see it)."""
    root = tmp_path_factory.mktemp("mfstub")
    package = root / "mfstub_method"
    package.mkdir()
    (package / "__init__.py").write_text('"""A stub multi-flash method."""\n')
    for name, text in (("options", STUB_OPTIONS), ("method", STUB_METHOD), ("command", STUB_COMMAND)):
        (package / f"{name}.py").write_text(textwrap.dedent(text).lstrip())
    info = root / "mfstub_method-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mfstub-method\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[svbrdf.methods]\nmfstub = mfstub_method\n")
    monkeypatch.syspath_prepend(str(root))
    METHODS.refresh()
    yield "mfstub"
    monkeypatch.undo()
    METHODS.refresh()


def test_the_runner_end_to_end_with_a_stub_method(stub, tmp_path):
    report = run_multiflash(tmp_path, families=["paint"], ks=[2], seeds=[0], photo_size=(192, 144), method=stub,
                            trivial=("mean-photo", "best-homogeneous"), oracle=True, lpips=False, geometry=True,
                            progress=False)
    answers = {r["answer"]: r for r in report["runs"]}
    assert set(answers) == {"mfstub", "mean-photo", "best-homogeneous", "oracle"}
    assert all(r["status"] == "ok" for r in answers.values())
    method = answers["mfstub"]
    assert method["wall_time_s"] > 0 and method["peak_rss_mib"] > 0 and method["result_shape"] == [144, 192]
    assert method["figures"]["scored_fraction"] > 0 and "registration" in method and method["capture_s"] > 0
    assert method["info"]["geometry"] is True                                # the capture.json reached the method
    assert answers["oracle"]["ratios"]["relit_rel_rmse"] < 1 and method["ratios"]["relit_rel_rmse"] is not None
    assert json.loads((tmp_path / "multiflash.json").read_text())["settings"]["method"] == "mfstub"
    text = (tmp_path / "multiflash.md").read_text()
    assert "## Per K" in text and "## Per family at K = 2" in text and "## Registration" in text
    assert (tmp_path / "contact_sheet.png").stat().st_size > 0
    assert (tmp_path / "captures" / "paint_blue_k2_s0" / "truth.json").is_file()


@pytest.mark.slow
def test_the_runner_with_the_real_multiflash_method(tmp_path):
    if "multiflash" not in METHODS:
        pytest.skip("multiflash is not in server.methods.METHODS yet (the method is being written); "
                    "the runner is covered end to end by the stub-method test")
    try:
        METHODS["multiflash"].load()
    except ImportError as error:
        pytest.skip(f"multiflash is registered but not importable yet ({error}); the stub-method test covers "
                    "the runner")
    report = run_multiflash(tmp_path, families=["bumpy_plastic"], ks=[2], seeds=[0], photo_size=(512, 384),
                            trivial=(), lpips=False, progress=False)
    (run,) = report["runs"]
    assert run["status"] == "ok", run["error"]
    assert run["figures"]["covered_fraction"] > 0 and run["registration"]["photos"][1]["misregistration_rms_px"] < 5


def test_the_command_line_refuses_an_unknown_method_and_family(tmp_path, capsys):
    assert main(["--method", "no-such-method", "--no-progress", "-o", str(tmp_path)]) == 2
    assert "unknown method 'no-such-method'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown families"):
        cases(["marble"])
