"""The REST API against real ``svbrdf serve`` processes on loopback: every endpoint and every error."""

import io
import json
import secrets
import time
import zipfile

import numpy as np
import pygltflib
import pytest
import requests
from PIL import Image

from .conftest import Api, jpeg_bytes, serve


def sse_events(response):
    """Parse a text/event-stream body into [(event, data)]."""
    events, event, data = [], None, []
    for line in response.iter_lines(decode_unicode=True):
        if line == "":
            if data:
                events.append((event or "message", json.loads("\n".join(data))))
            event, data = None, []
        elif line.startswith("event:"):
            event = line[6:].strip()
        elif line.startswith("data:"):
            data.append(line[5:].strip())
    return events


# ---------------------------------------------------------------- service endpoints

def test_index_health_and_openapi(api):
    index = api.get("/").json()
    assert set(index["links"]) == {"jobs", "methods", "health", "openapi"}
    health = api.get("/health").json()
    assert health == {"status": "ok", "version": index["version"], "backend": "sqlite", "token_required": False}
    doc = api.get("/openapi.json").json()
    assert doc["openapi"].startswith("3.0")
    assert "/api/v1/jobs" in doc["paths"] and "post" in doc["paths"]["/api/v1/jobs"]


def test_openapi_describes_every_route(tmp_path):
    from server.web import create_app
    from server.web.openapi import openapi_document

    app = create_app({"DATA_DIR": str(tmp_path), "BACKGROUND": False})
    documented = set(openapi_document(max_bytes=1)["paths"])
    routes = {rule.rule.replace("<job_id>", "{job_id}").replace("<path:name>", "{name}").replace("<name>", "{name}")
              for rule in app.url_map.iter_rules() if rule.rule.startswith("/api/")}
    assert routes == documented
    app.extensions["svbrdf.jobs"].close()


def test_a_relative_data_dir_is_taken_from_the_working_directory(tmp_path, monkeypatch):
    """``make run`` passes ``--data-dir out/service``; files must be served from there."""
    from server.web import create_app

    monkeypatch.chdir(tmp_path)
    app = create_app({"DATA_DIR": "out/service", "BACKGROUND": False})
    assert app.config["DATA_DIR"] == str(tmp_path / "out" / "service")
    app.extensions["svbrdf.jobs"].close()


def test_methods_lists_every_registered_method(api):
    from server.methods import METHODS

    answer = api.get("/methods").json()
    names = [m["name"] for m in answer["methods"]]
    assert {"fake_pair", "fake_flash"} <= set(names)
    assert set(METHODS) <= set(names) and {"twoshot", "oneshot", "fourier"} <= set(names)
    fake = next(m for m in answer["methods"] if m["name"] == "fake_pair")
    assert fake["photos"]["guide"] == "required" and fake["options"]["properties"]["steps"]["default"] == 4
    assert answer["default"] == "twoshot"


@pytest.mark.parametrize("options, field, words", [
    ({"stpes": 3}, "stpes", "unknown option 'stpes'"),
    ({"steps": -1}, "steps", "less than the minimum of 0"),
    ({"fail": "sometimes"}, "fail", "is not one of"),
])
def test_a_misspelt_option_or_a_bad_value_is_a_400_naming_it(api, capture_pair, options, field, words):
    response = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                            options=json.dumps(options))
    assert response.status_code == 400
    error = response.json()["error"]
    assert error["code"] == "bad_options" and error["field"] == "options" and error["option"] == field
    assert words in error["message"]


# ---------------------------------------------------------------- the life of a job

def test_job_end_to_end(api, capture_pair):
    response = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                            options=json.dumps({"steps": 3}))
    assert response.status_code == 202, response.text
    job = response.json()
    assert response.headers["Location"] == job["links"]["self"]
    assert job["state"] == "queued" and job["inputs"]["flash"][0]["size"] == [512, 384]
    assert len(job["id"]) == 24
    job = api.wait(job["id"])
    assert job["state"] == "succeeded", job
    assert job["progress"] == 1.0 and job["timings"]["total_s"] > 0
    links = job["links"]

    listing = api.get(f"/jobs/{job['id']}/files").json()["files"]
    names = {f["name"] for f in listing}
    assert {"diffuse.png", "normal.png", "material.gltf", "svbrdf.json", "result.zip"} <= names
    diffuse = requests.get(api.root + links["maps"]["diffuse"], timeout=30)
    assert diffuse.headers["Content-Type"] == "image/png"
    assert Image.open(io.BytesIO(diffuse.content)).size == (512, 384)

    assert "gltf" not in links            # material.gltf needs its neighbours: it travels in the zip
    glb = requests.get(api.root + links["glb"], timeout=30)
    assert glb.headers["Content-Type"] == "model/gltf-binary" and "attachment" in glb.headers["Content-Disposition"]
    document = pygltflib.GLTF2.load_from_bytes(glb.content)
    assert len(document.images) >= 4 and all(image.uri is None for image in document.images)

    downloads = job["downloads"]
    assert [d["name"] for d in downloads] == ["material.glb", "result.zip"]
    assert downloads[0]["bytes"] == len(glb.content) and all(d["label"] and d["bytes"] > 0 for d in downloads)
    assert downloads[1]["url"] == links["zip"] and "zip_full" not in links
    assert job["tiled"] is False and job["stage_label"] == "Done" and job["eta_s"] == 0
    thumbnail = Image.open(io.BytesIO(requests.get(api.root + links["thumbnails"]["diffuse"], timeout=30).content))
    assert max(thumbnail.size) == 256

    archive = requests.get(api.root + links["zip"], timeout=30)
    assert archive.headers["Content-Type"] == "application/zip" and len(archive.content) == downloads[1]["bytes"]
    assert "attachment" in archive.headers["Content-Disposition"]
    assert {"diffuse.png", "specular.png", "roughness.png", "normal.png"} <= set(
        zipfile.ZipFile(io.BytesIO(archive.content)).namelist())

    texture = requests.get(api.root + links["textures"]["normal"], timeout=30)
    image = Image.open(io.BytesIO(texture.content))
    assert image.mode == "RGB" and image.size == (512, 384)  # 8-bit, at most TEXTURE_MAX_SIDE


def test_event_stream_reports_progress_until_done(api, capture_pair):
    job = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                       options=json.dumps({"steps": 6, "delay": 0.3})).json()
    with api.session.get(api.root + job["links"]["events"], stream=True, timeout=120) as response:
        assert response.headers["Content-Type"].startswith("text/event-stream")
        events = sse_events(response)
    kinds = {kind for kind, _ in events}
    assert kinds == {"job"}
    states = [data["state"] for _, data in events]
    assert states[-1] == "succeeded" and "running" in states
    progress = [data["progress"] for _, data in events if data["state"] == "running"]
    assert progress == sorted(progress)
    assert any(data["stage"] == "fit" and data["iteration"] is not None for _, data in events)


def test_event_stream_says_gone_when_deleted(api, capture_pair):
    job = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                       options=json.dumps({"steps": 50, "delay": 0.2})).json()
    with api.session.get(api.root + job["links"]["events"], stream=True, timeout=120) as response:
        lines = response.iter_lines(decode_unicode=True)
        assert next(lines).startswith("retry:")
        assert api.delete(f"/jobs/{job['id']}").status_code == 204
        rest = list(lines)
    assert "event: gone" in rest


def test_delete_stops_a_running_job_and_removes_its_files(api, server, capture_pair):
    job = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                       options=json.dumps({"steps": 100, "delay": 0.1})).json()
    api.wait(job["id"], states=("running",))
    assert api.delete(f"/jobs/{job['id']}").status_code == 204
    assert api.get(f"/jobs/{job['id']}").status_code == 404
    folder = server.data_dir / "jobs" / job["id"]
    deadline = time.monotonic() + 30
    while folder.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not folder.exists()
    # the worker is free again: the next job runs
    follow = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()
    assert api.wait(follow["id"])["state"] == "succeeded"


@pytest.mark.parametrize("options, code, words", [
    ({"roughness": 2.0}, "method_rejected", "roughness must be in [0, 1]"),
    ({"fail": "crash"}, "internal_error", "failed unexpectedly"),
])
def test_failed_job_says_why(api, capture_pair, options, code, words):
    job = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                       options=json.dumps(options)).json()
    job = api.wait(job["id"])
    assert job["state"] == "failed"
    assert job["error"]["code"] == code and words in job["error"]["message"]
    response = api.get(f"/jobs/{job['id']}/files")
    assert response.status_code == 409 and response.json()["error"]["code"] == "job_failed"


def test_results_are_not_served_before_the_job_succeeds(api, capture_pair):
    job = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                       options=json.dumps({"steps": 30, "delay": 0.1})).json()
    for path in ("/files", "/files/diffuse.png", "/result.zip", "/textures/diffuse"):
        response = api.get(f"/jobs/{job['id']}{path}")
        assert response.status_code == 409 and response.json()["error"]["code"] == "job_not_finished"
    api.delete(f"/jobs/{job['id']}")


def test_flash_only_method_ignores_the_noflash_photo(api, capture_pair):
    response = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_flash")
    assert response.status_code == 202
    job = response.json()
    assert "noflash" not in job["inputs"] and job["warnings"][0]["code"] == "noflash_ignored"
    assert api.wait(job["id"])["state"] == "succeeded"


def test_several_flash_parts_reach_a_method_that_takes_them(api, server, capture_pair):
    response = api.post_job([capture_pair["flash"], capture_pair["flash"]], capture_pair["noflash"],
                            method="fake_multi")
    assert response.status_code == 202
    job = response.json()
    assert [photo["size"] for photo in job["inputs"]["flash"]] == [[512, 384]] * 2 and "noflash" in job["inputs"]
    done = api.wait(job["id"])
    assert done["state"] == "succeeded", done
    text = api.get(f"/jobs/{job['id']}/files/svbrdf.json").text
    manifest = json.loads(text)
    assert len(manifest["capture"]["flash"]) == 2 and manifest["capture"]["guide"] is not None
    # the photos by file name only: no folder of the server's data directory
    assert [p["name"] for p in manifest["capture"]["flash"]] == ["flash1.jpg", "flash2.jpg"]
    assert manifest["capture"]["guide"]["name"] == "noflash.jpg" and str(server.data_dir) not in text


def test_geometry_travels_with_the_photos_and_a_bad_one_is_refused(api, capture_pair):
    geometry = {"rectified": False, "photos": [{"file": f"{i}.jpg", "camera_m": [0.1 * i, 0, 0.3],
                                                "light_m": [0.1 * i, 0.01, 0.3]} for i in range(2)]}
    job = api.post_job([capture_pair["flash"]] * 2, method="fake_multi", geometry=json.dumps(geometry)).json()
    assert job["inputs"]["geometry"] == {"photos": 2, "rectified": False}
    assert api.wait(job["id"])["state"] == "succeeded"
    manifest = api.get(f"/jobs/{job['id']}/files/svbrdf.json").json()
    assert [p["camera_m"] for p in manifest["capture"]["geometry"]["photos"]] == [[0, 0, 0.3], [0.1, 0, 0.3]]
    below = dict(geometry, photos=[dict(p, camera_m=[0, 0, -1]) for p in geometry["photos"]])
    response = api.post_job([capture_pair["flash"]] * 2, method="fake_multi", geometry=json.dumps(below))
    body = response.json()
    assert response.status_code == 400 and body["error"]["code"] == "bad_geometry"
    assert body["error"]["field"] == "geometry" and "below the sample plane" in body["error"]["message"]


def test_more_flash_photos_than_the_method_takes_are_refused(api, capture_pair):
    body = api.post_job([capture_pair["flash"]] * 2, capture_pair["noflash"], method="fake_pair").json()
    assert body["error"]["code"] == "photo_count" and body["error"]["field"] == "flash"
    assert "takes one flash photo and a no-flash photo; got 2" in body["error"]["message"]


# ---------------------------------------------------------------- errors

def _bomb():
    buf = io.BytesIO()
    Image.new("1", (12000, 12000)).save(buf, "PNG")  # 144 megapixels in a few kilobytes
    return buf.getvalue()


def _error(response, status, code):
    assert response.status_code == status, response.text
    body = response.json()["error"]
    assert body["code"] == code and body["status"] == status and len(body["message"]) > 20
    return body


def test_bad_type_is_refused_by_decoding_not_by_name(api, capture_pair):
    body = _error(api.post_job(b"GIF89a not really" * 40, capture_pair["noflash"], method="fake_pair"),
                  415, "unsupported_format")
    assert body["field"] == "flash"
    body = _error(api.post_job(capture_pair["flash"], b"%PDF-1.4\n" * 100, method="fake_pair"), 415,
                  "unsupported_format")
    assert body["field"] == "noflash"


def test_truncated_file(api, capture_pair):
    body = _error(api.post_job(capture_pair["flash"][:3000], capture_pair["noflash"], method="fake_pair"),
                  422, "corrupt_image")
    assert "Flash photo" in body["message"]


def test_decompression_bomb(api, capture_pair):
    _error(api.post_job(_bomb(), capture_pair["noflash"], method="fake_pair"), 413, "image_too_large")


def test_oversize_upload(api):
    _error(api.post_job(secrets.token_bytes(4 * 2**20), method="fake_flash"), 413, "upload_too_large")


def test_pair_checks(api, capture_pair):
    dark = jpeg_bytes(capture_pair["flash_linear"] * 0.003)
    _error(api.post_job(dark, capture_pair["noflash"], method="fake_pair"), 422, "too_dark")
    other = jpeg_bytes(np.ascontiguousarray(capture_pair["noflash_linear"][:, :384]))
    _error(api.post_job(capture_pair["flash"], other, method="fake_pair"), 422, "size_mismatch")
    shuffled = np.random.default_rng(0).permutation(capture_pair["noflash_linear"].reshape(-1, 3)).reshape(384, 512, 3)
    _error(api.post_job(capture_pair["flash"], jpeg_bytes(shuffled), method="fake_pair"), 422, "not_aligned")


@pytest.mark.parametrize("fields, code, field", [
    ({"method": "no_such_method"}, "unknown_method", "method"),
    ({"method": "fake_pair", "options": "{not json"}, "bad_options", "options"),
    ({"method": "fake_pair", "options": json.dumps({"warp_speed": 9})}, "bad_options", "options"),
    ({"method": "fake_pair", "options": "[1, 2]"}, "bad_options", "options"),
    ({"method": "fake_pair", "focal_35mm": "wide"}, "bad_options", "focal_35mm"),
    ({"method": "fake_pair", "focal_35mm": "0.5"}, "bad_options", "focal_35mm"),
    ({"method": "fake_pair", "colorspace": "cmyk"}, "bad_options", "colorspace"),
    ({"method": "fake_pair", "shoe_size": "44"}, "unknown_field", "shoe_size"),
])
def test_bad_request_fields(api, capture_pair, fields, code, field):
    body = _error(api.post_job(capture_pair["flash"], capture_pair["noflash"], **fields), 400, code)
    assert body["field"] == field


def test_missing_photos(api, capture_pair):
    body = _error(api.post_job(None, capture_pair["noflash"], method="fake_pair"), 400, "missing_photo")
    assert body["field"] == "flash"
    body = _error(api.post_job(capture_pair["flash"], method="fake_pair"), 400, "missing_photo")
    assert body["field"] == "noflash" and "no-flash" in body["message"]
    _error(api.session.post(api.base + "/jobs", data={"method": "fake_pair"}, timeout=30), 415, "not_multipart")


@pytest.mark.parametrize("path", ["", "/events", "/files", "/files/diffuse.png", "/result.zip", "/textures/normal"])
def test_unknown_job(api, path):
    _error(api.get(f"/jobs/{secrets.token_urlsafe(18)}{path}"), 404, "job_not_found")


def test_unknown_job_delete_and_odd_ids(api):
    _error(api.delete(f"/jobs/{secrets.token_urlsafe(18)}"), 404, "job_not_found")
    for odd in ("short", "..%2F..%2Fjobs.sqlite3", "A" * 300, "%00" * 24):
        assert api.get(f"/jobs/{odd}").status_code == 404


def test_files_only_through_the_job(api, server, capture_pair):
    job = api.wait(api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()["id"])
    for name in ("../flash.jpg", "..%2Fflash.jpg", "../../jobs.sqlite3", "flash.jpg", "result.attempt1/diffuse.png",
                 "/etc/passwd"):
        response = api.get(f"/jobs/{job['id']}/files/{name}")
        assert response.status_code == 404, name
    _error(api.get(f"/jobs/{job['id']}/textures/secrets"), 404, "file_not_found")
    stored = sorted(p.name for p in (server.data_dir / "jobs" / job["id"]).iterdir())
    assert stored == ["flash.jpg", "noflash.jpg", "result"]  # server-chosen names


def test_unknown_endpoint_and_method(api):
    _error(api.get("/nothing-here"), 404, "not_found")
    response = api.session.put(api.base + "/jobs", timeout=30)
    _error(response, 405, "method_not_allowed")


def test_client_page_is_served_with_a_strict_policy(api):
    page = requests.get(api.root + "/", timeout=30)
    assert page.ok and "Material capture" in page.text
    assert "script-src 'self'" in page.headers["Content-Security-Policy"]
    assert page.headers["Referrer-Policy"] == "no-referrer"
    assert requests.get(api.root + "/app.js", timeout=30).headers["Content-Type"].startswith("text/javascript")
    assert requests.get(api.root + "/../server/cli.py", timeout=30).status_code == 404


# ---------------------------------------------------------------- token and CORS

@pytest.fixture(scope="module")
def token_server(tmp_path_factory):
    token = secrets.token_urlsafe(24)
    proc = serve(tmp_path_factory.mktemp("web-token") / "data", log_name="token-server",
                 env={"SVBRDF_API_TOKEN": token, "SVBRDF_CORS_ORIGINS": '["https://app.example"]'})
    proc.token = token
    yield proc
    proc.stop()


def test_token_required(token_server, capture_pair):
    anonymous, wrong, right = Api(token_server.url), Api(token_server.url, "x" * 32), Api(token_server.url, token_server.token)
    assert anonymous.get("/health").ok and anonymous.get("/openapi.json").ok  # public
    assert anonymous.get("/health").json()["token_required"] is True
    response = anonymous.get("/methods")
    _error(response, 401, "unauthorized")
    assert response.headers["WWW-Authenticate"].startswith("Bearer")
    _error(wrong.get("/methods"), 401, "unauthorized")
    _error(anonymous.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair"), 401, "unauthorized")
    assert right.get("/methods").ok
    job = right.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()
    _error(anonymous.get(f"/jobs/{job['id']}"), 401, "unauthorized")
    query = anonymous.get(f"/jobs/{job['id']}", params={"access_token": token_server.token})
    assert query.ok and "access_token=" in query.json()["links"]["events"]
    assert right.wait(job["id"])["state"] == "succeeded"
    assert anonymous.get(f"/jobs/{job['id']}/result.zip", params={"access_token": token_server.token}).ok


def test_cors(token_server):
    api = Api(token_server.url)
    preflight = api.session.options(api.base + "/jobs", timeout=30, headers={
        "Origin": "https://app.example", "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "authorization"})
    assert preflight.ok
    assert preflight.headers["Access-Control-Allow-Origin"] == "https://app.example"
    assert "Authorization" in preflight.headers["Access-Control-Allow-Headers"]
    other = api.get("/health", headers={"Origin": "https://evil.example"})
    assert "Access-Control-Allow-Origin" not in other.headers


# ---------------------------------------------------------------- HTTPS

def test_https_with_a_self_signed_certificate(tmp_path):
    proc = serve(tmp_path / "data", "--https", log_name="https-server")
    try:
        assert proc.url.startswith("https://127.0.0.1:")
        cert = tmp_path / "data" / "tls" / "cert.pem"
        assert requests.get(proc.url + "/api/v1/health", verify=str(cert), timeout=30).json()["status"] == "ok"
        with pytest.raises(requests.exceptions.SSLError):
            requests.get(proc.url + "/api/v1/health", timeout=30)  # not trusted by default: self-signed
    finally:
        proc.stop()


# ---------------------------------------------------------------- restart durability

def test_jobs_survive_a_restart(tmp_path, capture_pair):
    data = tmp_path / "data"
    first = serve(data, log_name="restart-1")
    api = Api(first.url)
    done = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()
    api.wait(done["id"])
    slow = api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                        options=json.dumps({"steps": 20, "delay": 0.2})).json()
    queued = [api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()
              for _ in range(2)]
    api.wait(slow["id"], states=("running",))
    first.kill()  # mid-job, no clean shutdown

    second = serve(data, log_name="restart-2")
    try:
        api = Api(second.url)
        assert api.get(f"/jobs/{done['id']}/result.zip").ok  # finished jobs are still served
        for job in [slow, *queued]:
            final = api.wait(job["id"])
            assert final["state"] == "succeeded", final
        assert api.get(f"/jobs/{slow['id']}").json()["attempt"] == 2  # the interrupted job ran again
    finally:
        second.stop()
