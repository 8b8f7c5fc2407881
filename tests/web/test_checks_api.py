"""``GET /api/v1/checks``: the thresholds of server.capture, served to the phone page."""

import dataclasses

import numpy as np
import pytest

from server.capture import DEFAULT_LIMITS, CheckLimits, srgb_to_linear

TOKEN = "a-test-token-of-24-chars"


@pytest.fixture
def app(tmp_path):
    from server.web import create_app

    app = create_app({"DATA_DIR": str(tmp_path), "BACKGROUND": False, "API_TOKEN": TOKEN})
    yield app
    app.extensions["svbrdf.jobs"].close()


def test_the_thresholds_are_those_of_server_capture(app):
    response = app.test_client().get("/api/v1/checks", headers={"Authorization": f"Bearer {TOKEN}"})
    assert response.status_code == 200
    limits = response.get_json()["limits"]
    assert limits == dataclasses.asdict(DEFAULT_LIMITS)
    assert set(limits) == {field.name for field in dataclasses.fields(CheckLimits)}


def test_the_thresholds_need_the_token_like_the_rest_of_the_api(app):
    assert app.test_client().get("/api/v1/checks").status_code == 401


def test_the_documented_saturation_code_matches_the_linear_level():
    """checks_api and the page convert clip_level (linear) to the first saturated 8-bit code: 253 for 0.98."""
    linear = srgb_to_linear(np.arange(256) / 255)
    assert int(np.argmax(linear >= DEFAULT_LIMITS.clip_level)) == 253
