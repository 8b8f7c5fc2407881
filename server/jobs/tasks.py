"""The Huey tasks: thin wrappers that hand a job id to :class:`server.jobs.Jobs`.

Arguments are the job id and attempt number only (STYLE.md item 13): the
photos and results stay in the data directory, the state in the job store.
"""

from __future__ import annotations

import types


def register_tasks(huey, jobs):
    """Register the tasks of ``jobs`` on ``huey``.

    Parameters
    ----------
    huey : huey.Huey
        The queue (:func:`server.jobs.queue.make_huey`).
    jobs : server.jobs.Jobs
        Runs the work.

    Returns
    -------
    types.SimpleNamespace
        ``run_job``: the task wrapper; ``run_job(job_id, attempt)`` enqueues.
    """

    @huey.task()
    def run_job(job_id, attempt):
        """Reconstruct one capture job (a no-op if the job was deleted or handed on)."""
        jobs.run(job_id, attempt)

    return types.SimpleNamespace(run_job=run_job)
