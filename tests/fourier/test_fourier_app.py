"""The desktop app runs a whole simulated session headless (SDL dummy driver): calibration, capture, solve, export.

Screenshots of every screen are kept in ``$RIG_SCREENSHOTS`` when set (CI artefacts), else in the test's tmp dir.
"""

import json
import os
import pathlib
import sys

import cv2
import numpy as np
import pytest

pytest.importorskip("pygame")

from server import cli  # noqa: E402
from server.fourier import SAMPLES, default_rig  # noqa: E402
from tools.rig import calibration  # noqa: E402
from tools.rig.app import SCREENS, Settings, Workflow  # noqa: E402
from tools.rig.cameras import SimulatedCamera  # noqa: E402

ARGS = ["--size", "16", "--frames", "2", "--monitor", "320x180", "--pitch-mm", "1.66", "--auto", "--windowed"]


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")


def test_full_simulated_session(tmp_path, capsys):
    shots = pathlib.Path(os.environ.get("RIG_SCREENSHOTS", tmp_path / "screens"))
    out = tmp_path / "run"
    assert cli.main(["rig", "app", "-o", str(out), "--screenshots", str(shots)] + ARGS) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["calibration"]["intrinsics_rms_px"] < 0.5 and abs(report["calibration"]["radiance"] - 1) < 0.05
    manifest = json.loads((out / "session" / "session.json").read_text())
    assert len(manifest["photos"]) == 37 and manifest["camera"]["backend"] == "simulated"
    assert manifest["version"] == 2 and manifest["white_level"] == 65535 and manifest["black_level"] == 1024
    photo = cv2.imread(str(out / "session" / manifest["photos"]["0"][0]), cv2.IMREAD_UNCHANGED)
    assert photo.dtype == np.uint16 and photo.shape[0] * photo.shape[1] < 800 * 600 / 4   # cropped to the sample
    assert json.loads((out / "result" / "svbrdf.json").read_text())["conventions"]["albedo_scale"]["calibrated"]
    assert (out / "result" / "material.gltf").is_file() and (out / "result" / "confidence.png").is_file()
    names = {p.stem.split("_", 1)[1] for p in shots.glob("*.png")}
    assert set(SCREENS) <= names


def test_without_pygame_the_app_says_so_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pygame", None)          # what `import pygame` finds when it is not installed
    assert cli.main(["rig", "app", "-o", str(tmp_path / "run")] + ARGS) == 2
    err = capsys.readouterr().err.strip()
    assert "needs pygame" in err and "svbrdf-capture[rig]" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "run").exists()


class _NoDisplay:
    def guide(self, *args, **kwargs):
        pass

    show = frames = guide


def _workflow(tmp_path, **camera_options):
    settings = Settings(monitor_px=(320, 180), pixel_pitch_m=1.66e-3, sample_shape=(8, 8), n_frames=1)
    rig = default_rig(monitor_size_m=(320 * 1.66e-3, 180 * 1.66e-3), monitor_px=(320, 180))
    camera = SimulatedCamera(rig, SAMPLES["mix"]((16, 16), rng=1).crop(slice(0, 8), slice(0, 8)), 0.05,
                             board=settings.board, monitor_board=settings.monitor_board(), spots=settings.spots(),
                             **camera_options)
    return Workflow(camera, _NoDisplay(), settings, tmp_path), rig


def test_calibration_recovers_the_rig(tmp_path):
    flow, rig = _workflow(tmp_path)
    flow.intrinsics()
    flow.sample_plane()
    geometry = flow.monitor_pose()
    assert np.linalg.norm(np.subtract(geometry["eye"], rig.eye)) < 0.005
    assert np.linalg.norm(np.subtract(geometry["monitor_centre"], rig.monitor_centre)) < 0.005
    assert np.degrees(np.arccos(np.dot(geometry["monitor_v"], rig.monitor_v))) < 2
    emission, radiance = flow.emission()
    assert abs(radiance - rig.radiance) < 0.05


def test_calibration_that_does_not_converge(tmp_path):
    flow, _ = _workflow(tmp_path)
    flow.camera.capture = lambda shot, exposure_s=1.0: np.full((600, 800, 3), 0.5, np.float32)   # a blank wall
    with pytest.raises(calibration.CalibrationError, match="found in only 0"):
        flow.intrinsics()


def test_an_interrupted_capture_leaves_nothing(tmp_path):
    flow, _ = _workflow(tmp_path)
    flow.intrinsics()
    flow.sample_plane()
    flow.monitor_pose()
    flow.emission()
    calls = {"n": 0}
    shoot = flow.camera.capture

    def failing(shot, exposure_s=1.0):
        calls["n"] += 1
        if calls["n"] > 5:
            raise RuntimeError("camera unplugged")
        return shoot(shot, exposure_s=exposure_s)

    flow.camera.capture = failing
    with pytest.raises(RuntimeError, match="unplugged"):
        flow.capture()
    assert not (tmp_path / "session").exists() and not (tmp_path / "session.part").exists()


def test_manual_camera_imports_the_new_photo(tmp_path):
    from PIL import Image

    from tools.rig.cameras import ManualCamera, Shot

    (tmp_path / "old.png").write_bytes(b"")            # files already there are not imported
    messages = []

    def operator(message):
        messages.append(message)
        Image.fromarray(np.full((6, 8, 3), 128, np.uint8)).save(tmp_path / "IMG_0001.png")

    camera = ManualCamera(tmp_path, prompt=operator, timeout_s=5, poll_s=0.01)
    photo = camera.capture(Shot("pattern", 3, 1), exposure_s=2)
    assert photo.shape == (6, 8, 3) and photo.dtype == np.float32
    assert "press the shutter" in messages[0]


def test_camera_backends_fail_clearly(tmp_path):
    from tools.rig.cameras import CameraError, ManualCamera, Shot, open_camera

    with pytest.raises(ValueError, match="camera must be one of"):
        open_camera("webcam")
    with pytest.raises(CameraError, match="does not exist"):
        ManualCamera(tmp_path / "nowhere")
    camera = ManualCamera(tmp_path, prompt=lambda m: None, timeout_s=0.05, poll_s=0.01)
    with pytest.raises(CameraError, match="no new photo"):
        camera.capture(Shot("pattern"))
    import importlib.util

    if importlib.util.find_spec("gphoto2") is None:
        with pytest.raises(CameraError, match="gphoto2"):
            open_camera("gphoto2")
