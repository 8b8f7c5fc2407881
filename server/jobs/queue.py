"""The Huey instance, from the configuration.

SqliteHuey and RedisHuey differ only in their storage (STYLE.md item 12), so
:func:`make_huey` picks one constructor and the task code is the same:

- no Redis URL: ``SqliteHuey`` with its queue in ``<data_dir>/queue.sqlite3``,
  consumed by worker threads inside the web server process
  (:func:`start_embedded_consumer`): nothing else to install or run;
- a Redis URL: ``RedisHuey``; ``svbrdf worker`` processes on any number of
  machines consume it (they need the same data directory, e.g. a shared
  volume, for the photos and results).

Huey's queue is not acknowledged: a task taken by a worker that dies is gone
from the queue. The job records make up for it (heartbeats and
:meth:`server.jobs.Jobs.reap`), so the queue only carries ``(job_id,
attempt)`` messages.
"""

from __future__ import annotations

from pathlib import Path

from huey import RedisHuey, SqliteHuey
from huey.consumer import Consumer


def make_huey(*, data_dir, redis_url=None, name="svbrdf"):
    """Build the Huey instance of a deployment.

    Parameters
    ----------
    data_dir : str or Path
        The data directory (holds the SQLite queue in embedded mode).
    redis_url : str, optional
        Redis URL; selects RedisHuey.
    name : str
        Queue name (also the key prefix in Redis).

    Returns
    -------
    huey.Huey
        With results off: job outcomes live in the job records.
    """
    if redis_url:
        return RedisHuey(name, url=redis_url, results=False, blocking=True, read_timeout=1)
    path = Path(data_dir)
    path.mkdir(parents=True, exist_ok=True)
    return SqliteHuey(name, filename=str(path / "queue.sqlite3"), results=False, timeout=30)


class EmbeddedConsumer(Consumer):
    """A Huey consumer whose worker threads run inside another program (the web server).

    It leaves the signal handlers to the host program and has no main loop:
    :meth:`start` launches the threads (daemons), :meth:`stop` ends them.
    """

    def _set_signal_handlers(self):
        pass


def start_embedded_consumer(huey, *, workers=1):
    """Start ``workers`` Huey worker threads in this process; returns the consumer.

    Parameters
    ----------
    huey : huey.Huey
    workers : int
        Number of worker threads (each runs one job at a time).
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive int, got {workers!r}")
    consumer = EmbeddedConsumer(huey, workers=workers, worker_type="thread", periodic=False,
                                initial_delay=0.1, backoff=1.15, max_delay=1.0, check_worker_health=False)
    consumer.start()
    return consumer
