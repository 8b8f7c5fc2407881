"""The janitor: requeue jobs whose worker stopped, delete expired jobs, in a background thread.

It runs in the web server and in every worker (:meth:`server.jobs.Jobs.start_janitor`).
"""

from __future__ import annotations

import logging
import shutil
import threading
import time

from .store import FINAL_STATES

__all__ = ["reap", "cleanup", "Janitor"]

log = logging.getLogger(__name__)


def reap(jobs, now=None):
    """Requeue (or fail) jobs whose worker stopped; requeue queued jobs missing from the queue.

    A running job without a heartbeat for ``stale_s`` goes back to the queue,
    up to ``max_attempts`` runs, and fails with a reason after that.

    Returns
    -------
    dict
        ``{"requeued": [...ids], "failed": [...ids]}``.
    """
    now = time.time() if now is None else now
    settings, store = jobs.settings, jobs.store
    stale = now - settings.stale_s
    done = {"requeued": [], "failed": []}
    for rec in store.records(states=("running",)):
        if (rec["heartbeat_at"] or rec["updated_at"]) >= stale:
            continue
        if rec["attempt"] >= settings.max_attempts:
            error = {"code": "worker_lost",
                     "message": f"The server stopped while reconstructing these photos ({rec['attempt']} "
                                "times). Submit them again; if this keeps happening, try smaller photos."}
            if store.update(rec["id"], {"state": "failed", "error": error, "finished_at": now, "stage": "failed"},
                            attempt=rec["attempt"], states=("running",)) is not None:
                done["failed"].append(rec["id"])
        elif _requeue(jobs, rec, "the worker stopped; trying again"):
            done["requeued"].append(rec["id"])
    waiting = [r for r in store.records(states=("queued",)) if r["updated_at"] < stale]
    if waiting:
        pending = {tuple(task.args) for task in jobs.huey.pending()}
        for rec in waiting:
            if (rec["id"], rec["attempt"]) not in pending and _requeue(jobs, rec, "queued again"):
                done["requeued"].append(rec["id"])
    return done


def _requeue(jobs, rec, detail):
    attempt = rec["attempt"] + 1
    if jobs.store.update(rec["id"], {"state": "queued", "stage": "queued", "attempt": attempt, "worker": None,
                                     "iteration": None, "expected_end_at": None, "detail": {"note": detail}},
                         attempt=rec["attempt"], states=(rec["state"],)) is None:
        return False
    jobs.tasks.run_job(rec["id"], attempt)
    return True


def cleanup(jobs, id_pattern, now=None):
    """Delete finished or queued jobs created more than ``job_ttl_s`` ago, and orphaned folders.

    Parameters
    ----------
    jobs : server.jobs.Jobs
    id_pattern : re.Pattern
        What a job folder's name looks like (other folders are left alone).
    now : float, optional
        The time (s since the epoch).

    Returns
    -------
    list of str
        The deleted job ids.
    """
    now = time.time() if now is None else now
    settings, store = jobs.settings, jobs.store
    cutoff = now - settings.job_ttl_s
    gone = []
    for rec in store.records(created_before=cutoff, states=FINAL_STATES + ("queued",)):
        store.delete(rec["id"])
        shutil.rmtree(jobs.jobs_dir / rec["id"], ignore_errors=True)
        gone.append(rec["id"])
    orphan_age = min(settings.job_ttl_s, 600.0)
    for folder in jobs.jobs_dir.iterdir():
        try:
            old = folder.stat().st_mtime < now - orphan_age
        except FileNotFoundError:
            continue
        if old and id_pattern.fullmatch(folder.name) and store.get(folder.name) is None:
            shutil.rmtree(folder, ignore_errors=True)
    return gone


class Janitor:
    """A daemon thread running ``jobs.reap()`` and ``jobs.cleanup()`` every ``janitor_s`` seconds until stopped."""

    def __init__(self, jobs):
        self._jobs = jobs
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="svbrdf-janitor", daemon=True)

    def start(self):
        self._thread.start()

    def stop(self):
        self._stop.set()

    def _loop(self):
        while not self._stop.wait(self._jobs.settings.janitor_s):
            try:
                self._jobs.reap()
                self._jobs.cleanup()
            except Exception:  # a database hiccup must not end the janitor
                log.exception("janitor pass failed")
