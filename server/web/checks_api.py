"""The capture checks: ``/api/v1/checks``.

``GET /checks`` serves the thresholds of the server's :mod:`server.capture`
checks (:data:`server.capture.DEFAULT_LIMITS`, one home), in its units:
linear values (``dark_level``, ``clip_level``), area fractions, the blur in
pixels at the analysis size (``blur_warning``, ``blur_error``;
:func:`server.capture.blur_px`) and pixels. A client working on 8-bit sRGB
pixels converts them: a code ``c`` is saturated when
``srgb_to_linear(c / 255) >= clip_level`` (253 and up for 0.98).

``POST /checks`` runs the server's checks on one photo, through the code
path of job submission (:meth:`server.jobs.Jobs.check_photo`): multipart
``photo`` (file), optional ``role`` ("flash", the default, or "noflash"),
``method`` (its smallest photo side applies) and ``colorspace``. It answers
200 with ``ok``, ``errors``, ``warnings`` and ``measures`` whatever the
photo (undecodable and too-small photos are ``ok: false`` with the server's
code and message), so the phone shows the server's words before uploading.
"""

from __future__ import annotations

import dataclasses

from flask import Blueprint, current_app, request

from server.capture import DEFAULT_LIMITS

from .jobs_api import parse_form

bp = Blueprint("checks", __name__, url_prefix="/api/v1")

_FORM_FIELDS = {"photo", "role", "method", "colorspace"}


@bp.get("/checks")
def checks():
    """The input-check thresholds, as the fields of :class:`server.capture.CheckLimits`."""
    return {"limits": dataclasses.asdict(DEFAULT_LIMITS)}


@bp.post("/checks")
def check_photo():
    """Check one photo as a job submission would: ``{"ok", "errors", "warnings", "measures"}``."""
    parse_form(_FORM_FIELDS, "the photo as multipart/form-data with a 'photo' file (and optionally 'role': "
                             "'flash' or 'noflash')")
    upload = request.files.get("photo")
    return current_app.extensions["svbrdf.jobs"].check_photo(
        upload.read() if upload is not None else None, role=request.form.get("role") or "flash",
        method=request.form.get("method") or None, colorspace=request.form.get("colorspace") or "srgb")
