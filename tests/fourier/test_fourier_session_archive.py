"""Session archives (pack / unpack), read_session's limits, and solving a session folder locally."""

import io
import json
import warnings
import zipfile

import cv2
import numpy as np
import pytest

from server import cli
from server.fourier import FREQUENCIES, RigDataError, default_rig
from server.fourier.session import pack_session, read_session, unpack_session, write_session
from server.methods import OptionError
from server.reconstruct import reconstruct

FREQ = FREQUENCIES[:3]


@pytest.fixture
def tiny(tmp_path):
    """A 4 x 4 session of 3 frequencies, float .npy photos (random: these tests read files, they do not solve)."""
    photos = np.random.default_rng(0).uniform(0.1, 0.5, (3, 4, 4, 4, 3)).astype(np.float32)
    return write_session(tmp_path / "tiny", photos, default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05,
                         photo_format="npy")


def _zip(members, method=zipfile.ZIP_DEFLATED):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as zf:
        for name, data in members:
            zf.writestr(name, data)
    return buf.getvalue()


def _edit(folder, change):
    manifest = json.loads((folder / "session.json").read_text())
    change(manifest)
    (folder / "session.json").write_text(json.dumps(manifest))


def test_pack_and_unpack_round_trip(tiny, tmp_path):
    buf = io.BytesIO()
    assert pack_session(tiny, buf) == 13
    unpacked = unpack_session(buf.getvalue(), tmp_path / "back", max_bytes=2**20)
    assert unpacked["files"] == 13 and unpacked["unpacked_bytes"] > 13 * 4 * 4 * 3 * 4
    np.testing.assert_array_equal(read_session(tmp_path / "back", required=FREQ)[0].z,
                                  read_session(tiny, required=FREQ)[0].z)
    with pytest.raises(ValueError, match="already exists"):
        unpack_session(buf.getvalue(), tmp_path / "back", max_bytes=2**20)
    (tiny / "photos" / "f01_p2.npy").unlink()
    with pytest.raises(RigDataError, match="f01_p2") as info:
        pack_session(tiny, io.BytesIO())
    assert info.value.code == "missing_file"


@pytest.mark.parametrize("members, method, code", [
    ([("session.json", "{}"), ("a\\..\\b", "x")], zipfile.ZIP_DEFLATED, "unsafe_path"),
    ([("C:/session.json", "{}")], zipfile.ZIP_DEFLATED, "unsafe_path"),
    ([("session.json", "{}")], zipfile.ZIP_BZIP2, "bad_archive"),
    ([("a/session.json", "{}"), ("b/session.json", "{}")], zipfile.ZIP_DEFLATED, "bad_archive"),
    ([("photos/f00_p0.npy", "x")], zipfile.ZIP_DEFLATED, "missing_manifest"),
    ([("session.json", "{}")] + [(f"junk{i}", "") for i in range(5)], zipfile.ZIP_DEFLATED, "archive_too_large"),
])
def test_unpack_refuses_unsafe_archives(tmp_path, members, method, code):
    with pytest.raises(RigDataError) as info:
        unpack_session(_zip(members, method), tmp_path / "s", max_bytes=2**20, max_members=5)
    assert info.value.code == code
    assert not (tmp_path / "s").exists()


def test_unpack_refuses_duplicates_and_damage(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)            # zipfile warns about the duplicate it writes
        twice = _zip([("session.json", "{}"), ("session.json", "{}")])
    with pytest.raises(RigDataError, match="twice"):
        unpack_session(twice, tmp_path / "s", max_bytes=2**20)
    good = _zip([("session.json", "{}"), ("photos/f00_p0.npy", bytes(5000))])
    offset = good.index(b"photos/f00_p0.npy") + len("photos/f00_p0.npy")
    damaged = good[:offset] + bytes(b ^ 0xFF for b in good[offset:offset + 8]) + good[offset + 8:]
    with pytest.raises(RigDataError) as info:
        unpack_session(damaged, tmp_path / "s", max_bytes=2**20)
    assert info.value.code == "bad_archive" and not (tmp_path / "s").exists()


def test_read_session_limits(tiny):
    with pytest.raises(RigDataError, match="4 x 4") as info:
        read_session(tiny, required=FREQ, max_texels=15)
    assert info.value.code == "too_many_texels"
    photo = np.load(tiny / "photos" / "f00_p0.npy")
    cv2.imwrite(str(tiny / "photos" / "f00_p0.png"), np.round(photo[..., ::-1] * 65535).astype(np.uint16))
    _edit(tiny, lambda m: m["photos"]["0"].__setitem__(0, "photos/f00_p0.png"))
    meas, _ = read_session(tiny, required=FREQ, max_pixels=16)
    with pytest.raises(RigDataError, match="f00_p0.png has 4 x 4 pixels") as info:
        read_session(tiny, required=FREQ, max_pixels=15)
    assert info.value.code == "image_too_large"
    with open(tiny / "photos" / "f01_p0.npy", "r+b") as fh:        # the header now promises more than the file has
        fh.truncate(200)
    with pytest.raises(RigDataError, match="shorter than its header") as info:
        read_session(tiny, required=FREQ)
    assert info.value.code == "bad_file"


@pytest.mark.parametrize("change, code", [
    (lambda m: m["texels"].update(shape=[0, 4]), "bad_manifest"),
    (lambda m: m.update(homography=np.zeros((3, 3)).tolist()), "calibration"),
    (lambda m: m["rig"].update(radiance=-1), "calibration"),
    (lambda m: m.update(photos=[]), "bad_manifest"),
])
def test_read_session_manifest_checks(tiny, change, code):
    _edit(tiny, change)
    with pytest.raises(RigDataError) as info:
        read_session(tiny, required=FREQ)
    assert info.value.code == code and str(tiny) not in info.value.message


def test_solve_a_session_folder_locally(tmp_path, capsys):
    session = tmp_path / "s"
    simulate = ["rig", "simulate", str(session), "--session", "--size", "8", "--sample", "printed_label"]
    assert cli.main(simulate) == 0
    assert cli.main(simulate) == 2
    assert "already exists" in capsys.readouterr().err
    assert cli.main(["rig", "solve", str(session), "-o", str(tmp_path / "r")]) == 0
    assert "solved in" in capsys.readouterr().out
    manifest = json.loads((tmp_path / "r" / "svbrdf.json").read_text())
    assert manifest["method"]["name"] == "fourier" and manifest["capture"]["session"]["texels"] == [8, 8]
    assert (tmp_path / "r" / "confidence.png").is_file() and (tmp_path / "r" / "result.zip").is_file()
    assert cli.main(["rig", "solve", str(session), "-o", str(tmp_path / "r2"), "--rig", "rig.json"]) == 2
    assert "--rig does not apply" in capsys.readouterr().err
    stages = []
    result, written = reconstruct("fourier", session, progress=lambda stage, fraction, **d: stages.append(stage),
                                  options={"coarse_size": 4, "stages": [[None, 1]]})
    assert written == {} and result.svbrdf.shape == (8, 8) and set(result.info["timings"]) >= {"checks_s", "fit_s"}
    assert stages[0] == "checks" and "solve" in stages and stages[-1] == "done"
    assert set(result.extra_images) == {"confidence"} and result.info["status"] in (0, 1, 2)
    with pytest.raises(OptionError, match="unknown option 'priors'"):
        reconstruct("fourier", session, options={"priors": {}})
    with pytest.raises(OptionError, match="'stages'"):
        reconstruct("fourier", session, options={"stages": [[None]]})
