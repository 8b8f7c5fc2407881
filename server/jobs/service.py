"""Capture jobs: submit photos or a rig session, run the reconstruction on a worker, keep the result.

:class:`Jobs` is the one front door the web API (and anything else) uses; it
owns the job store, the Huey queue and the data directory::

    <data_dir>/jobs.sqlite3          job records (embedded mode; Redis otherwise)
    <data_dir>/queue.sqlite3         the Huey queue (embedded mode)
    <data_dir>/jobs/<id>/flash.jpg   the uploaded photos, under server-chosen names
    <data_dir>/jobs/<id>/session/    or an uploaded rig session (manifest and photos/)
    <data_dir>/jobs/<id>/result/     the result folder (server.export layout), once done: maps at
                                     2048 px, material.glb, result.zip (and result_full.zip);
                                     what each file is: server.export.RESULT_FILES
    <data_dir>/jobs/<id>/textures/   8-bit viewer copies and thumbnails of the maps, made on request

A job keeps nothing else: the scratch folder of a run becomes ``result/``,
and full-resolution maps exist only inside ``result_full.zip``, so its disk
use stays within 2.5 times its downloads (:meth:`Jobs.disk_bytes`,
:meth:`Jobs.downloads`; measured by ``python -m tools.bench --downloads``).

Life of a job: :meth:`Jobs.submit` (photos) or :meth:`Jobs.submit_session`
(a zip of a rig session folder) checks the request against the method
contract (:mod:`server.methods`) and the input itself, so bad input is
refused at once and leaves no folder (:mod:`server.jobs.submit`); it stores
the input and enqueues ``(job_id, attempt)``. A worker's :meth:`Jobs.run`
claims the job (``queued -> running``), runs
:func:`server.reconstruct.reconstruct` into a scratch folder, reports progress
and a heartbeat, and publishes the folder as ``result/`` when it succeeds
(:mod:`server.jobs.run`). The janitor (:mod:`server.jobs.janitor`, in the
web server and in every worker) puts jobs whose worker stopped beating back
in the queue, up to ``max_attempts`` runs, and deletes jobs older than
``job_ttl_s``. The configuration: :class:`server.jobs.settings.Settings`.
"""

from __future__ import annotations

import os
import re
import socket
import shutil
import threading
from pathlib import Path

from server.export import describe, file_name, in_table_order, map_file_name, map_names
from server.export import downloads as download_files
from server.export.previews import viewer_texture

from . import janitor, run, submit
from .queue import make_huey, start_embedded_consumer
from .settings import Settings
from .store import open_store
from .tasks import register_tasks

__all__ = ["Jobs", "ID_PATTERN", "TEXTURE_MAPS", "DOWNLOADS"]

ID_PATTERN = re.compile(r"[A-Za-z0-9_-]{24}")
"""Job ids: 24 URL-safe characters from :func:`secrets.token_urlsafe` (144 random bits)."""

TEXTURE_MAPS = map_names("png")
"""Maps :meth:`Jobs.texture` serves as viewer textures: those with a PNG in :data:`server.export.RESULT_FILES`.

It serves the result's extra images too (e.g. ``confidence``, white = trusted)."""

DOWNLOADS = tuple((row.name, row.label) for row in download_files())
"""The downloads of a succeeded job, in the order offered (the first is the one-tap download): file, label.

The rows of :data:`server.export.RESULT_FILES` marked ``download``."""


def _texture_source(name):
    """The result file a viewer texture ``name`` is made from (:meth:`Jobs.texture`), or None.

    A map of :data:`TEXTURE_MAPS` comes from its PNG (``diffuse`` ->
    ``diffuse.png``), an extra image from its PNG (``confidence`` ->
    ``confidence.png``); names are resolved through
    :data:`server.export.RESULT_FILES`.
    """
    if name in TEXTURE_MAPS:
        return map_file_name(name, "png")
    if isinstance(name, str) and name.isidentifier():
        extra = file_name("extra_image_png", extra=name)
        info = describe(extra)
        return extra if info is not None and info.role == "extra_image" else None
    return None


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
        self.check_slots = threading.BoundedSemaphore(settings.check_concurrency)
        """Uploads decoded and checked at the same time (``check_concurrency``; bounds memory)."""
        self._consumer = None
        self._janitor = None

    @property
    def backend(self):
        """``"redis"`` or ``"sqlite"``."""
        return "redis" if self.settings.redis_url else "sqlite"

    def submit(self, *, flash, noflash=None, geometry=None, method=None, options=None, colorspace="srgb",
               focal_35mm=None, client=None):
        """Check a photo capture and queue its reconstruction.

        Parameters
        ----------
        flash : bytes or list of bytes
            The flash photo file(s) (JPEG, PNG or HEIC), in the order taken;
            how many the method takes is its :class:`server.methods.PhotoNeeds`.
        noflash : bytes, optional
            The no-flash guide photo file; ignored (with a warning) by methods that do not use it.
        geometry : bytes, optional
            The ``capture.json`` of the flash photos (:func:`server.capture.read_geometry`),
            its entries in the order of ``flash``.
        method : str, optional
            A photo method of :data:`server.methods.METHODS`; default
            :func:`server.jobs.submit.default_method`.
        options : dict, optional
            The method's options (JSON values), checked against its schema.
        colorspace : {"srgb", "linear"}
            Encoding of the files.
        focal_35mm : float, optional
            35 mm-equivalent focal length overriding EXIF.
        client : str, optional
            Who submits it, kept in the record (:meth:`active`).

        Returns
        -------
        dict
            The new job record (state ``queued``).

        Raises
        ------
        server.jobs.SubmitError
            Unknown method, missing photo, more or fewer flash photos than
            the method takes, options the schema does not allow.
        server.capture.CaptureError
            A photo that cannot be used (``.field`` names which, where known).
        """
        return submit.submit_photos(self, flash=flash, noflash=noflash, geometry=geometry, method=method,
                                    options=options, colorspace=colorspace, focal_35mm=focal_35mm, client=client)

    def submit_session(self, archive, *, options=None, client=None):
        """Check a zipped rig session and queue its solve (method ``fourier``).

        Parameters
        ----------
        archive : bytes
            A zip of a session folder (``svbrdf rig upload``, or any zip of
            one; :func:`server.fourier.session.unpack_session`).
        options : dict, optional
            The ``fourier`` method's options (JSON values), checked against its schema.
        client : str, optional
            Who submits it, kept in the record (:meth:`active`).

        Returns
        -------
        dict
            The new job record (state ``queued``).

        Raises
        ------
        server.jobs.SubmitError
            No archive, options the schema does not allow.
        server.fourier.RigDataError
            An unsafe archive or an unusable session (``.code`` says which);
            nothing is left in the data directory.
        """
        return submit.submit_session(self, archive, options=options, client=client)

    def check_photo(self, data, *, role="flash", method=None, colorspace="srgb"):
        """Check one photo as :meth:`submit` would, without submitting (:func:`server.jobs.submit.check_upload`).

        Returns
        -------
        dict
            ``ok``, ``errors``, ``warnings`` and ``measures``.

        Raises
        ------
        server.jobs.SubmitError
            No photo, an unknown role, method or colorspace.
        """
        return submit.check_upload(self, data, role=role, method=method, colorspace=colorspace)

    def get(self, job_id):
        """The record of a job, or None (also for malformed ids)."""
        if not isinstance(job_id, str) or not ID_PATTERN.fullmatch(job_id):
            return None
        return self.store.get(job_id)

    def active(self, client):
        """The queued and running jobs' records that ``client`` submitted (oldest first)."""
        return [record for record in self.store.records(states=("queued", "running"))
                if record.get("client") == client]

    def delete(self, job_id):
        """Delete a job, its inputs and its results; a running job stops at its next report.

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

    def downloads(self, record):
        """The downloads a succeeded job has, in :data:`DOWNLOADS` order.

        Returns
        -------
        list of dict
            ``{"name", "label", "bytes", "key", "role"}`` for each download
            file the result holds (empty unless the job succeeded); ``key``
            and ``role`` are its row's in :data:`server.export.RESULT_FILES`.
        """
        out = []
        for row in download_files():
            path = self.result_file(record, row.name)
            if path is not None:
                out.append({"name": row.name, "label": row.label, "bytes": path.stat().st_size,
                            "key": row.key, "role": row.role})
        return out

    def result_files(self, record):
        """The files of a succeeded job's result, described by :data:`server.export.RESULT_FILES`.

        Returns
        -------
        list of dict
            For each file the result holds, in table order
            (:func:`server.export.in_table_order`: maps, glTF, previews,
            extras, manifest, archives): ``name`` (relative to the result),
            ``bytes``, and from :func:`server.export.describe` ``key``,
            ``role``, ``label``, ``type`` (media type), ``map`` (the SVBRDF
            map of a map file, else None) and ``extra`` (the extra image or
            sub-result it belongs to, else None). A name the table does not
            know (a result of an older version) has role, key, map and extra
            None, its name as label and type ``application/octet-stream``.
            Empty unless the job succeeded.
        """
        out = []
        for name in in_table_order(record["files"]):
            path = self.result_file(record, name)
            if path is None:
                continue
            info = describe(name)
            out.append({"name": name, "bytes": path.stat().st_size,
                        "key": info.key if info else None, "role": info.role if info else None,
                        "label": info.label if info else name,
                        "type": info.media_type if info else "application/octet-stream",
                        "map": info.map if info else None, "extra": info.extra if info else None})
        return out

    def disk_bytes(self, job_id):
        """Bytes a job's folder takes on disk now (inputs, result, viewer textures)."""
        folder = self.jobs_dir / job_id
        return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) if folder.is_dir() else 0

    def texture(self, record, name, *, max_side=1024):
        """An 8-bit PNG of a result map or extra image, long side at most ``max_side``, for viewers on phones.

        ``name`` is a map of :data:`TEXTURE_MAPS` or the name of an extra
        image (``confidence``); the texture is made from that PNG of the
        result on first request (:func:`server.export.previews.viewer_texture`)
        and kept beside the result (``textures/``). None if the job has no
        such map or image.
        """
        source = self.result_file(record, _texture_source(name)) if isinstance(name, str) else None
        if source is None:
            return None
        target = self.jobs_dir / record["id"] / "textures" / f"{name}-{max_side}.png"
        if target.is_file():
            return target
        return viewer_texture(source, target, max_side=max_side)

    def run(self, job_id, attempt):
        """Run one attempt of a job (the Huey task; :func:`server.jobs.run.run_job`)."""
        run.run_job(self, job_id, attempt)

    def reap(self, now=None):
        """Requeue or fail jobs whose worker stopped (:func:`server.jobs.janitor.reap`)."""
        return janitor.reap(self, now)

    def cleanup(self, now=None):
        """Delete expired jobs and orphaned folders (:func:`server.jobs.janitor.cleanup`)."""
        return janitor.cleanup(self, ID_PATTERN, now)

    def start_workers(self, workers=None):
        """Start Huey worker threads in this process (embedded mode or ``svbrdf worker``)."""
        workers = self.settings.workers if workers is None else workers
        if workers and self._consumer is None:
            self._consumer = start_embedded_consumer(self.huey, workers=workers)

    def start_janitor(self):
        """Run :meth:`reap` and :meth:`cleanup` every ``janitor_s`` seconds in a daemon thread."""
        if self._janitor is None:
            self._janitor = janitor.Janitor(self)
            self._janitor.start()

    def close(self):
        """Stop the threads this object started and release connections."""
        if self._janitor is not None:
            self._janitor.stop()
        if self._consumer is not None:
            self._consumer.stop(graceful=False)
            self._consumer = None
        self.store.close()
