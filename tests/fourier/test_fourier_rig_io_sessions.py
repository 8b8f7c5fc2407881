"""Session photos on disk: 16-bit linear PNG by default, white and black levels, version-1 sessions, sizes."""

import io
import json

import cv2
import numpy as np
import pytest

from server.fourier import FREQUENCIES, RigDataError, default_rig
from server.fourier.session import (DEFAULT_UPLOAD_LIMIT, pack_session, read_session, upload_advice,
                                    write_session)

FREQ = FREQUENCIES[:3]


def _photos(shape=(4, 4), seed=0):
    return np.random.default_rng(seed).uniform(0.0, 0.9, (len(FREQ), 4) + shape + (3,)).astype(np.float32)


def _edit(folder, change):
    manifest = json.loads((folder / "session.json").read_text())
    change(manifest)
    (folder / "session.json").write_text(json.dumps(manifest))


def test_png16_is_the_default_and_reads_back_to_its_quantisation(tmp_path):
    photos = _photos()
    png = write_session(tmp_path / "png", photos, default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05)
    npy = write_session(tmp_path / "npy", photos, default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05,
                        photo_format="npy")
    manifest = json.loads((png / "session.json").read_text())
    assert manifest["version"] == 2 and manifest["white_level"] == 65535 and manifest["black_level"] == 1024
    assert manifest["photos"]["0"][0] == "photos/f00_p0.png"
    code = cv2.imread(str(png / "photos" / "f00_p0.png"), cv2.IMREAD_UNCHANGED)
    assert code.dtype == np.uint16 and code.shape == (4, 4, 3)
    np.testing.assert_array_equal(code[..., ::-1], np.round(1024 + photos[0, 0] * 64511).astype(np.uint16))
    z_png = read_session(png, required=FREQ)[0].z
    z_npy = read_session(npy, required=FREQ)[0].z
    np.testing.assert_allclose(z_png, z_npy, atol=2 / 64511)          # two codes of rounding in a difference


def test_levels_are_applied_and_saturation_is_flagged_in_codes(tmp_path):
    folder = write_session(tmp_path / "s", _photos(), default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05)
    z0 = read_session(folder, required=FREQ)[0].z
    _edit(folder, lambda m: m.update(black_level=0, white_level=2 * 65535))
    meas, _ = read_session(folder, required=FREQ)
    np.testing.assert_allclose(meas.z, z0 * 64511 / (2 * 65535), rtol=1e-5, atol=1e-7)  # black cancels in z
    assert meas.valid.all()
    _edit(folder, lambda m: m.update(black_level=1024, white_level=30000))
    assert not read_session(folder, required=FREQ)[0].valid.all()     # codes >= 30000 are saturated
    _edit(folder, lambda m: m.update(black_level=40000, white_level=30000))
    with pytest.raises(RigDataError, match="above black_level") as info:
        read_session(folder, required=FREQ)
    assert info.value.code == "bad_manifest"


def test_writer_normalises_by_the_camera_white_level(tmp_path):
    """Photos given in camera units with white level 4: stored and read in units of white, rig radiance too."""
    photos, rig = _photos(), default_rig(radiance=2.0)
    a = write_session(tmp_path / "a", photos, rig, frequencies=FREQ, shape=(4, 4), size_m=0.05, photo_format="npy")
    b = write_session(tmp_path / "b", 4 * photos, rig, frequencies=FREQ, shape=(4, 4), size_m=0.05,
                      photo_format="npy", white_level=4.0, read_noise=4e-3)
    (za, rig_a), (zb, rig_b) = read_session(a, required=FREQ), read_session(b, required=FREQ)
    np.testing.assert_allclose(zb.z, za.z, rtol=1e-6, atol=1e-7)
    assert rig_a.radiance == 2.0 and rig_b.radiance == 0.5
    assert json.loads((b / "session.json").read_text())["read_noise"] == pytest.approx(1e-3)


def test_version_1_sessions_are_still_read(tmp_path):
    photos = _photos()
    folder = write_session(tmp_path / "s", photos, default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05,
                           photo_format="npy")
    z_float = read_session(folder, required=FREQ)[0].z
    for j in range(len(FREQ)):                                        # a raw converter's 16-bit PNGs, no levels
        for k in range(4):
            cv2.imwrite(str(folder / "photos" / f"f{j:02d}_p{k}.png"),
                        np.round(photos[j, k, ..., ::-1] * 65535).astype(np.uint16))

    def to_v1(m):
        m.update(version=1, white_level=1.0, photos={str(j): [f"photos/f{j:02d}_p{k}.png" for k in range(4)]
                                                    for j in range(len(FREQ))})
        m.pop("black_level")

    _edit(folder, to_v1)
    np.testing.assert_allclose(read_session(folder, required=FREQ)[0].z, z_float, atol=2 / 65535)
    _edit(folder, lambda m: m.update(version=3))
    with pytest.raises(RigDataError, match="version 3") as info:
        read_session(folder, required=FREQ)
    assert info.value.code == "bad_manifest"


def test_a_64_texel_session_zips_well_under_the_upload_limit(tmp_path):
    """Even incompressible photos (uniform noise over the whole range): 148 x 64 x 64 x 6 bytes."""
    photos = np.random.default_rng(0).uniform(0, 1, (37, 4, 64, 64, 3)).astype(np.float32)
    folder = write_session(tmp_path / "s", photos, default_rig(), shape=(64, 64), size_m=0.05)
    buf = io.BytesIO()
    pack_session(folder, buf)
    assert buf.tell() < DEFAULT_UPLOAD_LIMIT / 10 and upload_advice(buf.tell()) is None


def test_upload_advice_names_the_setting():
    assert upload_advice(DEFAULT_UPLOAD_LIMIT) is None
    advice = upload_advice(100 * 2**20)
    assert "100 MiB" in advice and "SVBRDF_MAX_CONTENT_LENGTH=134217728" in advice


def test_writer_rejects_bad_options(tmp_path):
    with pytest.raises(ValueError, match="photo_format"):
        write_session(tmp_path / "x", _photos(), default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05,
                      photo_format="jpeg")
    with pytest.raises(ValueError, match="white_level"):
        write_session(tmp_path / "y", _photos(), default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05,
                      white_level=0)


def test_photos_are_cropped_to_the_texel_grid(tmp_path):
    """A 4 x 4 grid seen at 3x in the middle of a 40 x 30 photo: stored as its 18 x 18 window, read the same."""
    hom = np.array([[3.0, 0, 11], [0, 3, 9], [0, 0, 1]])
    texel = _photos()
    photos = np.zeros(texel.shape[:2] + (30, 40, 3), np.float32)
    photos[..., 8:8 + 12, 10:10 + 12, :] = np.repeat(np.repeat(texel, 3, -3), 3, -2)
    folder = write_session(tmp_path / "s", photos, default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05,
                           homography=hom)
    stored = cv2.imread(str(folder / "photos" / "f00_p0.png"), cv2.IMREAD_UNCHANGED)
    assert stored.shape == (18, 18, 3)
    assert json.loads((folder / "session.json").read_text())["homography"][0][2] == 4
    flat = write_session(tmp_path / "t", texel, default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05)
    np.testing.assert_allclose(read_session(folder, required=FREQ)[0].z, read_session(flat, required=FREQ)[0].z,
                               atol=1e-6)


def test_writer_rejects_photos_that_do_not_fit(tmp_path):
    from server.fourier.session import SessionWriter

    writer = SessionWriter(tmp_path / "s", default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05)
    writer.add(0, 0, np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="like the first one"):
        writer.add(0, 1, np.zeros((5, 4, 3)))
    writer.abort()
    far = SessionWriter(tmp_path / "t", default_rig(), frequencies=FREQ, shape=(4, 4), size_m=0.05,
                        homography=[[1, 0, 500], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="outside the photo"):
        far.add(0, 0, np.zeros((4, 4, 3)))
    far.abort()
    assert not list(tmp_path.iterdir())
