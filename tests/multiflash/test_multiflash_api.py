"""The multi-flash method through the jobs API: repeated flash parts and a geometry part, end to end."""

import io
import json

import pytest

from server.synth import MATERIALS, geometry_document, on_table, synth_handheld


@pytest.fixture(scope="module")
def handheld():
    scene = on_table(MATERIALS["leather"]((64, 64), rng=0, feature_px=6.0), scale=4, rng=0)
    return synth_handheld(scene, n_photos=3, rng=2, sample_size_m=0.6, photo_size=(320, 240), guide=False,
                          n_heldout=0)


@pytest.fixture
def client(tmp_path):
    from server.web import create_app

    app = create_app({"DATA_DIR": str(tmp_path / "web"), "BACKGROUND": False})
    yield app.test_client(), app.extensions["svbrdf.jobs"]
    app.extensions["svbrdf.jobs"].close()


def _post(http, handheld, **fields):
    parts = [("flash", (io.BytesIO(data), name)) for name, data in handheld.perspective.files.items()
             if name.startswith("0")]
    data = {"method": "multiflash", "options": json.dumps({"size": 128}), **fields}
    return http.post("/api/v1/jobs", data={**data, "flash": [p[1] for p in parts]},
                     content_type="multipart/form-data")


def test_hand_held_photos_with_their_geometry_make_a_job_with_maps_and_coverage(client, handheld):
    http, jobs = client
    geometry = json.dumps(geometry_document(handheld))
    answer = _post(http, handheld, geometry=geometry)
    assert answer.status_code == 202, answer.get_json()
    queued = answer.get_json()
    jobs.run(queued["id"], 1)
    job = http.get(queued["links"]["self"]).get_json()
    assert job["state"] == "succeeded", job
    with http.get(f"/api/v1/jobs/{queued['id']}/files/svbrdf.json") as answer:       # file answers hold the file
        registration = json.loads(answer.data)["method"]["registration"]
    assert registration["units"] == "m" and len(registration["photos"]) == 3
    with http.get(f"/api/v1/jobs/{queued['id']}/files/coverage.png") as answer:
        assert answer.status_code == 200 and answer.data[:4] == b"\x89PNG"


def test_one_flash_part_and_a_bad_geometry_are_refused(client, handheld):
    http, _ = client
    one = http.post("/api/v1/jobs", data={"method": "multiflash",
                                          "flash": (io.BytesIO(handheld.perspective.files["00.jpg"]), "00.jpg")},
                    content_type="multipart/form-data")
    assert one.status_code == 400 and one.get_json()["error"]["code"] == "photo_count"
    bad = _post(http, handheld, geometry=json.dumps({"sample_size_m": "big", "photos": []}))
    assert bad.status_code == 400 and bad.get_json()["error"]["code"] == "bad_geometry"
