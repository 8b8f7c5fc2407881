"""Scale-out: a real Redis server, a web server without workers, two ``svbrdf worker`` processes.

Jobs must spread over both workers, and none may be lost when one worker is
killed mid-job: the janitor notices the missing heartbeat and the other worker
runs the job again. Uses ``SVBRDF_TEST_REDIS_URL`` when set (CI starts
redis-server), else starts Debian's ``redis-server`` on a free loopback port.
"""

import json
import os
import shutil
import socket
import subprocess
import time

import pytest

from .conftest import Api, ServerProcess, serve

pytestmark = pytest.mark.skipif(
    not os.environ.get("SVBRDF_TEST_REDIS_URL") and shutil.which("redis-server") is None,
    reason="needs Redis: install Debian's redis-server (apt-get install redis-server) or set SVBRDF_TEST_REDIS_URL")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def redis_url(tmp_path_factory):
    if os.environ.get("SVBRDF_TEST_REDIS_URL"):
        yield os.environ["SVBRDF_TEST_REDIS_URL"]
        return
    port = _free_port()
    folder = tmp_path_factory.mktemp("redis")
    proc = subprocess.Popen(["redis-server", "--port", str(port), "--bind", "127.0.0.1", "--save", "",
                             "--appendonly", "no", "--dir", str(folder)], stdout=subprocess.DEVNULL)
    import redis

    client = redis.Redis(port=port)
    deadline = time.monotonic() + 30
    while True:
        try:
            client.ping()
            break
        except redis.ConnectionError:
            if time.monotonic() > deadline:
                proc.kill()
                raise
            time.sleep(0.1)
    client.close()
    yield f"redis://127.0.0.1:{port}/0"
    proc.terminate()
    proc.wait(30)


def test_two_workers_share_the_jobs_and_a_killed_one_loses_none(tmp_path, redis_url, capture_pair):
    from server.jobs import RedisJobStore

    data = tmp_path / "data"
    queue = f"svbrdftest{int(time.time() * 1000)}"  # own keys in a shared Redis
    env = {"SVBRDF_QUEUE_NAME": queue}
    # six jobs from one client at once: above the per-client default of active jobs
    web = serve(data, "--redis-url", redis_url, env={**env, "SVBRDF_MAX_ACTIVE_JOBS": "6"}, log_name="redis-web")
    workers = [ServerProcess(["worker", "--data-dir", str(data), "--redis-url", redis_url], data_dir=data,
                             env=env, log_name=f"redis-worker-{i}").start(wait_for="svbrdf worker: consuming")
               for i in range(2)]
    store = RedisJobStore(redis_url, prefix=queue)
    try:
        api = Api(web.url)
        assert api.get("/health").json()["backend"] == "redis"
        ids = [api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair",
                            options=json.dumps({"steps": 8, "delay": 0.25})).json()["id"] for _ in range(6)]
        # wait until both workers are busy, then kill the first one mid-job
        deadline = time.monotonic() + 120
        while True:
            running = [store.get(i) for i in ids]
            running = [r for r in running if r["state"] == "running"]
            if len({r["worker"] for r in running}) == 2:
                break
            assert time.monotonic() < deadline, "the two workers never ran jobs at the same time"
            time.sleep(0.1)
        pid = workers[0].proc.pid
        victim = next(r for r in running if r["worker"].endswith(f":{pid}"))
        workers[0].kill()

        finals = [api.wait(i, timeout=240) for i in ids]
        assert all(f["state"] == "succeeded" for f in finals), finals
        records = {i: store.get(i) for i in ids}
        assert records[victim["id"]]["attempt"] == 2
        assert records[victim["id"]]["worker"].endswith(f":{workers[1].proc.pid}")
        assert {r["worker"].rsplit(":", 1)[1] for r in records.values()} <= {str(pid), str(workers[1].proc.pid)}
    finally:
        store.close()
        for proc in workers:
            proc.stop()
        web.stop()
