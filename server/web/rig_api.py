"""Rig sessions: ``POST /api/v1/rig-sessions`` turns a zipped monitor-rig session into a job.

The session (a zip of the folder ``svbrdf rig app`` or ``svbrdf rig simulate
--session`` writes, as ``svbrdf rig upload`` sends it) is unpacked and read
before anything is queued (:meth:`server.jobs.Jobs.submit_session`), so an
unsafe archive or an unusable session gets its 4xx at once. The job is an
ordinary one of ``/api/v1/jobs`` (method ``fourier``): the same record,
events, files and ``result.zip``.
"""

from __future__ import annotations

from flask import Blueprint, current_app, request

from .jobs_api import job_view, parse_form
from .quotas import client_key

bp = Blueprint("rig", __name__, url_prefix="/api/v1/rig-sessions")

_FORM_FIELDS = {"session", "options"}


@bp.post("")
def create_rig_session():
    """Accept a rig session: multipart ``session`` (zip file), ``options`` (JSON object of solver options)."""
    options = parse_form(_FORM_FIELDS, "the session as multipart/form-data with a 'session' file (a zip of the "
                                       "session folder)")
    upload = request.files.get("session")
    record = current_app.extensions["svbrdf.jobs"].submit_session(upload.read() if upload else None,
                                                                   options=options, client=client_key())
    view = job_view(record)
    return view, 202, {"Location": view["links"]["self"]}
