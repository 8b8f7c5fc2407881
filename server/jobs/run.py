"""The worker side of jobs: claim a queued job, reconstruct it with progress and a heartbeat, publish the result.

Every method takes the same road (:func:`server.reconstruct.reconstruct`):
the job's inputs are the stored photos or the unpacked session folder.

Progress, as a person sees it:

- ``progress`` is the pipeline's fraction of the whole run, kept from going
  backwards: each write is the largest fraction reported so far in the
  job's life (a requeued attempt starts from where the last one got);
- ``stage`` is the code's name; its words for a person come from the
  method (:meth:`server.methods.Method.stage_label`, :func:`stage_label`);
- the estimated end (``expected_end_at``) is the time the run has taken
  divided by its progress, from :data:`ETA_FROM` on, smoothed
  exponentially (:data:`ETA_SMOOTHING`) because the stages' weights only
  roughly follow their times; :func:`eta_s` turns it into seconds left.
"""

from __future__ import annotations

import logging
import os
import shutil
import threading
import time

from server.capture import CaptureError
from server.fourier import RigDataError
from server.methods import METHODS
from server.reconstruct import reconstruct

__all__ = ["JobCancelled", "run_job", "eta_s", "stage_label", "estimate_end", "ETA_FROM", "ETA_SMOOTHING"]

log = logging.getLogger(__name__)

PROGRESS_EVERY_S = 0.2
"""Least seconds between two progress writes of the same stage."""

ETA_FROM = 0.1
"""Least progress at which a time estimate is made (before it, the photos' checks dominate the time)."""

ETA_SMOOTHING = 0.3
"""Weight of the newest estimate of the end time against the previous one."""

class JobCancelled(BaseException):
    """Raised inside a running job whose record was deleted or handed to another worker.

    A BaseException, like :class:`asyncio.CancelledError`, so that a method's
    broad ``except Exception`` does not swallow it.
    """

def run_job(jobs, job_id, attempt):
    """Run one attempt of a job (the Huey task's work, :meth:`server.jobs.Jobs.run`).

    Does nothing if the job was deleted, or requeued under a newer attempt.
    Never raises for a failed reconstruction: the reason goes to the record.
    """
    store = jobs.store
    now = time.time()
    claimed = store.update(job_id, {"state": "running", "stage": "starting", "started_at": now,
                                    "heartbeat_at": now, "worker": jobs.worker_id, "detail": None},
                           attempt=attempt, states=("queued",))
    if claimed is None:
        return
    folder = jobs.jobs_dir / job_id
    scratch = folder / f"result.attempt{attempt}"
    shutil.rmtree(scratch, ignore_errors=True)
    beat = _Heartbeat(store, job_id, attempt, jobs.settings.heartbeat_s)
    beat.start()
    try:
        outcome = _reconstruct(jobs, claimed, folder, scratch, beat)
    except JobCancelled:
        outcome = None
    finally:
        beat.stop()
    if outcome is not None:
        if outcome["state"] == "succeeded":
            final = folder / "result"
            shutil.rmtree(final, ignore_errors=True)
            os.replace(scratch, final)
        outcome["finished_at"] = time.time()
        if store.update(job_id, outcome, attempt=attempt, states=("running",)) is not None:
            shutil.rmtree(scratch, ignore_errors=True)
            return
    # deleted meanwhile, or handed to another worker
    shutil.rmtree(scratch, ignore_errors=True)
    if store.get(job_id) is None:
        shutil.rmtree(folder, ignore_errors=True)

def _reconstruct(jobs, record, folder, scratch, beat):
    inputs = record["inputs"]
    job_id, attempt = record["id"], record["attempt"]
    settings = jobs.settings
    last = {"stage": None, "at": 0.0, "progress": float(record["progress"] or 0.0), "end": None}

    def progress(stage, fraction, **details):
        if beat.lost.is_set():
            raise JobCancelled
        now = time.monotonic()
        if stage == last["stage"] and now - last["at"] < PROGRESS_EVERY_S and fraction < 1:
            return
        last.update(stage=stage, at=now)
        detail = {k: v for k, v in details.items() if _json_scalar(v)} or None
        iteration = details.get("iteration")
        last["progress"] = max(last["progress"], round(min(max(float(fraction), 0.0), 1.0), 4))
        last["end"] = estimate_end(record["started_at"], last["progress"], time.time(), last["end"])
        fields = {"stage": str(stage), "progress": last["progress"], "expected_end_at": last["end"],
                  "iteration": iteration if isinstance(iteration, int) else None, "detail": detail}
        if jobs.store.update(job_id, fields, attempt=attempt, states=("running",)) is None:
            beat.lost.set()
            raise JobCancelled

    spec = METHODS.get(record["method"])
    session = spec is not None and spec.inputs == "session"
    if session:
        sources, photo_options = folder / "session", {}
    else:
        flash = inputs["flash"]                 # a job queued by an earlier version holds one photo's dict
        sources = [folder / photo["file"] for photo in ([flash] if isinstance(flash, dict) else flash)]
        guide = folder / inputs["noflash"]["file"] if inputs.get("noflash") else None
        geometry = (folder / inputs["geometry"]["file"]).read_bytes() if inputs.get("geometry") else None
        photo_options = {"guide": guide, "geometry": geometry, "colorspace": inputs["colorspace"],
                         "focal_35mm": inputs["focal_35mm"]}
    try:
        result, written = reconstruct(record["method"], sources, scratch, options=record["options"],
                                      max_pixels=settings.max_pixels, max_texels=settings.max_session_texels,
                                      progress=progress, **photo_options)
    except (CaptureError, RigDataError) as error:
        return _failed(error.as_dict())
    except ValueError as error:  # a method's own input check
        return _failed({"code": "method_rejected",
                        "message": f"The reconstruction stopped: {error}. If you set options, change them "
                                   f"and submit again; otherwise report job {job_id}."})
    except MemoryError:
        return _failed({"code": "out_of_memory",
                        "message": "The server ran out of memory solving this rig session. Record a smaller "
                                   "texel grid." if session else
                        "The server ran out of memory reconstructing these photos. Upload smaller photos "
                        "(about 12 megapixels or less)."})
    except Exception as error:  # a bug in a method must not take the worker down
        log.exception("job %s failed", job_id)
        return _failed({"code": "internal_error",
                        "message": f"The reconstruction failed unexpectedly ({type(error).__name__}: "
                                   f"{error}). Try again; if it fails again, report job {job_id}."})
    info = result.info
    return {"state": "succeeded", "stage": "done", "progress": 1.0, "expected_end_at": None, "files": sorted(written),
            "warnings": info.get("warnings", record["warnings"]), "timings": info.get("timings", {}),
            "detail": None}

def estimate_end(started_at, progress, now, previous=None):
    """The estimated end time of a run (UNIX seconds), or None before :data:`ETA_FROM`.

    Parameters
    ----------
    started_at : float
        When the run started (UNIX seconds).
    progress : float
        Its fraction done, in [0, 1].
    now : float
        The time of the report (UNIX seconds).
    previous : float, optional
        The last estimate, smoothed with the new one by :data:`ETA_SMOOTHING`.

    Returns
    -------
    float or None

    Examples
    --------
    >>> estimate_end(100.0, 0.5, 160.0)
    220.0
    >>> estimate_end(100.0, 0.5, 160.0, previous=200.0)
    206.0
    >>> estimate_end(100.0, 0.05, 110.0) is None
    True
    """
    if started_at is None or progress < ETA_FROM:
        return previous
    raw = started_at + (now - started_at) / progress
    return round(raw if previous is None else previous + ETA_SMOOTHING * (raw - previous), 3)

def eta_s(record, now=None):
    """Estimated seconds left of a job: 0 once it succeeded, None when unknown (queued, failed, too early).

    Never negative: a run past its estimated end has 0 left until its next report moves the estimate.
    """
    if record["state"] == "succeeded":
        return 0.0
    end = record.get("expected_end_at")
    if record["state"] != "running" or end is None:
        return None
    return round(max(0.0, end - (time.time() if now is None else now)), 1)

def stage_label(record):
    """The job's stage in plain words (:meth:`server.methods.Method.stage_label` of its method)."""
    spec = METHODS.get(record["method"])
    stage = record["stage"] or "queued"
    return spec.stage_label(stage) if spec is not None else str(stage).replace("_", " ").capitalize()

def _json_scalar(value):
    return value is None or isinstance(value, (bool, int, float, str))

def _failed(error):
    return {"state": "failed", "stage": "failed", "error": error, "detail": None, "expected_end_at": None}

class _Heartbeat:
    """Writes ``heartbeat_at`` every ``interval`` seconds; sets ``lost`` when the record is gone or handed on."""

    def __init__(self, store, job_id, attempt, interval):
        self._store, self._job_id, self._attempt, self._interval = store, job_id, attempt, interval
        self.lost = threading.Event()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"heartbeat-{job_id[:6]}", daemon=True)

    def start(self):
        self._thread.start()

    def stop(self):
        self._done.set()
        self._thread.join()

    def _loop(self):
        while not self._done.wait(self._interval):
            try:
                alive = self._store.update(self._job_id, {"heartbeat_at": time.time()}, attempt=self._attempt,
                                           states=("running",))
            except Exception:  # the store is briefly unreachable: try again next beat
                log.exception("heartbeat of job %s failed", self._job_id)
                continue
            if alive is None:
                self.lost.set()
                return
