"""Capture jobs: the job store, the Huey queue and the work a worker does.

::

    from server.jobs import Jobs, Settings

    jobs = Jobs(Settings(data_dir="data"))      # SQLite store and queue in data/
    jobs.start_workers(1)                        # embedded worker thread
    record = jobs.submit(flash=open("flash.jpg", "rb").read(), noflash=open("noflash.jpg", "rb").read())
    jobs.get(record["id"])["state"]              # 'queued' -> 'running' -> 'succeeded' | 'failed'

With ``Settings(redis_url=...)`` the records and the queue live in Redis and
``svbrdf worker`` processes (:func:`run_worker`) do the work. See
:mod:`server.jobs.service` for the life of a job and the data layout,
:mod:`server.jobs.settings`, :mod:`~server.jobs.submit`, :mod:`~server.jobs.run` and
:mod:`~server.jobs.janitor` for its parts, :mod:`server.jobs.store` for the records.
"""

from .queue import EmbeddedConsumer, make_huey, start_embedded_consumer
from .run import JobCancelled, eta_s, stage_label
from .service import DOWNLOADS, ID_PATTERN, TEXTURE_MAPS, Jobs
from .settings import Settings
from .submit import PHOTO_ROLES, SubmitError, default_method, method_catalogue
from .store import FIELDS, FINAL_STATES, STATES, JobStore, RedisJobStore, SqliteJobStore, open_store
from .worker import run_worker

__all__ = [
    "Jobs", "Settings", "SubmitError", "JobCancelled", "ID_PATTERN", "PHOTO_ROLES", "TEXTURE_MAPS", "DOWNLOADS",
    "eta_s", "stage_label", "default_method",
    "method_catalogue", "run_worker",
    "JobStore", "SqliteJobStore", "RedisJobStore", "open_store", "STATES", "FINAL_STATES", "FIELDS",
    "make_huey", "EmbeddedConsumer", "start_embedded_consumer",
]
