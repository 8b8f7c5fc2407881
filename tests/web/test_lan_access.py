"""``svbrdf serve --host 0.0.0.0``: the token made at start, the access URL that carries it, its QR codes.

Real server processes (``web_launch.py serve`` on all interfaces, reached
through 127.0.0.1), their printed banner, the API with and without the token,
and the web client opened from the printed URL in headless Chromium.
"""

import os
import re
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
import requests

from .conftest import LAUNCH, REPO, ServerProcess, open_page

HALF_BLOCKS = {"█": (1, 1), "▀": (1, 0), "▄": (0, 1), " ": (0, 0)}
"""The terminal QR code's characters as (top, bottom) modules, 1 = light (light on a dark terminal)."""


def lan_serve(data_dir, *extra, env=None):
    """``serve --host 0.0.0.0`` on a free port; the process with ``.banner``, the lines it printed at start."""
    args = ["serve", "--host", "0.0.0.0", "--port", "0", "--data-dir", str(data_dir), *extra]
    proc = ServerProcess(args, data_dir=data_dir, env=env, log_name="lan-server").start()
    deadline = time.monotonic() + 30
    while "  API: " not in proc.log_path.read_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    proc.banner = [line.removeprefix("[stdout] ") for line in proc.log_path.read_text().splitlines()
                   if line.startswith("[stdout] ")]
    return proc


def printed_url(banner, where):
    """The URL printed after ``where`` ("on this computer", "on a phone on the same network")."""
    return next(line.split(f"{where}: ", 1)[1] for line in banner if f"{where}: " in line)


def decode_qr(image):
    """The text of the QR code in a grey or BGR image (cv2.QRCodeDetector), or ""."""
    text, _, _ = cv2.QRCodeDetector().detectAndDecode(image)
    return text


def terminal_qr_image(banner, scale=8):
    """The QR code the banner printed in half blocks, drawn as a grey image (``scale`` pixels a module)."""
    lines = [line for line in banner if line and set(line) <= set(HALF_BLOCKS)]
    rows = []
    for line in lines:
        pairs = [HALF_BLOCKS[ch] for ch in line]
        rows += [[top for top, _ in pairs], [bottom for _, bottom in pairs]]
    modules = np.array(rows, np.uint8) * 255
    return np.kron(modules, np.ones((scale, scale), np.uint8))


@pytest.fixture(scope="module")
def lan_server(tmp_path_factory):
    proc = lan_serve(tmp_path_factory.mktemp("lan") / "data")
    local = printed_url(proc.banner, "on this computer")
    proc.token = re.fullmatch(r"http://127\.0\.0\.1:\d+/#token=([A-Za-z0-9_-]+)", local).group(1)
    proc.local_url = local
    yield proc
    proc.stop()


def test_the_printed_urls_carry_a_fresh_token_in_their_fragment(lan_server):
    assert len(lan_server.token) == 43                                     # secrets.token_urlsafe(32)
    assert lan_server.local_url == f"{lan_server.url}/#token={lan_server.token}"
    phones = [line for line in lan_server.banner if "on a phone on the same network: " in line]
    assert phones and all(line.endswith(f"/#token={lan_server.token}") for line in phones)
    assert any("token required" in line for line in lan_server.banner)
    assert not any("WARNING" in line for line in lan_server.banner)


def test_the_api_needs_the_token(lan_server):
    base = lan_server.url + "/api/v1"
    assert requests.get(base + "/methods", timeout=30).status_code == 401
    assert requests.get(base + "/methods", headers={"Authorization": "Bearer " + "x" * 43}, timeout=30).status_code == 401
    assert requests.get(base + "/methods", headers={"Authorization": f"Bearer {lan_server.token}"},
                        timeout=30).status_code == 200
    assert requests.get(base + "/health", timeout=30).json()["token_required"] is True
    assert requests.post(base + "/access", timeout=30).status_code == 401
    assert requests.get(base + "/access/qr.svg", timeout=30).status_code == 401   # the QR code holds the token


def test_the_access_cookie_stands_for_the_token(lan_server):
    base = lan_server.url + "/api/v1"
    session = requests.Session()
    granted = session.post(base + "/access", headers={"Authorization": f"Bearer {lan_server.token}"}, timeout=30)
    assert granted.status_code == 204
    cookie = granted.headers["Set-Cookie"]
    assert cookie.startswith(f"svbrdf_access={lan_server.token};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/api/" in cookie
    assert "Secure" not in cookie                       # plain http here; over --https the cookie is Secure
    assert session.get(base + "/methods", timeout=30).status_code == 200
    assert requests.get(base + "/methods", cookies={"svbrdf_access": "x" * 43}, timeout=30).status_code == 401


def test_the_printed_qr_code_reads_as_the_phone_url(lan_server):
    phone_url = printed_url(lan_server.banner, "on a phone on the same network")
    assert decode_qr(terminal_qr_image(lan_server.banner)) == phone_url


def test_the_phone_page_opened_from_the_printed_url_works(browser, lan_server):
    page = open_page(browser, lan_server)
    try:
        page.goto(lan_server.local_url)
        page.wait_for_selector("#methods .choice")
        assert page.evaluate("document.body.dataset.step") == "method"
        assert page.evaluate("location.hash") in ("", "#/")                    # the token left the address bar
        assert page.evaluate("sessionStorage.getItem('svbrdf.token')") == lan_server.token
        assert not page.is_visible("#step-token")
        assert not page.is_visible("#access-qr")                               # a phone needs no QR code
        page.reload()                                                          # the tab keeps the token
        page.wait_for_selector("#methods .choice")
        assert not page.errors, page.errors
    finally:
        page.context.close()


@pytest.mark.parametrize("fragment", ["", "#token=wrong-token-of-some-length"])
def test_without_the_right_token_the_page_says_how_to_open_it(browser, lan_server, fragment):
    page = open_page(browser, lan_server)
    try:
        page.goto("/" + fragment)
        page.wait_for_function("document.body.dataset.step === 'token'")
        text = page.inner_text("#step-token")
        assert "scan the QR code" in text and "#token=" in text
        assert page.evaluate("sessionStorage.getItem('svbrdf.token')") is None
        assert not page.errors, page.errors
    finally:
        page.context.close()


def test_the_desktop_page_shows_the_qr_code_of_the_phone_url(browser, lan_server):
    page = open_page(browser, lan_server, viewport={"width": 1200, "height": 900}, device_scale_factor=1,
                     is_mobile=False, has_touch=False)
    try:
        page.goto(lan_server.local_url)
        page.wait_for_selector("#access-qr-img", state="visible")
        page.wait_for_function("document.getElementById('access-qr-img').naturalWidth > 0")
        shot = cv2.imdecode(np.frombuffer(page.locator("#access-qr-img").screenshot(), np.uint8), cv2.IMREAD_COLOR)
        assert decode_qr(shot) == printed_url(lan_server.banner, "on a phone on the same network")
    finally:
        page.context.close()


def test_no_token_serves_everyone_and_says_so(tmp_path):
    proc = lan_serve(tmp_path / "data", "--no-token")
    try:
        assert any("WARNING: --no-token" in line for line in proc.banner)
        assert not any("#token=" in line for line in proc.banner)
        assert requests.get(proc.url + "/api/v1/methods", timeout=30).status_code == 200
    finally:
        proc.stop()


def test_no_token_beside_a_configured_token_is_refused(tmp_path):
    run = subprocess.run([sys.executable, str(LAUNCH), "serve", "--host", "0.0.0.0", "--port", "0", "--no-token",
                          "--data-dir", str(tmp_path / "data")], capture_output=True, text=True, timeout=120,
                         cwd=REPO, env={**os.environ, "SVBRDF_API_TOKEN": "a-configured-token-of-32-chars!!",
                                        "PYTHONPATH": str(REPO)}, check=False)
    assert run.returncode == 2 and "--no-token conflicts with the configured API_TOKEN" in run.stderr


def test_over_https_the_access_cookie_is_secure(tmp_path):
    proc = lan_serve(tmp_path / "data", "--https")
    try:
        token = printed_url(proc.banner, "on this computer").split("#token=", 1)[1]
        cert = str(tmp_path / "data" / "tls" / "cert.pem")
        granted = requests.post(proc.url + "/api/v1/access", headers={"Authorization": f"Bearer {token}"},
                                verify=cert, timeout=30)
        assert granted.status_code == 204
        assert "; Secure" in granted.headers["Set-Cookie"] and "HttpOnly" in granted.headers["Set-Cookie"]
        assert any("self-signed certificate, SHA-256" in line for line in proc.banner)
    finally:
        proc.stop()
