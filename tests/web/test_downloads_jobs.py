"""Downloads, progress words, time left and monotone progress of jobs run in process (server.jobs)."""

import dataclasses
import io
import sys
import time
import zipfile

import numpy as np
import pygltflib
import pytest
from PIL import Image

from server.export import ROLES, _files, describe, in_table_order
from server.jobs import DOWNLOADS, Jobs, Settings, eta_s, stage_label
from server.jobs.run import estimate_end
from server.material import SVBRDF
from server.methods import METHODS, STAGE_LABELS, FitResult, Method, PhotoNeeds
from server.oneshot.options import STAGES as ONESHOT_STAGES
from server.twoshot.options import STAGES as TWOSHOT_STAGES

from . import web_launch


def fit(capture, *, progress):
    """A test method whose own progress goes back (0.6 then 0.3), as a second level's restart would."""
    flash = capture.photo
    for stage, fraction in (("first", 0.2), ("second", 0.6), ("third", 0.3), ("fourth", 0.8)):
        progress(stage, fraction)
    return FitResult(SVBRDF.constant((flash.height, flash.width), diffuse=0.4),
                     extra_images={"confidence": np.full((flash.height, flash.width), 0.75, np.float32)})


BACKWARDS = Method("backwards", sys.modules[__name__].__name__, inputs="photos", photos=PhotoNeeds(1, 1, "unused"), kind="tile",
                   description="test only: progress that goes back", stages={"second": "The second step"})


@pytest.fixture
def jobs(tmp_path, monkeypatch):
    for name, spec in {**web_launch.TEST_METHODS, "backwards": BACKWARDS}.items():
        monkeypatch.setitem(METHODS, name, spec)
    service = Jobs(Settings(data_dir=str(tmp_path / "data"), heartbeat_s=0.2, stale_s=1.0, job_ttl_s=60.0))
    yield service
    service.close()


def test_every_stage_a_method_or_the_pipeline_reports_has_words():
    from server.twoshot.method import _STAGES

    assert [name for name, _ in _STAGES] == list(TWOSHOT_STAGES)
    assert list(ONESHOT_STAGES) == ["setup", "fit", "result"]
    assert {"queued", "starting", "checks", "export", "done", "failed"} <= set(STAGE_LABELS)
    assert METHODS["twoshot"].stage_label("transport") == "Matching the two photos"
    assert METHODS["fourier"].stage_label("export") == "Writing the maps"
    assert stage_label({"method": "nonexistent", "stage": "some_stage"}) == "Some stage"


def test_eta_is_never_negative_and_known_only_while_running():
    now = 1000.0
    running = {"state": "running", "expected_end_at": now + 42.0}
    assert eta_s(running, now) == 42.0 and eta_s(running, now + 100) == 0.0
    assert eta_s({"state": "queued", "expected_end_at": None}, now) is None
    assert eta_s({"state": "failed", "expected_end_at": None}, now) is None
    assert eta_s({"state": "succeeded", "expected_end_at": None}, now) == 0.0
    assert estimate_end(now, 0.25, now + 10.0) == now + 40.0 and estimate_end(None, 0.5, now) is None


def test_progress_never_goes_back_and_has_words_and_time_left(jobs, capture_pair, monkeypatch):
    seen = []
    update = jobs.store.update

    def recording(job_id, fields, **kw):
        doc = update(job_id, fields, **kw)
        if doc is not None and "progress" in fields:
            seen.append((doc["progress"], stage_label(doc), doc["expected_end_at"]))
        return doc

    monkeypatch.setattr(jobs.store, "update", recording)
    record = jobs.submit(flash=capture_pair["flash"], method="backwards")
    jobs.run(record["id"], 1)
    done = jobs.get(record["id"])
    assert done["state"] == "succeeded", done
    progress = [p for p, _, _ in seen]
    assert progress == sorted(progress) and progress[-1] == 1.0
    assert "The second step" in [label for _, label, _ in seen]
    assert "Checking the photos" in [label for _, label, _ in seen]
    ends = [end for p, _, end in seen if p >= 0.1 and p < 1]
    assert ends and all(end is not None and end >= done["started_at"] for end in ends)
    assert done["expected_end_at"] is None


def test_downloads_are_listed_in_order_with_their_sizes_and_the_disk_use_is_bounded(jobs, capture_pair):
    record = jobs.submit(flash=capture_pair["flash"], noflash=capture_pair["noflash"], method="fake_pair",
                         options={"steps": 1, "full_resolution": True, "exr": True})
    jobs.run(record["id"], 1)
    done = jobs.get(record["id"])
    assert done["state"] == "succeeded", done
    downloads = jobs.downloads(done)
    assert [d["name"] for d in downloads] == [name for name, _ in DOWNLOADS]
    folder = jobs.jobs_dir / done["id"] / "result"
    assert all(d["bytes"] == (folder / d["name"]).stat().st_size for d in downloads)
    assert jobs.disk_bytes(done["id"]) <= 2.5 * sum(d["bytes"] for d in downloads)
    full = zipfile.ZipFile(folder / "result_full.zip")
    assert {"diffuse.png", "diffuse.exr", "normal.exr", "material.gltf", "svbrdf.json"} <= set(full.namelist())
    assert "diffuse.exr" in done["files"]
    glb = pygltflib.GLTF2.load_from_bytes((folder / "material.glb").read_bytes())
    assert all(image.uri is None for image in glb.images)


def test_default_options_give_no_exr_and_no_full_zip(jobs, capture_pair):
    record = jobs.submit(flash=capture_pair["flash"], noflash=capture_pair["noflash"], method="fake_pair",
                         options={"steps": 1})
    jobs.run(record["id"], 1)
    done = jobs.get(record["id"])
    assert [d["name"] for d in jobs.downloads(done)] == ["material.glb", "result.zip"]
    assert not [name for name in done["files"] if name.endswith(".exr")]
    assert jobs.downloads(jobs.submit(flash=capture_pair["flash"], noflash=capture_pair["noflash"],
                                      method="fake_pair")) == []          # queued: nothing yet


def test_a_requeued_attempt_keeps_the_progress(jobs, capture_pair):
    record = jobs.submit(flash=capture_pair["flash"], method="backwards")
    jobs.store.update(record["id"], {"state": "running", "progress": 0.7, "heartbeat_at": time.time() - 10},
                      attempt=1)
    jobs.reap()
    again = jobs.get(record["id"])
    assert again["state"] == "queued" and again["attempt"] == 2 and again["progress"] == 0.7


@pytest.fixture
def client(tmp_path, monkeypatch):
    from server.web import create_app

    for name, spec in {**web_launch.TEST_METHODS, "backwards": BACKWARDS}.items():
        monkeypatch.setitem(METHODS, name, spec)
    app = create_app({"DATA_DIR": str(tmp_path / "web"), "BACKGROUND": False})
    yield app.test_client(), app.extensions["svbrdf.jobs"]
    app.extensions["svbrdf.jobs"].close()


def _fetch(http, url):
    """(status, headers, body) of a GET, the response closed (send_file answers hold the file open)."""
    with http.get(url) as answer:
        return answer.status_code, answer.headers, answer.data


def _submit(client, capture_pair, **fields):
    data = {"flash": (io.BytesIO(capture_pair["flash"]), "f.jpg"), **fields}
    return client.post("/api/v1/jobs", data=data, content_type="multipart/form-data").get_json()


def test_the_job_view_lists_downloads_links_and_words(client, capture_pair):
    http, jobs = client
    queued = _submit(http, capture_pair, method="backwards", options='{"full_resolution": true}')
    assert queued["stage_label"] == "Waiting for a free worker" and queued["eta_s"] is None
    assert "downloads" not in queued and "tiled" not in queued
    jobs.run(queued["id"], 1)
    job = http.get(queued["links"]["self"]).get_json()
    assert job["state"] == "succeeded" and job["tiled"] is True and job["eta_s"] == 0
    assert [d["name"] for d in job["downloads"]] == ["material.glb", "result.zip", "result_full.zip"]
    links = job["links"]
    assert [d["url"] for d in job["downloads"]] == [links["glb"], links["zip"], links["zip_full"]]
    for entry in job["downloads"]:
        status, headers, body = _fetch(http, entry["url"])
        assert status == 200 and len(body) == entry["bytes"] and "attachment" in headers["Content-Disposition"]
    confidence = Image.open(io.BytesIO(_fetch(http, links["confidence"])[2]))
    assert confidence.mode == "L" and confidence.size == (512, 384)
    assert set(links["thumbnails"]) == {"diffuse", "specular", "roughness", "normal"}
    assert _fetch(http, links["glb"])[1]["Content-Type"] == "model/gltf-binary"


def test_the_job_view_describes_every_file_from_the_table_of_result_files(client, capture_pair, monkeypatch):
    http, jobs = client
    queued = _submit(http, capture_pair, method="backwards", options='{"exr": true}')
    jobs.run(queued["id"], 1)
    record = jobs.get(queued["id"])
    glb = dataclasses.replace(describe("material.glb"), label="A label only the table has")
    rows = tuple(glb if row.key == "glb" else row for row in _files.RESULT_FILES)
    monkeypatch.setattr(_files, "RESULT_FILES", rows)
    monkeypatch.setitem(_files._BY_NAME, "material.glb", glb)
    job = http.get(queued["links"]["self"]).get_json()
    files = job["files"]
    assert [f["name"] for f in files] == in_table_order(record["files"]) and len(files) == len(record["files"])
    assert http.get(job["links"]["files"]).get_json()["files"] == files
    for entry in files:
        info = describe(entry["name"])
        assert (entry["key"], entry["role"], entry["label"], entry["type"], entry["map"], entry["extra"]) == (
            info.key, info.role, info.label, info.media_type, info.map, info.extra)
        assert entry["role"] in ROLES and entry["bytes"] > 0
        status, headers, body = _fetch(http, entry["url"])
        assert status == 200 and headers["Content-Type"].split(";")[0] == entry["type"] and len(body) == entry["bytes"]
    by_name = {f["name"]: f for f in files}
    assert job["downloads"][0]["label"] == by_name["material.glb"]["label"] == "A label only the table has"
    assert [(d["key"], d["role"]) for d in job["downloads"]] == [("glb", "model"), ("zip", "archive")]
    assert {f["role"] for f in files} >= {"map", "texture", "model", "preview", "extra_image", "manifest"}
    assert by_name["confidence.exr"]["role"] == "extra_image" and "texture" not in by_name["confidence.exr"]
    assert job["links"]["confidence"] == by_name["confidence.png"]["texture"]
    maps = {f["map"]: f for f in files if f["role"] == "map" and "thumbnail" in f}
    assert set(maps) == {"diffuse", "specular", "roughness", "normal"}
    assert {m: f["texture"] for m, f in maps.items()} == job["links"]["textures"]
    assert {m: f["thumbnail"] for m, f in maps.items()} == job["links"]["thumbnails"]
    assert {m: f["url"] for m, f in maps.items()} == {m: job["links"]["maps"][m] for m in maps}
    assert job["links"]["manifest"] == by_name["svbrdf.json"]["url"]
    thumbnail = Image.open(io.BytesIO(_fetch(http, by_name["confidence.png"]["thumbnail"])[2]))
    assert thumbnail.mode == "L" and max(thumbnail.size) <= 256
    assert http.get(f"/api/v1/jobs/{queued['id']}/textures/svbrdf").status_code == 404


def test_a_job_without_full_resolution_has_no_full_zip_link(client, capture_pair):
    http, jobs = client
    queued = _submit(http, capture_pair, method="fake_flash", options='{"steps": 1}')
    jobs.run(queued["id"], 1)
    job = http.get(queued["links"]["self"]).get_json()
    assert "zip_full" not in job["links"] and "confidence" not in job["links"] and job["tiled"] is False
