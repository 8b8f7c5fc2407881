"""Capture jobs: submit photos, run the reconstruction on a worker, keep the result.

:class:`Jobs` is the one front door the web API (and anything else) uses; it
owns the job store, the Huey queue and the data directory::

    <data_dir>/jobs.sqlite3          job records (embedded mode; Redis otherwise)
    <data_dir>/queue.sqlite3         the Huey queue (embedded mode)
    <data_dir>/jobs/<id>/flash.jpg   the uploaded photos, under server-chosen names
    <data_dir>/jobs/<id>/session/    or an uploaded rig session (manifest and photos/)
    <data_dir>/jobs/<id>/result/     the result folder (server.export layout), once done

Life of a job: :meth:`Jobs.submit` decodes and checks the photos (so bad
input is refused at once, with the :class:`server.capture.CaptureError`
message), stores them and enqueues ``(job_id, attempt)``. A worker's
:meth:`Jobs.run` claims the job (``queued -> running``), runs
:func:`server.reconstruct.reconstruct` into a scratch folder, reports progress
and a heartbeat, and publishes the folder as ``result/`` when it succeeds.
A rig session (:meth:`Jobs.submit_session`, a zip of a session folder) is the
same kind of job with method ``fourier``: unpacked and read
(:func:`server.fourier.session.unpack_session`,
:func:`server.reconstruct.check_session`) before it is queued, so an unsafe
archive or an unusable session is refused at once and leaves no folder; the
worker runs :func:`server.reconstruct.reconstruct_session`.
:meth:`Jobs.reap` (the janitor, in the web server and in every worker) puts
jobs whose worker stopped beating back in the queue, up to ``max_attempts``
runs, and fails them with a reason after that; :meth:`Jobs.cleanup` deletes
jobs older than ``job_ttl_s``.
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
import os
import re
import secrets
import shutil
import socket
import threading
import time
from pathlib import Path

import numpy as np

from server.capture import DEFAULT_MAX_PIXELS, CaptureError, load_photo, validate_capture
from server.fourier import RigDataError

from .queue import make_huey, start_embedded_consumer
from .store import FINAL_STATES, new_record, open_store
from .tasks import register_tasks

log = logging.getLogger(__name__)

ID_PATTERN = re.compile(r"[A-Za-z0-9_-]{24}")
"""Job ids: 24 URL-safe characters from :func:`secrets.token_urlsafe` (144 random bits)."""

PHOTO_ROLES = {"flash": "Flash photo", "noflash": "No-flash photo"}
"""Upload roles and the names used for them in messages."""

TEXTURE_MAPS = ("diffuse", "specular", "roughness", "normal", "anisotropy")
"""Maps :meth:`Jobs.texture` serves as viewer textures."""

_EXTENSIONS = {"JPEG": "jpg", "PNG": "png", "HEIF": "heic"}
_FIT_ARGUMENTS = ("flash", "noflash", "camera", "progress")
_PROGRESS_EVERY_S = 0.2


@dataclasses.dataclass(frozen=True)
class Settings:
    """Configuration of the job machinery (config keys in capitals, e.g. ``DATA_DIR``).

    Attributes
    ----------
    data_dir : str
        Folder of the photos, results and (embedded mode) the SQLite files.
    redis_url : str or None
        Redis URL: job records and the queue go to Redis, workers are
        ``svbrdf worker`` processes. None: the embedded SQLite default.
    queue_name : str
        Huey queue name and Redis key prefix.
    workers : int
        Worker threads started inside the web server (embedded mode) or by
        ``svbrdf worker``; 0 starts none.
    max_pixels : int
        Largest photo (width x height) decoded; bigger ones are refused.
    heartbeat_s : float
        Seconds between a running job's heartbeats.
    stale_s : float
        A running job without a heartbeat for this long has lost its worker.
    max_attempts : int
        Runs of a job before a lost worker fails it.
    job_ttl_s : float
        Jobs older than this (seconds) are deleted with their files.
    janitor_s : float
        Seconds between janitor passes (reap, cleanup).
    check_concurrency : int
        Uploads decoded and checked at the same time (bounds memory).
    max_session_bytes : int
        Largest unpacked size of an uploaded rig session (bytes; zip bombs).
    max_session_texels : int
        Largest texel grid (rows x cols) of a rig session.
    """

    data_dir: str
    redis_url: str | None = None
    queue_name: str = "svbrdf"
    workers: int = 1
    max_pixels: int = DEFAULT_MAX_PIXELS
    heartbeat_s: float = 5.0
    stale_s: float = 30.0
    max_attempts: int = 2
    job_ttl_s: float = 3 * 24 * 3600.0
    janitor_s: float = 10.0
    check_concurrency: int = 2
    max_session_bytes: int = 256 * 2**20
    max_session_texels: int = 512 * 512

    def __post_init__(self):
        if not self.data_dir:
            raise ValueError("data_dir must be a folder path")
        for name in ("workers", "max_pixels", "max_attempts", "check_concurrency", "max_session_bytes",
                     "max_session_texels"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "workers" else 1):
                raise ValueError(f"{name} must be a {'non-negative' if name == 'workers' else 'positive'} int, "
                                 f"got {value!r}")
        for name in ("heartbeat_s", "stale_s", "job_ttl_s", "janitor_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
        if self.stale_s <= self.heartbeat_s:
            raise ValueError(f"stale_s ({self.stale_s}) must exceed heartbeat_s ({self.heartbeat_s})")

    @classmethod
    def from_mapping(cls, config):
        """Settings from a mapping with capitalised keys (a Flask config); missing keys keep defaults."""
        values = {}
        for field in dataclasses.fields(cls):
            key = field.name.upper()
            if key in config and config[key] is not None or field.name == "data_dir":
                values[field.name] = config.get(key)
        if values.get("redis_url") == "":
            values["redis_url"] = None
        return cls(**values)


class SubmitError(ValueError):
    """A job request that cannot be accepted (not a photo problem).

    Attributes
    ----------
    code : str
        ``unknown_method``, ``missing_photo``, ``missing_session`` or ``bad_options``.
    message : str
        What to change, in words for the user.
    field : str or None
        The request field at fault.
    """

    def __init__(self, code, message, *, field=None):
        super().__init__(message)
        self.code, self.message, self.field = code, message, field

    def as_dict(self):
        """``{"code", "message", "field"}``."""
        return {"code": self.code, "message": self.message, "field": self.field}


class JobCancelled(BaseException):
    """Raised inside a running job whose record was deleted or handed to another worker.

    A BaseException, like :class:`asyncio.CancelledError`, so that a method's
    broad ``except Exception`` does not swallow it.
    """


def method_catalogue():
    """The registered reconstruction methods as JSON-ready dicts.

    Returns
    -------
    list of dict
        ``name``, ``description``, ``needs_noflash``, ``kind`` and ``options``
        (name -> default, for the method's keyword options with JSON defaults).
    """
    from server.reconstruct import METHODS

    out = []
    for name, spec in METHODS.items():
        entry = {"name": name, "description": spec.description, "needs_noflash": spec.needs_noflash,
                 "kind": spec.kind, "options": {}}
        try:
            params, _ = _fit_parameters(spec)
        except ImportError as error:
            entry["unavailable"] = f"cannot be loaded on this server: {error}"
        else:
            entry["options"] = {k: v for k, v in params.items() if _json_scalar(v)}
        out.append(entry)
    return out


def _json_scalar(value):
    return value is None or isinstance(value, (bool, int, float, str))


def _fit_parameters(spec):
    """(option name -> default or None, accepts any **kwargs) of a method's fit."""
    import importlib

    fit = importlib.import_module(spec.module).fit
    params, var_kw = {}, False
    for p in inspect.signature(fit).parameters.values():
        if p.kind is inspect.Parameter.VAR_KEYWORD:
            var_kw = True
        elif p.name not in _FIT_ARGUMENTS and p.kind is not inspect.Parameter.VAR_POSITIONAL:
            params[p.name] = None if p.default is inspect.Parameter.empty else p.default
    return params, var_kw


class Jobs:
    """The job service of one deployment (see the module docstring).

    Parameters
    ----------
    settings : Settings
    """

    def __init__(self, settings):
        if not isinstance(settings, Settings):
            raise ValueError(f"settings must be a Settings, got {type(settings).__name__}")
        self.settings = settings
        self.data_dir = Path(settings.data_dir)
        self.jobs_dir = self.data_dir / "jobs"
        self.jobs_dir.mkdir(parents=True, exist_ok=True)
        self.store = open_store(data_dir=self.data_dir, redis_url=settings.redis_url, prefix=settings.queue_name)
        self.huey = make_huey(data_dir=self.data_dir, redis_url=settings.redis_url, name=settings.queue_name)
        self.tasks = register_tasks(self.huey, self)
        self.worker_id = f"{socket.gethostname()}:{os.getpid()}"
        self._checks = threading.BoundedSemaphore(settings.check_concurrency)
        self._consumer = None
        self._janitor = None
        self._stop = threading.Event()

    @property
    def backend(self):
        """``"redis"`` or ``"sqlite"``."""
        return "redis" if self.settings.redis_url else "sqlite"

    # ------------------------------------------------------------------ front door

    def submit(self, *, flash, noflash=None, method=None, options=None, colorspace="srgb", focal_35mm=None):
        """Check a capture and queue its reconstruction.

        Parameters
        ----------
        flash : bytes
            The flash photo file (JPEG, PNG or HEIC).
        noflash : bytes, optional
            The no-flash photo file; ignored (with a warning) by flash-only methods.
        method : str, optional
            A key of :data:`server.reconstruct.METHODS`; default :func:`default_method`.
        options : dict, optional
            Keyword options of the method's ``fit`` (JSON values).
        colorspace : {"srgb", "linear"}
            Encoding of the files.
        focal_35mm : float, optional
            35 mm-equivalent focal length overriding EXIF.

        Returns
        -------
        dict
            The new job record (state ``queued``).

        Raises
        ------
        SubmitError
            Unknown method, missing photo, unknown options.
        server.capture.CaptureError
            A photo that cannot be used (``.field`` names which, where known).
        """
        from server.reconstruct import METHODS

        method = default_method() if method is None else method
        if method not in METHODS:
            choices = ", ".join(METHODS) or "none is installed on this server"
            raise SubmitError("unknown_method", f"Unknown method {method!r}; choose one of: {choices}.",
                              field="method")
        spec = METHODS[method]
        options = self._check_options(spec, method, options)
        if focal_35mm is not None and not (isinstance(focal_35mm, (int, float)) and 4 <= focal_35mm <= 1000):
            raise SubmitError("bad_options", f"focal_35mm must be a focal length between 4 and 1000 mm, "
                                             f"got {focal_35mm!r}.", field="focal_35mm")
        if colorspace not in ("srgb", "linear"):
            raise SubmitError("bad_options", f"colorspace must be 'srgb' or 'linear', got {colorspace!r}.",
                              field="colorspace")
        if not flash:
            raise SubmitError("missing_photo", "The flash photo is missing: take a photo with the flash on "
                                               "and upload it as 'flash'.", field="flash")
        warnings = []
        if spec.needs_noflash and not noflash:
            raise SubmitError("missing_photo", f"Method {method!r} needs the no-flash photo too: without moving, "
                                               "take a second photo with the flash off and upload it as 'noflash'.",
                              field="noflash")
        if noflash and not spec.needs_noflash:
            warnings.append({"code": "noflash_ignored", "severity": "warning",
                             "message": f"Method {method!r} uses the flash photo only; the no-flash photo was "
                                        "not used."})
            noflash = None
        files = {"flash": flash, "noflash": noflash} if noflash else {"flash": flash}
        with self._checks:
            photos = {role: self._decode(data, role, colorspace) for role, data in files.items()}
            issues = validate_capture(photos["flash"], photos.get("noflash"), strict=True)
        warnings += [issue.as_dict() for issue in issues]
        job_id = secrets.token_urlsafe(18)
        folder = self.jobs_dir / job_id
        folder.mkdir()
        inputs = {"colorspace": colorspace, "focal_35mm": focal_35mm}
        for role, data in files.items():
            photo = photos[role]
            name = f"{role}.{_EXTENSIONS.get(photo.format, 'img')}"
            (folder / name).write_bytes(data)
            inputs[role] = {"file": name, "format": photo.format, "size": list(photo.size), "bytes": len(data)}
        record = new_record(job_id, method=method, options=options, inputs=inputs, warnings=warnings)
        self.store.create(record)
        self.tasks.run_job(job_id, 1)
        return record

    def submit_session(self, archive, *, options=None):
        """Check a zipped rig session and queue its solve (method ``fourier``).

        Parameters
        ----------
        archive : bytes
            A zip of a session folder (``svbrdf rig upload``, or any zip of
            one; :func:`server.fourier.session.unpack_session`).
        options : dict, optional
            Options of :func:`server.reconstruct.reconstruct_session` (JSON values).

        Returns
        -------
        dict
            The new job record (state ``queued``).

        Raises
        ------
        SubmitError
            No archive, unknown options.
        server.fourier.RigDataError
            An unsafe archive or an unusable session (``.code`` says which);
            nothing is left in the data directory.
        """
        from server.fourier.session import unpack_session
        from server.reconstruct import SESSION_METHOD, check_session, session_options

        if not archive:
            raise SubmitError("missing_session", "The session archive is missing: upload a zip of the session "
                                                 "folder as 'session'.", field="session")
        options = self._check_option_names(options, session_options(), SESSION_METHOD)
        limit = options.get("max_saturated")
        if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, float))
                                  or not 0 <= limit <= 1):
            raise SubmitError("bad_options", f"max_saturated must be a fraction between 0 and 1, got {limit!r}.",
                              field="options")
        job_id = secrets.token_urlsafe(18)
        folder = self.jobs_dir / job_id
        try:
            with self._checks:
                unpacked = unpack_session(archive, folder / "session", max_bytes=self.settings.max_session_bytes)
                meas, _, warnings = check_session(folder / "session", max_saturated=options.get("max_saturated"),
                                                  max_texels=self.settings.max_session_texels,
                                                  max_pixels=self.settings.max_pixels)
            inputs = {"session": {"bytes": len(archive), **unpacked, "texels": list(meas.shape),
                                  "frequencies": len(meas.frequencies)}}
            record = new_record(job_id, method=SESSION_METHOD, options=options, inputs=inputs, warnings=warnings)
            self.store.create(record)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        self.tasks.run_job(job_id, 1)
        return record

    def _check_options(self, spec, method, options):
        try:
            params, var_kw = _fit_parameters(spec)
        except ImportError as error:
            raise SubmitError("unknown_method", f"Method {method!r} cannot be loaded on this server ({error}).",
                              field="method") from None
        return self._check_option_names(options, params, method, any_name=var_kw)

    @staticmethod
    def _check_option_names(options, accepted, method, *, any_name=False):
        if options is None:
            return {}
        if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
            raise SubmitError("bad_options", "options must be a JSON object of option names and values.",
                              field="options")
        unknown = sorted(set(options) - set(accepted))
        if unknown and not any_name:
            raise SubmitError("bad_options", f"Unknown option(s) {', '.join(unknown)} for method {method!r}; "
                                             f"it accepts: {', '.join(accepted) or 'none'}.", field="options")
        return dict(options)

    def _decode(self, data, role, colorspace):
        try:
            return load_photo(data, colorspace=colorspace, max_pixels=self.settings.max_pixels,
                              name=PHOTO_ROLES[role])
        except CaptureError as error:
            error.field = role
            raise

    def get(self, job_id):
        """The record of a job, or None (also for malformed ids)."""
        if not isinstance(job_id, str) or not ID_PATTERN.fullmatch(job_id):
            return None
        return self.store.get(job_id)

    def delete(self, job_id):
        """Delete a job, its photos and its results; a running job stops at its next report.

        Returns
        -------
        bool
            False if there was no such job.
        """
        if self.get(job_id) is None:
            return False
        self.store.delete(job_id)
        shutil.rmtree(self.jobs_dir / job_id, ignore_errors=True)
        return True

    def result_file(self, record, name):
        """Path of a result file of a finished job, or None.

        Only names the job's result lists are served, so a request can reach
        nothing else in the data directory.
        """
        if record["state"] != "succeeded" or name not in record["files"]:
            return None
        path = self.jobs_dir / record["id"] / "result" / name
        return path if path.is_file() else None

    def texture(self, record, name, *, max_side=1024):
        """An 8-bit PNG of a result map, long side at most ``max_side``, for viewers on phones.

        Made from ``<name>.png`` on first request and kept beside the result
        (``textures/``); same encoding as the map file (sRGB colour maps,
        linear otherwise). None if the job has no such map.
        """
        if name not in TEXTURE_MAPS:
            return None
        source = self.result_file(record, f"{name}.png")
        if source is None:
            return None
        folder = self.jobs_dir / record["id"] / "textures"
        target = folder / f"{name}-{max_side}.png"
        if target.is_file():
            return target
        import cv2

        image = cv2.imread(str(source), cv2.IMREAD_UNCHANGED)
        if image is None:
            return None
        scale = max_side / max(image.shape[:2])
        if scale < 1:
            size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        if image.dtype != np.uint8:
            image = np.round(image.astype(np.float32) * (255.0 / np.iinfo(image.dtype).max)).astype(np.uint8)
        folder.mkdir(exist_ok=True)
        partial = folder / f".{name}-{max_side}.{threading.get_ident()}.png"
        cv2.imwrite(str(partial), image)
        os.replace(partial, target)
        return target

    # ------------------------------------------------------------------ worker side

    def run(self, job_id, attempt):
        """Run one attempt of a job (called by the Huey task).

        Does nothing if the job was deleted, or requeued under a newer attempt.
        Never raises for a failed reconstruction: the reason goes to the record.
        """
        now = time.time()
        claimed = self.store.update(job_id, {"state": "running", "stage": "starting", "started_at": now,
                                             "heartbeat_at": now, "worker": self.worker_id, "detail": None},
                                    attempt=attempt, states=("queued",))
        if claimed is None:
            return
        folder = self.jobs_dir / job_id
        scratch = folder / f"result.attempt{attempt}"
        shutil.rmtree(scratch, ignore_errors=True)
        beat = _Heartbeat(self.store, job_id, attempt, self.settings.heartbeat_s)
        beat.start()
        try:
            outcome = self._reconstruct(claimed, folder, scratch, beat)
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
            if self.store.update(job_id, outcome, attempt=attempt, states=("running",)) is not None:
                shutil.rmtree(scratch, ignore_errors=True)
                return
        # deleted meanwhile, or handed to another worker
        shutil.rmtree(scratch, ignore_errors=True)
        if self.store.get(job_id) is None:
            shutil.rmtree(folder, ignore_errors=True)

    def _reconstruct(self, record, folder, scratch, beat):
        from server.reconstruct import reconstruct, reconstruct_session

        inputs = record["inputs"]
        job_id, attempt = record["id"], record["attempt"]
        last = {"stage": None, "at": 0.0}

        def progress(stage, fraction, **details):
            if beat.lost.is_set():
                raise JobCancelled
            now = time.monotonic()
            if stage == last["stage"] and now - last["at"] < _PROGRESS_EVERY_S and fraction < 1:
                return
            last.update(stage=stage, at=now)
            detail = {k: v for k, v in details.items() if _json_scalar(v)} or None
            iteration = details.get("iteration")
            fields = {"stage": str(stage), "progress": round(min(max(float(fraction), 0.0), 1.0), 4),
                      "iteration": iteration if isinstance(iteration, int) else None, "detail": detail}
            if self.store.update(job_id, fields, attempt=attempt, states=("running",)) is None:
                beat.lost.set()
                raise JobCancelled

        try:
            if "session" in inputs:
                result, written = reconstruct_session(folder / "session", scratch, options=record["options"],
                                                      max_texels=self.settings.max_session_texels,
                                                      max_pixels=self.settings.max_pixels, progress=progress)
            else:
                photos = {role: load_photo(folder / inputs[role]["file"], colorspace=inputs["colorspace"],
                                           max_pixels=self.settings.max_pixels, name=PHOTO_ROLES[role])
                          for role in PHOTO_ROLES if role in inputs}
                result, written = reconstruct(record["method"], photos["flash"], photos.get("noflash"), scratch,
                                              options=record["options"], focal_35mm=inputs["focal_35mm"],
                                              progress=progress)
        except (CaptureError, RigDataError) as error:
            return _failed(error.as_dict())
        except ValueError as error:  # bad options, or a method's own input check
            return _failed({"code": "method_rejected",
                            "message": f"The reconstruction stopped: {error}. If you set options, change them "
                                       f"and submit again; otherwise report job {job_id}."})
        except MemoryError:
            return _failed({"code": "out_of_memory",
                            "message": "The server ran out of memory solving this rig session. Record a smaller "
                                       "texel grid." if "session" in inputs else
                            "The server ran out of memory reconstructing these photos. Upload smaller photos "
                            "(about 12 megapixels or less)."})
        except Exception as error:  # a bug in a method must not take the worker down
            log.exception("job %s failed", job_id)
            return _failed({"code": "internal_error",
                            "message": f"The reconstruction failed unexpectedly ({type(error).__name__}: "
                                       f"{error}). Try again; if it fails again, report job {job_id}."})
        info = result.info
        return {"state": "succeeded", "stage": "done", "progress": 1.0, "files": sorted(written),
                "warnings": info.get("warnings", record["warnings"]), "timings": info.get("timings", {}),
                "detail": None}

    # ------------------------------------------------------------------ janitor

    def reap(self, now=None):
        """Requeue (or fail) jobs whose worker stopped; requeue queued jobs missing from the queue.

        Returns
        -------
        dict
            ``{"requeued": [...ids], "failed": [...ids]}``.
        """
        now = time.time() if now is None else now
        stale = now - self.settings.stale_s
        done = {"requeued": [], "failed": []}
        for rec in self.store.records(states=("running",)):
            if (rec["heartbeat_at"] or rec["updated_at"]) >= stale:
                continue
            if rec["attempt"] >= self.settings.max_attempts:
                error = {"code": "worker_lost",
                         "message": f"The server stopped while reconstructing these photos ({rec['attempt']} "
                                    "times). Submit them again; if this keeps happening, try smaller photos."}
                if self.store.update(rec["id"], {"state": "failed", "error": error, "finished_at": now,
                                                 "stage": "failed"},
                                     attempt=rec["attempt"], states=("running",)) is not None:
                    done["failed"].append(rec["id"])
            elif self._requeue(rec, "the worker stopped; trying again"):
                done["requeued"].append(rec["id"])
        waiting = [r for r in self.store.records(states=("queued",)) if r["updated_at"] < stale]
        if waiting:
            pending = {tuple(task.args) for task in self.huey.pending()}
            for rec in waiting:
                if (rec["id"], rec["attempt"]) not in pending and self._requeue(rec, "queued again"):
                    done["requeued"].append(rec["id"])
        return done

    def _requeue(self, rec, detail):
        attempt = rec["attempt"] + 1
        if self.store.update(rec["id"], {"state": "queued", "stage": "queued", "attempt": attempt, "worker": None,
                                         "progress": 0.0, "iteration": None, "detail": {"note": detail}},
                             attempt=rec["attempt"], states=(rec["state"],)) is None:
            return False
        self.tasks.run_job(rec["id"], attempt)
        return True

    def cleanup(self, now=None):
        """Delete finished or queued jobs created more than ``job_ttl_s`` ago, and orphaned folders.

        Returns
        -------
        list of str
            The deleted job ids.
        """
        now = time.time() if now is None else now
        cutoff = now - self.settings.job_ttl_s
        gone = []
        for rec in self.store.records(created_before=cutoff, states=FINAL_STATES + ("queued",)):
            self.store.delete(rec["id"])
            shutil.rmtree(self.jobs_dir / rec["id"], ignore_errors=True)
            gone.append(rec["id"])
        orphan_age = min(self.settings.job_ttl_s, 600.0)
        for folder in self.jobs_dir.iterdir():
            try:
                old = folder.stat().st_mtime < now - orphan_age
            except FileNotFoundError:
                continue
            if old and ID_PATTERN.fullmatch(folder.name) and self.store.get(folder.name) is None:
                shutil.rmtree(folder, ignore_errors=True)
        return gone

    # ------------------------------------------------------------------ threads

    def start_workers(self, workers=None):
        """Start Huey worker threads in this process (embedded mode or ``svbrdf worker``)."""
        workers = self.settings.workers if workers is None else workers
        if workers and self._consumer is None:
            self._consumer = start_embedded_consumer(self.huey, workers=workers)

    def start_janitor(self):
        """Run :meth:`reap` and :meth:`cleanup` every ``janitor_s`` seconds in a daemon thread."""
        if self._janitor is not None:
            return
        self._janitor = threading.Thread(target=self._janitor_loop, name="svbrdf-janitor", daemon=True)
        self._janitor.start()

    def _janitor_loop(self):
        while not self._stop.wait(self.settings.janitor_s):
            try:
                self.reap()
                self.cleanup()
            except Exception:  # a database hiccup must not end the janitor
                log.exception("janitor pass failed")

    def close(self):
        """Stop the threads this object started and release connections."""
        self._stop.set()
        if self._consumer is not None:
            self._consumer.stop(graceful=False)
            self._consumer = None
        self.store.close()


def default_method():
    """The method used when a request names none: ``twoshot`` if installed, else the first registered."""
    from server.reconstruct import METHODS

    return "twoshot" if "twoshot" in METHODS else next(iter(METHODS), None)


def _failed(error):
    return {"state": "failed", "stage": "failed", "error": error, "detail": None}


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
