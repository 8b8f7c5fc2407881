"""``POST /api/v1/rig-sessions`` and ``svbrdf rig upload``: a zipped rig session becomes an ordinary job.

Bad uploads go through the app's test client (fast, and the data directory can
be inspected: no job, no files); the good path and the upload command run
against a real ``svbrdf serve`` process with an API token.
"""

import io
import json
import secrets
import socket
import stat
import zipfile

import cv2
import numpy as np
import pytest
import requests
from werkzeug.datastructures import FileStorage, MultiDict
from werkzeug.test import encode_multipart

from .conftest import serve
from server import cli
from server.fourier.session import pack_session

SOLVE = {"coarse_size": 8, "stages": [[4, 2], [None, 2]], "fine_stages": [[None, 1]], "final_stages": [[None, 2]]}
"""Few solver iterations: these tests check the plumbing, tests/fourier the solver."""

MAPS = {"diffuse.png", "specular.png", "roughness.png", "normal.png", "confidence.png", "svbrdf.json"}


@pytest.fixture(scope="module")
def session_folder(tmp_path_factory):
    """The smallest session ``svbrdf rig simulate --session`` makes well: 16 x 16 texels, 37 frequencies."""
    folder = tmp_path_factory.mktemp("rig") / "mix"
    assert cli.main(["rig", "simulate", str(folder), "--session", "--size", "16"]) == 0
    return folder


@pytest.fixture(scope="module")
def archive(session_folder):
    buf = io.BytesIO()
    assert pack_session(session_folder, buf) == 1 + 37 * 4
    return buf.getvalue()


def rezip(archive, *, drop=(), put=None, manifest=None, info=None):
    """The archive with members dropped, replaced or added (``put``), the manifest edited, a raw ZipInfo added."""
    put = dict(put or {})
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(archive)) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        if manifest is not None:
            doc = json.loads(src.read("session.json"))
            manifest(doc)
            put["session.json"] = json.dumps(doc)
        for member in src.infolist():
            if member.filename not in drop and member.filename not in put:
                dst.writestr(member, src.read(member))
        for name, data in put.items():
            dst.writestr(name, data)
        if info is not None:
            dst.writestr(*info)
    return out.getvalue()


def _symlink():
    member = zipfile.ZipInfo("photos/f00_p0.png")
    member.external_attr = (stat.S_IFLNK | 0o777) << 16
    return member, "/etc/passwd"


def _png(shape):
    return cv2.imencode(".png", np.zeros(shape, np.uint16))[1].tobytes()


# ---------------------------------------------------------------- refused uploads leave nothing behind

LIMITS = {"MAX_CONTENT_LENGTH": 2**20, "MAX_SESSION_BYTES": 2**20, "MAX_PIXELS": 1000, "MAX_SESSION_TEXELS": 256}


@pytest.fixture
def app(tmp_path):
    from server.web import create_app

    app = create_app({"DATA_DIR": str(tmp_path / "data"), "BACKGROUND": False, **LIMITS})
    yield app
    app.extensions["svbrdf.jobs"].close()


def _post(client, data, **fields):
    """POST a multipart body encoded in memory (the test client would spool a large one to an unclosed file)."""
    form = MultiDict(fields)
    if data is not None:
        form["session"] = FileStorage(io.BytesIO(data), "session.zip")
    boundary, body = encode_multipart(form)
    return client.post("/api/v1/rig-sessions", data=body, content_type=f"multipart/form-data; boundary={boundary}")


BAD_UPLOADS = {
    "not a zip": (lambda a: b"PK but not really " * 64, 415, "not_a_zip", "zip archive"),
    "traversal": (lambda a: rezip(a, put={"../evil.txt": "x"}), 422, "unsafe_path", "'..'"),
    "absolute path": (lambda a: rezip(a, put={"/etc/evil": "x"}), 422, "unsafe_path", "absolute"),
    "symlink": (lambda a: rezip(a, drop={"photos/f00_p0.png"}, info=_symlink()), 422, "unsafe_path", "links"),
    "missing manifest": (lambda a: rezip(a, drop={"session.json"}), 422, "missing_manifest", "session.json"),
    "missing frequency file": (lambda a: rezip(a, drop={"photos/f05_p2.png"}), 422, "missing_file", "f05_p2"),
    "missing frequency": (lambda a: rezip(a, manifest=lambda m: (m["frequencies"].pop(), m["photos"].pop("36"))),
                          422, "missing_frequencies", "(40, -40)"),
    "saturated": (lambda a: rezip(a, manifest=lambda m: m.update(white_level=2000)), 422, "saturated",
                  "shorten the exposure"),
    "calibration": (lambda a: rezip(a, manifest=lambda m: m["rig"].update(eye=[0, 0, -0.5])), 422,
                    "calibration", "above the sample plane"),
    "damaged photo": (lambda a: rezip(a, put={"photos/f03_p1.png": b"\x89PNG junk"}), 422, "bad_file", "f03_p1"),
    "zip bomb": (lambda a: rezip(a, put={"photos/f99_p0.npy": bytes(8 * 2**20)}), 413, "archive_too_large",
                 "unpacks to"),
    "photo bomb": (lambda a: rezip(a, put={"photos/f00_p0.png": _png((40, 40, 3))}), 413, "image_too_large",
                   "40 x 40"),
    "texel grid": (lambda a: rezip(a, manifest=lambda m: m["texels"].update(shape=[17, 16])), 413,
                   "too_many_texels", "17 x 16"),
    "too large": (lambda a: a + secrets.token_bytes(2**20), 413, "upload_too_large", "SVBRDF_MAX_CONTENT_LENGTH"),
}


def _nothing_left(app):
    jobs = app.extensions["svbrdf.jobs"]
    assert jobs.store.records() == [] and list(jobs.jobs_dir.iterdir()) == []
    assert jobs.huey.pending_count() == 0


@pytest.mark.parametrize("name", BAD_UPLOADS)
def test_bad_session_is_refused_with_its_reason(app, archive, name):
    make, status, code, words = BAD_UPLOADS[name]
    response = _post(app.test_client(), make(archive))
    assert response.status_code == status, response.get_json()
    error = response.get_json()["error"]
    assert error["code"] == code and error["status"] == status and words in error["message"], error
    assert str(app.config["DATA_DIR"]) not in error["message"]          # no server paths in messages
    _nothing_left(app)


@pytest.mark.parametrize("fields, status, code", [
    ({"options": json.dumps({"nope": 1})}, 400, "bad_options"),
    ({"options": json.dumps({"priors": {}})}, 400, "bad_options"),
    ({"options": json.dumps({"max_saturated": "most"})}, 400, "bad_options"),
    ({"options": "{not json"}, 400, "bad_options"),
    ({"method": "twoshot"}, 400, "unknown_field"),
])
def test_bad_request_fields(app, archive, fields, status, code):
    response = _post(app.test_client(), archive, **fields)
    assert response.status_code == status and response.get_json()["error"]["code"] == code
    _nothing_left(app)


def test_missing_session_and_not_multipart(app, archive):
    client = app.test_client()
    response = _post(client, None, options="{}")
    assert response.status_code == 400 and response.get_json()["error"]["code"] == "missing_session"
    response = client.post("/api/v1/rig-sessions", data=archive, content_type="application/zip")
    assert response.status_code == 415 and response.get_json()["error"]["code"] == "not_multipart"
    _nothing_left(app)


def test_a_zipped_folder_is_accepted_and_queued(app, archive):
    """A zip of the folder itself (members under ``mix/``, plus desktop clutter) is a session too."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(archive)) as src, zipfile.ZipFile(out, "w") as dst:
        for member in src.infolist():
            dst.writestr("mix/" + member.filename, src.read(member))
        dst.writestr("__MACOSX/mix/._session.json", b"clutter")
    response = _post(app.test_client(), out.getvalue(), options=json.dumps(SOLVE))
    assert response.status_code == 202, response.get_json()
    job = response.get_json()
    assert job["method"] == "fourier" and job["state"] == "queued" and job["options"] == SOLVE
    assert job["inputs"]["session"]["texels"] == [16, 16] and job["inputs"]["session"]["files"] == 149
    jobs = app.extensions["svbrdf.jobs"]
    folder = jobs.jobs_dir / job["id"] / "session"
    assert (folder / "session.json").is_file() and not (jobs.jobs_dir / job["id"] / "__MACOSX").exists()
    assert jobs.huey.pending_count() == 1


# ---------------------------------------------------------------- a real server: the job, its events, its result

TOKEN = secrets.token_urlsafe(24)
"""A random token; passed as ``--token=TOKEN``, since one that starts with "-" would read as an option."""


@pytest.fixture(scope="module")
def rig_server(tmp_path_factory):
    proc = serve(tmp_path_factory.mktemp("rig-web") / "data", log_name="rig-server", env={"SVBRDF_API_TOKEN": TOKEN})
    yield proc
    proc.stop()


def _events(response):
    """The ``event: job`` payloads of an event stream, until it ends."""
    jobs, event = [], None
    for line in response.iter_lines(decode_unicode=True):
        if line.startswith("event:"):
            event = line[6:].strip()
        elif line.startswith("data:") and event == "job":
            jobs.append(json.loads(line[5:]))
    return jobs


def test_upload_solves_end_to_end(rig_server, archive):
    auth = {"Authorization": f"Bearer {TOKEN}"}
    base = rig_server.url + "/api/v1"
    refused = requests.post(base + "/rig-sessions", files={"session": ("s.zip", archive)}, timeout=60)
    assert refused.status_code == 401
    response = requests.post(base + "/rig-sessions", files={"session": ("s.zip", archive, "application/zip")},
                             data={"options": json.dumps(SOLVE)}, headers=auth, timeout=60)
    assert response.status_code == 202, response.text
    job = response.json()
    assert response.headers["Location"] == job["links"]["self"] == f"/api/v1/jobs/{job['id']}"
    with requests.get(rig_server.url + job["links"]["events"], headers=auth, stream=True, timeout=120) as stream:
        seen = _events(stream)
    assert seen[-1]["state"] == "succeeded", seen[-1]
    solving = [j["progress"] for j in seen if j["stage"] == "solve"]
    assert solving and all(0.05 <= p <= 0.9 for p in solving) and solving == sorted(solving)
    job = requests.get(base + f"/jobs/{job['id']}", headers=auth, timeout=60).json()
    assert job["state"] == "succeeded" and job["progress"] == 1.0 and job["timings"]["fit_s"] > 0
    listing = requests.get(base + f"/jobs/{job['id']}/files", headers=auth, timeout=60).json()
    files = {f["name"] for f in listing["files"]}
    assert MAPS <= files
    result = requests.get(rig_server.url + job["links"]["zip"], headers=auth, timeout=60)
    with zipfile.ZipFile(io.BytesIO(result.content)) as zf:
        assert MAPS <= set(zf.namelist())
        manifest = json.loads(zf.read("svbrdf.json"))
    assert manifest["method"]["name"] == "fourier" and manifest["capture"]["session"]["texels"] == [16, 16]
    texture = requests.get(rig_server.url + job["links"]["textures"]["normal"], headers=auth, timeout=60)
    assert texture.status_code == 200 and texture.headers["Content-Type"] == "image/png"


def test_a_solver_option_out_of_range_is_refused_at_upload(rig_server, archive):
    auth = {"Authorization": f"Bearer {TOKEN}"}
    before = requests.get(rig_server.url + "/api/v1/health", headers=auth, timeout=60).status_code
    response = requests.post(rig_server.url + "/api/v1/rig-sessions", files={"session": ("s.zip", archive)},
                             data={"options": json.dumps({"coarse_size": 2})}, headers=auth, timeout=60)
    assert before == 200 and response.status_code == 400
    error = response.json()["error"]
    assert error["code"] == "bad_options" and error["option"] == "coarse_size"
    assert "less than the minimum of 4" in error["message"]


# ---------------------------------------------------------------- svbrdf rig upload

def test_upload_command(rig_server, session_folder, tmp_path, capsys, monkeypatch):
    """Also: an archive over the default upload limit (made small here) is sent with a warning saying how to
    raise the limit."""
    monkeypatch.setattr("server.fourier.session.DEFAULT_UPLOAD_LIMIT", 1000)
    out = tmp_path / "result.zip"
    assert cli.main(["rig", "upload", str(session_folder), "--server", rig_server.url + "/", f"--token={TOKEN}",
                     "-o", str(out), "--options", json.dumps(SOLVE)]) == 0
    printed = capsys.readouterr()
    assert "succeeded" in printed.out and "fourier:" in printed.err and "100%" in printed.err
    assert "warning: the session archive is" in printed.err and "SVBRDF_MAX_CONTENT_LENGTH=" in printed.err
    with zipfile.ZipFile(out) as zf:
        assert MAPS <= set(zf.namelist())
    assert not list(tmp_path.glob("*.part"))


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_upload_command_errors_are_one_line(rig_server, session_folder, tmp_path, capsys):
    saturated = tmp_path / "saturated"
    saturated.mkdir()
    (saturated / "photos").symlink_to(session_folder / "photos")
    manifest = json.loads((session_folder / "session.json").read_text())
    (saturated / "session.json").write_text(json.dumps({**manifest, "white_level": 2000}))
    cases = [
        ([str(saturated), "--server", rig_server.url, f"--token={TOKEN}"], "422 saturated"),
        ([str(session_folder), "--server", rig_server.url, "--token", "x" * 24], "401 unauthorized"),
        ([str(session_folder), "--server", f"http://127.0.0.1:{_free_port()}"], "cannot reach"),
        ([str(tmp_path / "nowhere"), "--server", rig_server.url], "does not exist"),
        ([str(session_folder), "--server", rig_server.url, "--options", "{x"], "--options must be a JSON object"),
    ]
    for args, words in cases:
        assert cli.main(["rig", "upload", *args, "-o", str(tmp_path / "r.zip")]) == 2
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, err
    assert not (tmp_path / "r.zip").exists()
