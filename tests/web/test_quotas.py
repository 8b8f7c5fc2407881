"""Per-client limits and the free-space check (server.web.quotas), in-process with Flask's test client."""

import pytest

from . import web_launch
from server.web import quotas

ALICE, BOB = {"REMOTE_ADDR": "192.0.2.10"}, {"REMOTE_ADDR": "192.0.2.20"}
"""Two phones on the LAN, told apart by their addresses."""


@pytest.fixture
def make_app(tmp_path, monkeypatch):
    """``make_app(**config)``: the app with the test methods and no workers (jobs stay queued)."""
    from server.methods import METHODS
    from server.web import create_app

    for name, spec in web_launch.TEST_METHODS.items():
        monkeypatch.setitem(METHODS, name, spec)
    apps = []

    def make(**config):
        app = create_app({"DATA_DIR": str(tmp_path / "data"), "BACKGROUND": False, **config})
        apps.append(app)
        return app

    yield make
    for app in apps:
        app.extensions["svbrdf.jobs"].close()


def _post_job(client, photo, environ):
    return client.post("/api/v1/jobs", data={"flash": (_file(photo), "flash.jpg"), "method": "fake_flash"},
                       content_type="multipart/form-data", environ_base=environ)


def _file(data):
    import io

    return io.BytesIO(data)


def test_a_client_gets_429_with_retry_after_past_its_active_jobs(make_app, capture_pair):
    app = make_app(MAX_ACTIVE_JOBS=2)
    client = app.test_client()
    first = [_post_job(client, capture_pair["flash"], ALICE) for _ in range(2)]
    assert [r.status_code for r in first] == [202, 202]
    refused = _post_job(client, capture_pair["flash"], ALICE)
    assert refused.status_code == 429
    error = refused.get_json()["error"]
    assert error["code"] == "too_many_jobs" and error["limit"] == 2 and "2 captures" in error["message"]
    assert int(refused.headers["Retry-After"]) == error["retry_after_s"] == quotas.JOB_RETRY_S
    assert _post_job(client, capture_pair["flash"], BOB).status_code == 202       # another phone is not held up
    assert client.delete(first[0].get_json()["links"]["self"]).status_code == 204
    assert _post_job(client, capture_pair["flash"], ALICE).status_code == 202     # a slot came free


def test_a_client_gets_429_past_its_hourly_upload_bytes(make_app, capture_pair):
    size = len(capture_pair["flash"])
    app = make_app(UPLOAD_BYTES_HOUR=int(1.5 * size) + 1000)
    client = app.test_client()
    assert _post_job(client, capture_pair["flash"], ALICE).status_code == 202
    refused = _post_job(client, capture_pair["flash"], ALICE)
    assert refused.status_code == 429
    error = refused.get_json()["error"]
    assert error["code"] == "upload_quota" and "in an hour" in error["message"]
    assert 3500 <= int(refused.headers["Retry-After"]) <= 3600
    assert _post_job(client, capture_pair["flash"], BOB).status_code == 202
    checks = client.post("/api/v1/checks", data={"photo": (_file(capture_pair["flash"]), "p.jpg")},
                         content_type="multipart/form-data", environ_base=ALICE)
    assert checks.status_code == 429                                             # every upload counts


def test_the_ledger_forgets_uploads_older_than_an_hour():
    ledger = quotas.UploadLedger()
    assert ledger.admit("a", 60, 100, now=0.0) is None
    assert ledger.admit("a", 30, 100, now=10.0) is None
    assert ledger.admit("a", 50, 100, now=20.0) == pytest.approx(quotas.WINDOW_S - 20)  # when the 60 leave
    assert ledger.admit("b", 100, 100, now=20.0) is None
    assert ledger.admit("a", 50, 100, now=quotas.WINDOW_S + 1) is None


def test_an_upload_gets_507_when_the_disk_is_nearly_full(make_app, capture_pair, monkeypatch):
    app = make_app(MIN_FREE_BYTES=2**30)
    monkeypatch.setattr(quotas, "free_bytes", lambda path: 100 * 2**20)
    response = _post_job(app.test_client(), capture_pair["flash"], ALICE)
    assert response.status_code == 507
    error = response.get_json()["error"]
    assert error["code"] == "insufficient_storage" and "100 MB free" in error["message"]
    assert not list((app.extensions["svbrdf.jobs"].jobs_dir).iterdir())                 # nothing stored
    monkeypatch.setattr(quotas, "free_bytes", lambda path: 2 * 2**30)
    assert _post_job(app.test_client(), capture_pair["flash"], ALICE).status_code == 202


@pytest.mark.parametrize("key, value", [("MAX_ACTIVE_JOBS", 0), ("UPLOAD_BYTES_HOUR", "lots"),
                                        ("MIN_FREE_BYTES", -1), ("PUBLIC_URL", "192.168.1.5:8443")])
def test_bad_limits_are_refused_at_start(make_app, key, value):
    with pytest.raises(ValueError, match=key):
        make_app(**{key: value})
