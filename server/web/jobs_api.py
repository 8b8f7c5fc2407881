"""The jobs resource: ``/api/v1/jobs``.

=======  ==========================  ===============================================
method   path                        what
=======  ==========================  ===============================================
POST     /jobs                       multipart capture -> 202, ``Location``
GET      /jobs/{id}                  state, stage, progress, warnings, links
DELETE   /jobs/{id}                  204; stops a running job, removes its files
GET      /jobs/{id}/events           server-sent events: the job at each change
GET      /jobs/{id}/files            the result files (once succeeded), with their roles and labels
GET      /jobs/{id}/files/{name}     one result file (maps, glTF, previews)
GET      /jobs/{id}/textures/{map}   a map as a small 8-bit PNG (viewer; also extra images: ``confidence``)
GET      /jobs/{id}/thumbnails/{map} a map as a thumbnail (long side ``THUMBNAIL_MAX_SIDE``)
GET      /jobs/{id}/result.zip       the maps at the default size (2048 px long side) as a download
=======  ==========================  ===============================================

Views stay thin: parse the request, call :class:`server.jobs.Jobs`, shape the
answer (:func:`job_view`). What each result file is, and so every file
name, link and URL of a job, comes from :data:`server.export.RESULT_FILES`.
Rig sessions are created by ``POST /rig-sessions``
(:mod:`.rig_api`) and are jobs of this resource like any other.
"""

from __future__ import annotations

import datetime
import json
import time

from flask import Blueprint, Response, current_app, request, send_file, stream_with_context, url_for

from server.export import describe, file_name
from server.jobs import FINAL_STATES, TEXTURE_MAPS, eta_s, stage_label
from server.methods import METHODS

from .errors import api_error
from .quotas import client_key

bp = Blueprint("jobs", __name__, url_prefix="/api/v1/jobs")

PUBLIC_FIELDS = ("id", "state", "method", "options", "stage", "progress", "iteration", "detail", "warnings",
                 "timings", "error", "attempt")
"""Record fields a client sees as they are (times are rendered as ISO 8601)."""

_TIME_FIELDS = ("created_at", "updated_at", "started_at", "finished_at")
_FORM_FIELDS = {"flash", "noflash", "geometry", "method", "options", "colorspace", "focal_35mm"}


def _jobs():
    return current_app.extensions["svbrdf.jobs"]


def _iso(ts):
    if ts is None:
        return None
    return datetime.datetime.fromtimestamp(ts, datetime.timezone.utc).isoformat(timespec="milliseconds") \
        .replace("+00:00", "Z")


def _token_query():
    """``access_token`` to append to links when the client authenticated with it (EventSource, <img>)."""
    token = request.args.get("access_token")
    return {"access_token": token} if token else {}


CONFIDENCE = "confidence"
"""The extra image a viewer overlays on the maps (white = trusted): ``links.confidence``."""

_LINKED_ROLES = ("preview", "manifest")
"""Roles of the result files that get a link of their own (``links.<key>``), beside the downloads."""


def file_entries(record):
    """The result files of a succeeded job as the API lists them (``files`` of the job and of ``/files``).

    Each entry is :meth:`server.jobs.Jobs.result_files`'s (``name``, ``bytes``,
    ``key``, ``role``, ``label``, ``type``, ``map``, ``extra``, from
    :data:`server.export.RESULT_FILES`) with its ``url``; a map's PNG and an
    extra image's PNG at the top of the result also have ``texture`` and
    ``thumbnail``, the URLs of its small 8-bit copies.
    """
    q = _token_query()
    job_id = record["id"]
    entries = _jobs().result_files(record)
    for entry in entries:
        entry["url"] = url_for("jobs.get_file", job_id=job_id, name=entry["name"], **q)
        small = _texture_name(entry)
        if small is not None:
            entry["texture"] = url_for("jobs.get_texture", job_id=job_id, name=small, **q)
            entry["thumbnail"] = url_for("jobs.get_thumbnail", job_id=job_id, name=small, **q)
    return entries


def _texture_name(entry):
    """The ``/textures/{name}`` name of a file entry, or None for a file without a viewer texture."""
    if entry["type"] != "image/png":
        return None
    if entry["role"] == "map" and entry["map"] in TEXTURE_MAPS:
        return entry["map"]
    if entry["role"] == "extra_image":
        return entry["extra"]
    return None


def job_view(record):
    """The JSON form of a job record.

    ``PUBLIC_FIELDS``, times, inputs without file names, ``stage_label``
    (the stage in plain words) and ``eta_s`` (seconds left, or None); once
    succeeded also ``files`` (:func:`file_entries`: every result file with
    its role, label, media type and URLs), ``downloads`` (name, label,
    bytes, url, key, role; the first is the one-tap ``material.glb``),
    ``tiled`` (the maps are a tile to repeat) and the result's links, all
    made from :data:`server.export.RESULT_FILES`.
    """
    view = {k: record[k] for k in PUBLIC_FIELDS}
    view["stage_label"] = stage_label(record)
    view["eta_s"] = eta_s(record)
    view.update({k: _iso(record[k]) for k in _TIME_FIELDS})
    view["inputs"] = {role: _without_file_names(spec) for role, spec in record["inputs"].items()}
    q = _token_query()
    job_id = record["id"]
    links = {"self": url_for("jobs.get_job", job_id=job_id),
             "events": url_for("jobs.job_events", job_id=job_id, **q)}
    if record["state"] == "succeeded":
        files = file_entries(record)
        links["files"] = url_for("jobs.list_files", job_id=job_id)
        downloads = _jobs().downloads(record)
        download_keys = {entry["key"] for entry in downloads}
        for entry in files:
            if entry["key"] in download_keys or (entry["role"] in _LINKED_ROLES and entry["extra"] is None):
                links[entry["key"]] = entry["url"]
        links["zip"] = url_for("jobs.result_zip", job_id=job_id, **q)
        pngs = [entry for entry in files if entry["type"] == "image/png" and entry["extra"] is None]
        links["textures"] = {e["map"]: e["texture"] for e in pngs if e["role"] == "map" and "texture" in e}
        links["thumbnails"] = {e["map"]: e["thumbnail"] for e in pngs if e["role"] == "map" and "thumbnail" in e}
        confidence = [e for e in files if e["role"] == "extra_image" and e["extra"] == CONFIDENCE and "texture" in e]
        if confidence:
            links["confidence"] = confidence[0]["texture"]
        for entry in downloads:
            entry["url"] = links[entry["key"]]
        view["files"] = files
        view["downloads"] = downloads
        spec = METHODS.get(record["method"])
        view["tiled"] = spec is not None and spec.kind == "tile"
        links["maps"] = {e["name"].rsplit(".", 1)[0]: e["url"] for e in pngs if e["role"] in ("map", "texture")}
    view["links"] = links
    return view


def _record(job_id):
    record = _jobs().get(job_id)
    if record is None:
        api_error(404, "job_not_found", "There is no job with this id: it was deleted, cleaned up after its "
                                        "time, or the link is wrong.")
    return record


def _without_file_names(spec):
    """An ``inputs`` entry (a photo's dict, a list of them, or a value) without the server-side file names."""
    if isinstance(spec, list):
        return [_without_file_names(item) for item in spec]
    return {k: v for k, v in spec.items() if k != "file"} if isinstance(spec, dict) else spec


def _form_photo(name):
    upload = request.files.get(name)
    if upload is None:
        return None
    return upload.read()


def _form_photos(name):
    """Every file part called ``name``, read, in the order sent."""
    return [upload.read() for upload in request.files.getlist(name)]


def parse_form(accepted, what):
    """Check a multipart upload's field names; return its ``options`` field parsed as JSON (or None).

    Parameters
    ----------
    accepted : set of str
        The form and file fields the endpoint takes.
    what : str
        What to send, for the ``not_multipart`` message ("the photos as ...").
    """
    if request.mimetype != "multipart/form-data":
        api_error(415, "not_multipart", f"Send {what}.")
    unknown = sorted((set(request.form) | set(request.files)) - accepted)
    if unknown:
        api_error(400, "unknown_field", f"Unknown form field(s): {', '.join(unknown)}. Accepted: "
                                        f"{', '.join(sorted(accepted))}.", field=unknown[0])
    options = request.form.get("options")
    if options is None:
        return None
    try:
        return json.loads(options) if options.strip() else None
    except ValueError:
        api_error(400, "bad_options", "options must be a JSON object, e.g. {\"iterations\": 20}.", field="options")


@bp.post("")
def create_job():
    """Accept a capture: multipart ``flash`` (file, repeated for several flash photos, in the order taken),
    ``noflash`` (file), ``geometry`` (the ``capture.json`` of the photos, a file or a field), ``method``,
    ``options`` (JSON)."""
    options = parse_form(_FORM_FIELDS, "the photos as multipart/form-data with a 'flash' file per flash photo "
                                       "(and a 'noflash' file where the method needs the guide)")
    focal = request.form.get("focal_35mm")
    if focal is not None and focal != "":
        try:
            focal = float(focal)
        except ValueError:
            api_error(400, "bad_options", f"focal_35mm must be a number of millimetres, got {focal!r}.",
                      field="focal_35mm")
    else:
        focal = None
    geometry = _form_photo("geometry")
    if geometry is None and request.form.get("geometry"):
        geometry = request.form["geometry"].encode()
    record = _jobs().submit(flash=_form_photos("flash"), noflash=_form_photo("noflash"), geometry=geometry,
                            method=request.form.get("method") or None, options=options,
                            colorspace=request.form.get("colorspace") or "srgb", focal_35mm=focal,
                            client=client_key())
    view = job_view(record)
    return view, 202, {"Location": view["links"]["self"]}


@bp.get("/<job_id>")
def get_job(job_id):
    """The job's state, stage, progress, warnings, timings, error and links."""
    return job_view(_record(job_id))


@bp.delete("/<job_id>")
def delete_job(job_id):
    """Delete the job and its files; a running reconstruction stops."""
    _record(job_id)
    _jobs().delete(job_id)
    return "", 204


@bp.get("/<job_id>/events")
def job_events(job_id):
    """Server-sent events: ``event: job`` with the job's JSON at every change, until it ends.

    The stream starts with the current state, ends after a final state
    (``succeeded``/``failed``) or ``event: gone`` (deleted), sends ``: ping``
    comments to keep proxies from closing it, and closes after ``SSE_MAX_S``
    (an EventSource reconnects by itself).
    """
    _record(job_id)
    jobs = _jobs()
    cfg = current_app.config
    poll, ping, max_s = float(cfg["SSE_POLL_S"]), float(cfg["SSE_PING_S"]), float(cfg["SSE_MAX_S"])
    def stream():
        yield "retry: 2000\n\n"
        started = last_sent = time.monotonic()
        version = None
        while True:
            record = jobs.get(job_id)
            now = time.monotonic()
            if record is None:
                yield f"event: gone\ndata: {json.dumps({'id': job_id})}\n\n"
                return
            if record["version"] != version:
                version = record["version"]
                last_sent = now
                yield f"id: {version}\nevent: job\ndata: {json.dumps(job_view(record))}\n\n"
                if record["state"] in FINAL_STATES:
                    return
            elif now - last_sent >= ping:
                last_sent = now
                yield ": ping\n\n"
            if now - started >= max_s:
                return
            time.sleep(poll)

    return Response(stream_with_context(stream()), mimetype="text/event-stream",
                    headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


def _succeeded(job_id):
    record = _record(job_id)
    if record["state"] != "succeeded":
        message = {"failed": "This job failed, so it has no result files; see its 'error'.",
                   "queued": "This job is waiting for a worker; its files come when it succeeds.",
                   "running": "This job is still running; its files come when it succeeds."}[record["state"]]
        api_error(409, "job_not_finished" if record["state"] != "failed" else "job_failed", message,
                  state=record["state"])
    return record


@bp.get("/<job_id>/files")
def list_files(job_id):
    """The result files of a succeeded job: name, size, media type, URL, role and label (:func:`file_entries`)."""
    return {"id": job_id, "files": file_entries(_succeeded(job_id))}


@bp.get("/<job_id>/files/<path:name>")
def get_file(job_id, name):
    """One result file, by the name the result lists; downloads (``.glb``, zips) as attachments."""
    record = _succeeded(job_id)
    path = _jobs().result_file(record, name)
    if path is None:
        api_error(404, "file_not_found", f"This job's result has no file {name!r}; see its 'files' list.")
    info = describe(name)
    return send_file(path, mimetype=info.media_type if info else "application/octet-stream", max_age=3600,
                     conditional=True, as_attachment=info is not None and info.download)


def _small_map(job_id, name, max_side):
    """A map of a succeeded job as an 8-bit PNG of at most ``max_side`` pixels."""
    record = _succeeded(job_id)
    path = _jobs().texture(record, name, max_side=max_side)
    if path is None:
        names = [entry["map"] or entry["extra"] for entry in file_entries(record) if "texture" in entry]
        api_error(404, "file_not_found", f"This job's result has no {name!r} map; maps: {', '.join(names)}.")
    return send_file(path, mimetype="image/png", max_age=3600, conditional=True)


@bp.get("/<job_id>/textures/<name>")
def get_texture(job_id, name):
    """A map as an 8-bit PNG of at most ``TEXTURE_MAX_SIDE`` pixels (for the viewer)."""
    return _small_map(job_id, name, current_app.config["TEXTURE_MAX_SIDE"])


@bp.get("/<job_id>/thumbnails/<name>")
def get_thumbnail(job_id, name):
    """A map as an 8-bit PNG of at most ``THUMBNAIL_MAX_SIDE`` pixels (the result view's thumbnails)."""
    return _small_map(job_id, name, current_app.config["THUMBNAIL_MAX_SIDE"])


@bp.get("/<job_id>/result.zip")
def result_zip(job_id):
    """Every result file in one zip, as a download."""
    record = _succeeded(job_id)
    path = _jobs().result_file(record, file_name("zip"))
    if path is None:
        api_error(404, "file_not_found", "This job's result has no zip archive.")
    return send_file(path, mimetype="application/zip", as_attachment=True,
                     download_name=f"svbrdf-{record['method']}-{job_id[:8]}.zip", conditional=True)
