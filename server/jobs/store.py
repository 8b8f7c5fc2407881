"""Job records: what the web server, the workers and the janitor share about each job.

A record is a JSON-ready dict (see :data:`FIELDS`). Its ``state`` moves
``queued -> running -> succeeded | failed``; a deleted job has no record. A
running job may go back to ``queued`` with ``attempt + 1`` when its worker
stopped sending heartbeats (:meth:`server.jobs.Jobs.reap`).

Every change goes through :meth:`JobStore.update`, a compare-and-set: it
applies only while the record's ``attempt`` (and, if given, ``state``) match
what the caller saw, and bumps ``version``. So a worker whose job was deleted
or handed to another worker finds out on its next write (``update`` returns
None) and stops, and two janitors never requeue the same job twice.

Two stores share the interface and differ only in where records live, the
way Huey's storages do (STYLE.md item 12):

- :class:`SqliteJobStore`: one SQLite file in the data directory (WAL mode);
  the embedded default, for one host. Do not put it on a network filesystem.
- :class:`RedisJobStore`: one JSON value per job in Redis, with a sorted set
  of ids by creation time; for web servers and workers on several machines.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from pathlib import Path

STATES = ("queued", "running", "succeeded", "failed")
"""Job states; the last two are final."""

FINAL_STATES = ("succeeded", "failed")

FIELDS = (
    "id", "state", "method", "options", "inputs", "created_at", "updated_at", "started_at", "finished_at",
    "stage", "progress", "iteration", "detail", "warnings", "timings", "error", "files", "attempt", "worker",
    "heartbeat_at", "version", "expected_end_at", "client",
)
"""Keys of a job record. Times are UNIX seconds (float); ``progress`` is in [0, 1] and never decreases
over the job's life (a requeued attempt keeps it); ``expected_end_at`` is the running job's estimated end
(:func:`server.jobs.run.eta_s`); ``client`` is who submitted it, as the web layer tells clients apart
(:mod:`server.web.quotas`), or None."""


def new_record(job_id, *, method, options, inputs, warnings, client=None, now=None):
    """A fresh ``queued`` record.

    Parameters
    ----------
    job_id : str
        The job's unguessable id.
    method : str
        Reconstruction method name.
    options : dict
        Method options (JSON values).
    inputs : dict
        Description of the uploaded photos (role -> {"size", "format", "bytes"}).
    warnings : list of dict
        Input-check warnings found at upload.
    client : str, optional
        Who submitted it (the per-client job limit counts records by this).
    now : float, optional
        Creation time (UNIX seconds); default the current time.
    """
    now = time.time() if now is None else now
    return {
        "id": job_id, "state": "queued", "method": method, "options": dict(options), "inputs": inputs,
        "created_at": now, "updated_at": now, "started_at": None, "finished_at": None,
        "stage": "queued", "progress": 0.0, "iteration": None, "detail": None,
        "warnings": list(warnings), "timings": {}, "error": None, "files": [],
        "attempt": 1, "worker": None, "heartbeat_at": None, "version": 1, "expected_end_at": None,
        "client": client,
    }


def _matches(doc, attempt, states):
    return (attempt is None or doc["attempt"] == attempt) and (states is None or doc["state"] in states)


def _merge(doc, fields, now):
    unknown = set(fields) - set(FIELDS)
    if unknown:
        raise ValueError(f"unknown job record fields {sorted(unknown)}")
    doc = dict(doc, **fields)
    doc["updated_at"] = now
    doc["version"] += 1
    return doc


class JobStore:
    """The interface of the job stores (see the module docstring)."""

    def create(self, record):
        """Insert a new record (from :func:`new_record`)."""
        raise NotImplementedError

    def get(self, job_id):
        """The record of ``job_id``, or None."""
        raise NotImplementedError

    def update(self, job_id, fields, *, attempt=None, states=None):
        """Merge ``fields`` into the record if it matches; return the new record or None.

        Parameters
        ----------
        job_id : str
        fields : dict
            Keys from :data:`FIELDS` (``updated_at`` and ``version`` are set here).
        attempt : int, optional
            Apply only if the record's ``attempt`` equals this.
        states : tuple of str, optional
            Apply only if the record's ``state`` is one of these.
        """
        raise NotImplementedError

    def delete(self, job_id):
        """Remove the record; True if there was one."""
        raise NotImplementedError

    def records(self, *, states=None, created_before=None):
        """All records (oldest first), optionally filtered by state and creation time."""
        raise NotImplementedError

    def close(self):
        """Release connections."""


class SqliteJobStore(JobStore):
    """Job records in one SQLite file (one connection per thread, WAL journal).

    Parameters
    ----------
    path : str or Path
        Database file, created with its table if missing.
    timeout : float
        Seconds to wait for a lock held by another writer.
    """

    def __init__(self, path, *, timeout=30.0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._timeout = timeout
        self._local = threading.local()
        with self._transaction() as conn:
            conn.execute("create table if not exists jobs (id text primary key, state text not null, "
                         "created_at real not null, doc text not null)")
            conn.execute("create index if not exists jobs_state_created on jobs (state, created_at)")

    def _conn(self):
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(self.path, timeout=self._timeout, isolation_level=None,
                                   check_same_thread=False)
            conn.execute("pragma journal_mode=wal")
            conn.execute("pragma synchronous=normal")
            self._local.conn = conn
        return conn

    class _Txn:
        def __init__(self, conn):
            self.conn = conn

        def __enter__(self):
            self.conn.execute("begin immediate")
            return self.conn

        def __exit__(self, kind, value, tb):
            self.conn.execute("commit" if kind is None else "rollback")

    def _transaction(self):
        return self._Txn(self._conn())

    def create(self, record):
        with self._transaction() as conn:
            conn.execute("insert into jobs (id, state, created_at, doc) values (?, ?, ?, ?)",
                         (record["id"], record["state"], record["created_at"], json.dumps(record)))

    def get(self, job_id):
        row = self._conn().execute("select doc from jobs where id = ?", (job_id,)).fetchone()
        return None if row is None else json.loads(row[0])

    def update(self, job_id, fields, *, attempt=None, states=None):
        with self._transaction() as conn:
            row = conn.execute("select doc from jobs where id = ?", (job_id,)).fetchone()
            if row is None:
                return None
            doc = json.loads(row[0])
            if not _matches(doc, attempt, states):
                return None
            doc = _merge(doc, fields, time.time())
            conn.execute("update jobs set state = ?, doc = ? where id = ?", (doc["state"], json.dumps(doc), job_id))
            return doc

    def delete(self, job_id):
        with self._transaction() as conn:
            return conn.execute("delete from jobs where id = ?", (job_id,)).rowcount == 1

    def records(self, *, states=None, created_before=None):
        sql, params = "select doc from jobs where 1", []
        if states is not None:
            sql += f" and state in ({', '.join('?' * len(states))})"
            params += list(states)
        if created_before is not None:
            sql += " and created_at < ?"
            params.append(created_before)
        rows = self._conn().execute(sql + " order by created_at", params).fetchall()
        return [json.loads(doc) for doc, in rows]

    def close(self):
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None


class RedisJobStore(JobStore):
    """Job records in Redis: key ``<prefix>:job:<id>`` holds the JSON record,
    sorted set ``<prefix>:jobs`` the ids by creation time.

    Parameters
    ----------
    url : str
        Redis URL, e.g. ``redis://127.0.0.1:6379/0``.
    prefix : str
        Key prefix (the queue name), so several deployments can share a server.
    """

    def __init__(self, url, *, prefix="svbrdf"):
        import redis

        self._redis = redis.Redis.from_url(url)
        self._prefix = prefix
        self._index = f"{prefix}:jobs"

    def _key(self, job_id):
        return f"{self._prefix}:job:{job_id}"

    def create(self, record):
        pipe = self._redis.pipeline()
        pipe.set(self._key(record["id"]), json.dumps(record))
        pipe.zadd(self._index, {record["id"]: record["created_at"]})
        pipe.execute()

    def get(self, job_id):
        raw = self._redis.get(self._key(job_id))
        return None if raw is None else json.loads(raw)

    def update(self, job_id, fields, *, attempt=None, states=None):
        key = self._key(job_id)
        result = []

        def apply(pipe):
            raw = pipe.get(key)
            if raw is None:
                return
            doc = json.loads(raw)
            if not _matches(doc, attempt, states):
                return
            doc = _merge(doc, fields, time.time())
            pipe.multi()
            pipe.set(key, json.dumps(doc))
            result.append(doc)

        self._redis.transaction(apply, key)
        return result[-1] if result else None

    def delete(self, job_id):
        pipe = self._redis.pipeline()
        pipe.delete(self._key(job_id))
        pipe.zrem(self._index, job_id)
        return bool(pipe.execute()[0])

    def records(self, *, states=None, created_before=None):
        ids = self._redis.zrangebyscore(self._index, "-inf", f"({created_before}" if created_before else "+inf")
        if not ids:
            return []
        docs = [json.loads(raw) for raw in self._redis.mget([self._key(i.decode()) for i in ids]) if raw]
        return [d for d in docs if states is None or d["state"] in states]

    def close(self):
        self._redis.close()


def open_store(*, data_dir, redis_url=None, prefix="svbrdf"):
    """The job store for a configuration: Redis when ``redis_url`` is set, else SQLite in ``data_dir``."""
    if redis_url:
        return RedisJobStore(redis_url, prefix=prefix)
    return SqliteJobStore(Path(data_dir) / "jobs.sqlite3")
