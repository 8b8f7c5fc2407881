"""``svbrdf worker``: a process that runs queued jobs from Redis (scale-out mode)."""

from __future__ import annotations

import logging
import signal
import threading

from .service import Jobs
from .settings import Settings

log = logging.getLogger(__name__)


def run_worker(settings, *, stop=None):
    """Consume the queue of ``settings`` until SIGINT / SIGTERM (or ``stop`` is set).

    Parameters
    ----------
    settings : Settings
        Needs ``redis_url`` (embedded-mode jobs run inside ``svbrdf serve``)
        and ``workers`` >= 1 (threads in this process).
    stop : threading.Event, optional
        Ends the worker when set (signals set it too, from the main thread).

    Notes
    -----
    The process also runs the janitor, so a job whose worker was killed is
    requeued even when no web server is up. A job interrupted by SIGTERM is
    not finished; its heartbeat stops and another worker takes it over after
    ``stale_s`` seconds.
    """
    if not isinstance(settings, Settings):
        raise ValueError(f"settings must be a Settings, got {type(settings).__name__}")
    if not settings.redis_url:
        raise ValueError("svbrdf worker needs a Redis URL (--redis-url or SVBRDF_REDIS_URL); without one the "
                         "web server (svbrdf serve) runs the jobs itself")
    if settings.workers < 1:
        raise ValueError(f"workers must be at least 1, got {settings.workers}")
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: stop.set())
    jobs = Jobs(settings)
    try:
        jobs.start_workers()
        jobs.start_janitor()
        log.info("worker %s consuming %s with %d thread(s)", jobs.worker_id, settings.redis_url, settings.workers)
        while not stop.wait(0.5):
            pass
    finally:
        jobs.close()
