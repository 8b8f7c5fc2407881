"""Fixtures of the web and jobs tests: test photos, real server processes on loopback, a browser.

Servers run ``tests/web/web_launch.py serve`` (the ``svbrdf`` command with the
test-only methods of ``web_launch.TEST_METHODS`` registered) on 127.0.0.1 with
a free port, short heartbeat and janitor intervals, and their own data folder.

The browser is Debian's chromium driven by Playwright (no browser download),
in a phone profile, with a fake camera that plays the real towel pair of
``tests/data/real/flash_pair_towel`` (``towel_video``): one second of the
flash photo, one second of the no-flash photo, repeated.
"""

import io
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import requests
from PIL import Image

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
LAUNCH = HERE / "web_launch.py"
ARTIFACTS = REPO / "test-artifacts" / "web"
START_TIMEOUT_S = 90
JOB_TIMEOUT_S = 120
TOWEL = REPO / "tests" / "data" / "real" / "flash_pair_towel"
"""The real flash (point.jpg) / no-flash (ambient.jpg) pair, 800 x 600."""

CHROMIUM = shutil.which("chromium")
PHONE = {"viewport": {"width": 390, "height": 844}, "device_scale_factor": 2, "is_mobile": True,
         "has_touch": True}
"""The phone profile of the browser tests (a 390 x 844 CSS-pixel portrait phone)."""
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-fake-device-for-media-stream",
                  "--use-fake-ui-for-media-stream", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync"]
BROWSER_TIMEOUT_MS = int(os.environ.get("SVBRDF_TEST_BROWSER_TIMEOUT_MS", 120_000))
VIDEO_FPS = 4
"""Frame rate of the fake camera; each photo is shown for VIDEO_FPS frames (one second)."""

FLASH_CONTROL_JS = """
(() => {
  // Emulate a phone whose browser can fire the flash (Chrome on Android reports fillLightMode "flash";
  // Chromium's fake camera reports none). takePhoto then falls back to a frame of the live video.
  if (!window.ImageCapture) return;
  const original = ImageCapture.prototype.getPhotoCapabilities;
  ImageCapture.prototype.getPhotoCapabilities = async function () {
    const caps = await original.call(this);
    return { fillLightMode: ["off", "flash"], imageWidth: caps.imageWidth, imageHeight: caps.imageHeight };
  };
})();
"""
"""An init script that gives the fake camera a controllable flash."""

NO_CAMERA_JS = "Object.defineProperty(navigator, 'mediaDevices', {value: undefined})"
"""An init script for a browser without camera access (a plain-http page, say)."""

FAST_ENV = {
    "SVBRDF_HEARTBEAT_S": "0.5",
    "SVBRDF_STALE_S": "4",
    "SVBRDF_JANITOR_S": "0.5",
    "SVBRDF_SSE_POLL_S": "0.1",
    "SVBRDF_MAX_CONTENT_LENGTH": str(3 * 2**20),
}


def jpeg_bytes(linear, quality=92):
    """Encode a linear float image (H, W, 3) as an sRGB JPEG."""
    from server.capture import linear_to_srgb

    srgb = np.round(linear_to_srgb(np.clip(linear, 0, 1)) * 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(srgb).save(buf, "JPEG", quality=quality)
    return buf.getvalue()


@pytest.fixture(scope="session")
def capture_pair():
    """A synthetic flash / no-flash pair (512 x 384 JPEGs) that passes the server's checks, plus its arrays."""
    from server.material import Camera
    from server.synth import MATERIALS, synth_capture

    material = MATERIALS["leather"]((384, 512), rng=0)
    capture = synth_capture(material, camera=Camera.from_focal_35mm(512, 384, 28.0), rng=0, n_heldout=0)
    return {"flash": jpeg_bytes(capture.flash), "noflash": jpeg_bytes(capture.noflash),
            "flash_linear": capture.flash, "noflash_linear": capture.noflash}


def write_y4m(path, frames, fps=VIDEO_FPS):
    """Write sRGB uint8 frames (each (H, W, 3), H and W even) as a Y4M video (4:2:0, full range).

    For Chromium's ``--use-file-for-fake-video-capture``, which plays the
    frames in a loop at ``fps`` frames per second.
    """
    chunks = []
    for frame in frames:
        rgb = np.asarray(frame, np.float64)
        r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        y = 0.299 * r + 0.587 * g + 0.114 * b
        u = 128 - 0.168736 * r - 0.331264 * g + 0.5 * b
        v = 128 + 0.5 * r - 0.418688 * g - 0.081312 * b
        sub = lambda c: c.reshape(c.shape[0] // 2, 2, c.shape[1] // 2, 2).mean(axis=(1, 3))  # noqa: E731
        planes = [np.clip(np.round(p), 0, 255).astype(np.uint8).tobytes() for p in (y, sub(u), sub(v))]
        chunks.append(b"FRAME\n" + b"".join(planes))
    h, w = np.asarray(frames[0]).shape[:2]
    path.write_bytes(f"YUV4MPEG2 W{w} H{h} F{fps}:1 Ip A1:1 C420jpeg XCOLORRANGE=FULL\n".encode() + b"".join(chunks))


def towel_frames():
    """The towel pair as sRGB uint8 arrays: {"flash": point.jpg, "noflash": ambient.jpg}."""
    return {role: np.asarray(Image.open(TOWEL / name).convert("RGB"))
            for role, name in (("flash", "point.jpg"), ("noflash", "ambient.jpg"))}


def write_towel_video(path):
    """Write the fake camera's video: the towel flash photo for 1 s, then the no-flash photo for 1 s."""
    frames = towel_frames()
    write_y4m(path, [frames["flash"]] * VIDEO_FPS + [frames["noflash"]] * VIDEO_FPS)
    return path


@pytest.fixture(scope="session")
def towel_video(tmp_path_factory):
    """The fake camera's Y4M of the towel pair (:func:`write_towel_video`)."""
    return write_towel_video(tmp_path_factory.mktemp("camera") / "towel.y4m")


@pytest.fixture(scope="module")
def browser(towel_video):
    """Headless Debian chromium with the towel pair as its fake camera (skipped without chromium/playwright)."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="needs the playwright package")
    if CHROMIUM is None:
        pytest.skip("needs Debian's chromium (apt-get install chromium)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                              args=CHROMIUM_FLAGS + [f"--use-file-for-fake-video-capture={towel_video}"])
        yield b
        b.close()


def open_page(browser, server, **profile):
    """A new context and page on ``server`` (the phone profile, overridden by ``profile``); errors collected."""
    context = browser.new_context(**{**PHONE, **profile}, accept_downloads=True, base_url=server.url, bypass_csp=True)
    page = context.new_page()
    page.set_default_timeout(BROWSER_TIMEOUT_MS)
    page.errors = []
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    return page


@pytest.fixture
def page(browser, server):
    """The phone page's browser tab (390 x 844); ``page.errors`` lists uncaught script errors."""
    page = open_page(browser, server)
    yield page
    page.context.close()


_JOB_OPTIONS_JS = """(() => {
    const options = OPTIONS;
    const open = XMLHttpRequest.prototype.open, send = XMLHttpRequest.prototype.send;
    XMLHttpRequest.prototype.open = function (method, url, ...rest) {
        this.jobPost = method === 'POST' && /\\/api\\/v1\\/jobs$/.test(url);
        return open.call(this, method, url, ...rest);
    };
    XMLHttpRequest.prototype.send = function (body) {
        if (this.jobPost && body instanceof FormData && !body.has('options')) body.append('options', options);
        return send.call(this, body);
    };
})();"""


def with_job_options(page, options):
    """Make the page's job submissions carry ``options`` (a dict; the page itself sends none).

    An init script (so call it before ``page.goto``) adds an ``options``
    field to the FormData the page posts to ``/api/v1/jobs``. (Rewriting the
    request in a Playwright route does not work: its body lacks the parts
    of files chosen through a file input.)
    """
    page.add_init_script(_JOB_OPTIONS_JS.replace("OPTIONS", json.dumps(json.dumps(options))))


def shoot_live(page, role):
    """Press the shutter just after the fake camera switched to ``role``'s photo ("flash" or "noflash").

    The towel video alternates the two photos every second; the page
    compares each video frame with small copies of both and clicks the
    shutter on the first frame of the wanted one.
    """
    frames = towel_frames()
    small = {k: np.asarray(Image.fromarray(v).convert("L").resize((16, 12), Image.BILINEAR), float).ravel().tolist()
             for k, v in frames.items()}
    page.evaluate("""([want, refs]) => new Promise((resolve) => {
        const video = document.getElementById('video');
        const canvas = Object.assign(document.createElement('canvas'), {width: 16, height: 12});
        const ctx = canvas.getContext('2d', {willReadFrequently: true});
        const nearest = () => {
            ctx.drawImage(video, 0, 0, 16, 12);
            const d = ctx.getImageData(0, 0, 16, 12).data;
            const dist = (ref) => ref.reduce((s, v, i) => {
                const g = 0.299 * d[4 * i] + 0.587 * d[4 * i + 1] + 0.114 * d[4 * i + 2];
                return s + (g - v) ** 2; }, 0);
            return dist(refs.flash) < dist(refs.noflash) ? 'flash' : 'noflash';
        };
        let last = nearest();
        const tick = () => {
            const now = nearest();
            if (now === want && last !== want) { document.getElementById('shutter').click(); resolve(); return; }
            last = now;
            video.requestVideoFrameCallback(tick);
        };
        video.requestVideoFrameCallback(tick);
    })""", [role, small])


class ServerProcess:
    """A ``svbrdf serve`` (or ``worker``) process of the tests."""

    def __init__(self, args, *, data_dir, env=None, log_name="server"):
        self.args = list(args)
        self.data_dir = Path(data_dir)
        self.env = {**os.environ, **FAST_ENV, **(env or {})}
        self.env["PYTHONPATH"] = str(REPO) + os.pathsep + self.env.get("PYTHONPATH", "")
        self.log_path = self.data_dir.parent / f"{log_name}-{int(time.time() * 1000)}.log"
        self.proc = None
        self.url = None

    def start(self, *, wait_for="listening on"):
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen([sys.executable, str(LAUNCH), *self.args], cwd=REPO, env=self.env,
                                     stdout=subprocess.PIPE, stderr=self.log, text=True)
        lines = queue.Queue()
        threading.Thread(target=self._pump, args=(lines,), daemon=True).start()
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            if wait_for in line:
                if "listening on" in line:
                    self.url = line.split("listening on ", 1)[1].split()[0].rstrip("/")
                return self
        self.stop()
        raise RuntimeError(f"{self.args[0]} did not start; log:\n{self.log_path.read_text()[-3000:]}")

    def _pump(self, lines):
        try:
            for line in self.proc.stdout:
                lines.put(line)
                self.log.write("[stdout] " + line)
                self.log.flush()
        except ValueError:  # stop() closed the pipe or the log
            pass

    def kill(self):
        """SIGKILL: the process gets no chance to clean up."""
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(30)
        self.stop()

    def stop(self):
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.kill()
        if self.proc and self.proc.stdout:
            self.proc.stdout.close()
        if getattr(self, "log", None):
            self.log.close()


def serve(data_dir, *extra, env=None, log_name="server"):
    """Start ``serve`` on a free loopback port; returns the ServerProcess (``.url``)."""
    args = ["serve", "--host", "127.0.0.1", "--port", "0", "--data-dir", str(data_dir), *extra]
    return ServerProcess(args, data_dir=data_dir, env=env, log_name=log_name).start()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """One embedded-mode server (SQLite queue, 1 worker thread) for a test module."""
    proc = serve(tmp_path_factory.mktemp("web") / "data")
    yield proc
    proc.stop()


@pytest.fixture
def api(server):
    """``requests`` helper bound to the module's server: ``api.get("/jobs/...")`` etc. under /api/v1."""
    return Api(server.url)


class Api:
    def __init__(self, url, token=None):
        self.root = url
        self.base = url + "/api/v1"
        self.session = requests.Session()
        if token:
            self.session.headers["Authorization"] = f"Bearer {token}"

    def get(self, path, **kw):
        return self.session.get(self.base + path, timeout=60, **kw)

    def delete(self, path, **kw):
        return self.session.delete(self.base + path, timeout=60, **kw)

    def post_job(self, flash=None, noflash=None, **fields):
        """POST /jobs with ``flash`` (bytes, or a list of them: one ``flash`` part each) and ``noflash``."""
        files = []
        for index, data in enumerate([] if flash is None else flash if isinstance(flash, list) else [flash]):
            files.append(("flash", (f"flash{index + 1}.jpg", data, "image/jpeg")))
        if noflash is not None:
            files.append(("noflash", ("noflash.jpg", noflash, "image/jpeg")))
        return self.session.post(self.base + "/jobs", files=files or None, data=fields, timeout=60)

    def wait(self, job_id, states=("succeeded", "failed"), timeout=JOB_TIMEOUT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            job = self.get(f"/jobs/{job_id}").json()
            if job["state"] in states:
                return job
            time.sleep(0.2)
        raise AssertionError(f"job {job_id} still {job['state']} after {timeout} s: {job}")
