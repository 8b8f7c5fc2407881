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

With a ``reference`` file (the first shot of a multi-flash series) the
answer also has ``overlap``: :func:`server.capture.plane_overlap` of the
photo on the reference (``{"overlap", "inliers", "ok", "message"}``; None
when the photo itself cannot be decoded), and where it is not ``ok`` a
``low_overlap`` warning with the same message. Too little overlap never
makes the photo's ``ok`` false: the user may keep the shot. A reference that
cannot be decoded is a 400 ``bad_reference``.
"""

from __future__ import annotations

import dataclasses

from flask import Blueprint, current_app, request

from server.capture import DEFAULT_LIMITS, MIN_OVERLAP, CaptureError, load_photo, plane_overlap

from .errors import api_error
from .jobs_api import parse_form

bp = Blueprint("checks", __name__, url_prefix="/api/v1")

_FORM_FIELDS = {"photo", "role", "method", "colorspace", "reference"}


@bp.get("/checks")
def checks():
    """The input-check thresholds, as the fields of :class:`server.capture.CheckLimits`."""
    return {"limits": dataclasses.asdict(DEFAULT_LIMITS)}


@bp.post("/checks")
def check_photo():
    """Check one photo as a job submission would: ``{"ok", "errors", "warnings", "measures"}`` (and
    ``overlap`` with a ``reference``)."""
    parse_form(_FORM_FIELDS, "the photo as multipart/form-data with a 'photo' file (and optionally 'role': "
                             "'flash' or 'noflash', and a 'reference' file: the first shot of a series)")
    upload = request.files.get("photo")
    data = upload.read() if upload is not None else None
    colorspace = request.form.get("colorspace") or "srgb"
    jobs = current_app.extensions["svbrdf.jobs"]
    verdict = jobs.check_photo(data, role=request.form.get("role") or "flash",
                               method=request.form.get("method") or None, colorspace=colorspace)
    if "reference" not in request.files:
        return verdict
    overlap = _overlap(jobs, request.files["reference"].read(), data, colorspace)
    if overlap is not None and not overlap["ok"]:
        verdict["warnings"].append({"code": "low_overlap", "message": overlap["message"],
                                    "value": overlap["overlap"], "threshold": MIN_OVERLAP})
    return dict(verdict, overlap=overlap)


def _overlap(jobs, reference, data, colorspace):
    """:func:`server.capture.plane_overlap` of the photo ``data`` on ``reference`` (bytes); None when the
    photo cannot be decoded (its verdict says why); a 400 ``bad_reference`` when the reference cannot."""
    limit = jobs.settings.max_pixels
    with jobs.check_slots:
        try:
            reference = load_photo(reference, colorspace=colorspace, max_pixels=limit,
                                   name="The reference photo (the first shot of the series)")
        except CaptureError as error:
            api_error(400, "bad_reference", str(error), field="reference")
        try:
            photo = load_photo(data, colorspace=colorspace, max_pixels=limit, name="photo")
        except CaptureError:
            return None
        return plane_overlap(reference, photo)
