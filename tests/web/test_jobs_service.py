"""server.jobs in-process: settings, the job store's compare-and-set, run, reap, cleanup."""

import json
import time

import pytest

from . import web_launch
from server.jobs import Jobs, Settings, SqliteJobStore, SubmitError, method_catalogue
from server.jobs.store import new_record


@pytest.fixture
def methods(monkeypatch):
    from server.methods import METHODS

    for name, spec in web_launch.TEST_METHODS.items():
        monkeypatch.setitem(METHODS, name, spec)


@pytest.fixture
def jobs(tmp_path, methods):
    service = Jobs(Settings(data_dir=str(tmp_path / "data"), heartbeat_s=0.2, stale_s=1.0, job_ttl_s=60.0))
    yield service
    service.close()


@pytest.mark.parametrize("kwargs, name", [
    ({"workers": -1}, "workers"), ({"max_attempts": 0}, "max_attempts"), ({"stale_s": 0}, "stale_s"),
    ({"heartbeat_s": 5, "stale_s": 4}, "stale_s"), ({"max_pixels": 2.5}, "max_pixels"), ({"data_dir": ""}, "data_dir"),
])
def test_settings_reject_bad_values(tmp_path, kwargs, name):
    with pytest.raises(ValueError, match=name):
        Settings(**{"data_dir": str(tmp_path), **kwargs})


def test_settings_from_a_flask_style_mapping(tmp_path):
    s = Settings.from_mapping({"DATA_DIR": str(tmp_path), "REDIS_URL": "", "WORKERS": 3, "OTHER": 1})
    assert s.workers == 3 and s.redis_url is None and s.stale_s == Settings.stale_s


def test_store_updates_are_compare_and_set(tmp_path):
    store = SqliteJobStore(tmp_path / "jobs.sqlite3")
    store.create(new_record("a" * 24, method="m", options={}, inputs={}, warnings=[]))
    assert store.update("a" * 24, {"state": "running"}, attempt=2) is None
    assert store.update("a" * 24, {"state": "running"}, states=("failed",)) is None
    doc = store.update("a" * 24, {"state": "running"}, attempt=1, states=("queued",))
    assert doc["state"] == "running" and doc["version"] == 2
    assert store.update("b" * 24, {"state": "running"}) is None
    with pytest.raises(ValueError, match="unknown job record fields"):
        store.update("a" * 24, {"colour": "red"})
    assert [r["id"] for r in store.records(states=("running",))] == ["a" * 24]
    assert store.records(created_before=0) == []
    assert store.delete("a" * 24) and not store.delete("a" * 24)
    store.close()


def test_catalogue_lists_every_method_with_a_json_schema_of_its_options(methods):
    catalogue = {m["name"]: m for m in method_catalogue()}
    assert {"twoshot", "oneshot", "fourier", "fake_flash"} <= set(catalogue)
    entry = catalogue["fake_flash"]
    assert entry["options"]["additionalProperties"] is False
    assert {k: v["default"] for k, v in entry["options"]["properties"].items()} == {
        "steps": 4, "delay": 0.0, "fail": None, "roughness": 0.4, "full_resolution": False, "exr": False}
    assert entry["photos"] == {"flash": {"min": 1, "max": 1}, "guide": "unused"} and entry["inputs"] == "photos"
    assert catalogue["fourier"]["inputs"] == "session"
    iterations = catalogue["oneshot"]["options"]["properties"]["iterations"]
    assert iterations["default"] == [300, 300] and iterations["description"]


def test_submit_and_run_in_process(jobs, capture_pair):
    record = jobs.submit(flash=capture_pair["flash"], noflash=capture_pair["noflash"], method="fake_pair",
                         options={"steps": 2})
    assert record["state"] == "queued" and jobs.huey.pending_count() == 1
    jobs.run(record["id"], 1)
    done = jobs.get(record["id"])
    assert done["state"] == "succeeded" and "diffuse.png" in done["files"]
    assert jobs.result_file(done, "diffuse.png").is_file()
    assert jobs.result_file(done, "../flash.jpg") is None
    texture = jobs.texture(done, "diffuse", max_side=128)
    from PIL import Image

    with Image.open(texture) as image:
        assert image.size == (128, 96)
    jobs.run(record["id"], 1)  # a duplicate message is a no-op
    assert jobs.get(record["id"])["version"] == done["version"]


def test_submit_errors(jobs, capture_pair):
    with pytest.raises(SubmitError) as info:
        jobs.submit(flash=capture_pair["flash"], method="fake_pair", options={"nope": 1})
    assert info.value.code == "bad_options" and info.value.field == "options" and info.value.option == "nope"
    assert "steps, delay, fail, roughness" in info.value.message
    with pytest.raises(SubmitError, match="unknown option 'nope'"):
        jobs.submit(flash=capture_pair["flash"], noflash=capture_pair["noflash"], method="fake_pair",
                    options={"nope": 1})
    with pytest.raises(SubmitError, match="Unknown method"):
        jobs.submit(flash=capture_pair["flash"], method="nope")
    with pytest.raises(SubmitError, match="Unknown method 'fourier' for photos"):
        jobs.submit(flash=capture_pair["flash"], method="fourier")
    assert not any(jobs.jobs_dir.iterdir())


@pytest.mark.parametrize("method, options, words", [
    ("oneshot", {"threads": 64}, "unknown option 'threads'"),
    ("oneshot", {"model_dir": "/tmp/nonexistent"}, "unknown option 'model_dir'"),
    ("oneshot", {"tile": 8}, "allowed: an integer from 16 to 1024 or null"),
    ("oneshot", {"specular": "gold"}, "one of 'auto', 'grey', 'rgb'"),
    ("twoshot", {"tile_px": "big"}, "'big' is not of type 'integer'"),
])
def test_operator_settings_and_bad_values_are_refused_before_queueing(jobs, capture_pair, method, options, words):
    with pytest.raises(SubmitError) as info:
        jobs.submit(flash=capture_pair["flash"], noflash=capture_pair["noflash"], method=method, options=options)
    assert info.value.code == "bad_options" and words in info.value.message
    assert "/tmp/nonexistent" not in info.value.message
    assert jobs.huey.pending_count() == 0 and not any(jobs.jobs_dir.iterdir())


def test_reap_requeues_a_silent_job_then_fails_it(jobs, capture_pair):
    record = jobs.submit(flash=capture_pair["flash"], method="fake_flash")
    jobs.store.update(record["id"], {"state": "running", "heartbeat_at": time.time() - 10}, attempt=1)
    assert jobs.reap()["requeued"] == [record["id"]]
    again = jobs.get(record["id"])
    assert again["state"] == "queued" and again["attempt"] == 2
    jobs.run(record["id"], 1)  # the stale first message is ignored
    assert jobs.get(record["id"])["state"] == "queued"
    jobs.store.update(record["id"], {"state": "running", "heartbeat_at": time.time() - 10}, attempt=2)
    assert jobs.reap()["failed"] == [record["id"]]
    failed = jobs.get(record["id"])
    assert failed["state"] == "failed" and failed["error"]["code"] == "worker_lost"


def test_reap_requeues_a_queued_job_whose_message_was_lost(jobs, capture_pair):
    record = jobs.submit(flash=capture_pair["flash"], method="fake_flash")
    jobs.huey.flush()
    assert jobs.reap(now=time.time() + 5)["requeued"] == [record["id"]]
    assert [tuple(t.args) for t in jobs.huey.pending()] == [(record["id"], 2)]


def test_cleanup_deletes_old_jobs_and_orphans(jobs, capture_pair):
    record = jobs.submit(flash=capture_pair["flash"], method="fake_flash")
    jobs.run(record["id"], 1)
    orphan = jobs.jobs_dir / ("x" * 24)
    orphan.mkdir()
    assert jobs.cleanup() == []
    assert jobs.cleanup(now=time.time() + 3600) == [record["id"]]
    assert jobs.get(record["id"]) is None
    assert not (jobs.jobs_dir / record["id"]).exists() and not orphan.exists()


def test_delete_removes_the_folder(jobs, capture_pair):
    record = jobs.submit(flash=capture_pair["flash"], method="fake_flash", options=json.loads('{"steps": 1}'))
    assert jobs.delete(record["id"]) and not jobs.delete(record["id"])
    assert not (jobs.jobs_dir / record["id"]).exists()
    jobs.run(record["id"], 1)  # the queued message of a deleted job does nothing
    assert not (jobs.jobs_dir / record["id"]).exists()
