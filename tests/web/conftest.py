"""Fixtures of the web and jobs tests: test photos, real server processes on loopback, a browser.

Servers run ``tests/web/web_launch.py serve`` (the ``svbrdf`` command with the
test-only methods ``fake_pair`` / ``fake_flash`` registered) on 127.0.0.1 with
a free port, short heartbeat and janitor intervals, and their own data folder.
"""

import io
import os
import queue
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
        files = {}
        if flash is not None:
            files["flash"] = ("flash.jpg", flash, "image/jpeg")
        if noflash is not None:
            files["noflash"] = ("noflash.jpg", noflash, "image/jpeg")
        return self.session.post(self.base + "/jobs", files=files or None, data=fields, timeout=60)

    def wait(self, job_id, states=("succeeded", "failed"), timeout=JOB_TIMEOUT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            job = self.get(f"/jobs/{job_id}").json()
            if job["state"] in states:
                return job
            time.sleep(0.2)
        raise AssertionError(f"job {job_id} still {job['state']} after {timeout} s: {job}")
