"""JSON errors for the API: every 4xx/5xx under ``/api/`` is ``{"error": {"code", "message", ...}}``.

=====================================  ======  ================================================
raised                                 status  ``code``
=====================================  ======  ================================================
:class:`server.jobs.SubmitError`       400     ``unknown_method``, ``missing_photo``, ``photo_count``,
                                               ``missing_session``, ``bad_options``
``CaptureError`` bad_geometry          400     a ``capture.json`` that cannot be read or does not
                                               fit the photos (``field``: ``geometry``)
``CaptureError`` unsupported_format    415     the photo is not a JPEG, PNG or HEIC
``CaptureError`` image_too_large       413     too many pixels (decompression bomb guard)
other ``CaptureError``                 422     corrupt, too small, too dark, clipped, blurred,
                                               size mismatch, not aligned
``RigDataError`` not_a_zip             415     the rig session upload is not a zip archive
``RigDataError`` archive_too_large,    413     unpacks past MAX_SESSION_BYTES, too many entries,
image_too_large, too_many_texels               a photo or texel grid over its limit
other ``RigDataError``                 422     unsafe paths, no manifest, missing photos or
                                               frequencies, calibration, saturation, ...
request body over MAX_CONTENT_LENGTH   413     ``upload_too_large``
a per-client limit (:mod:`.quotas`)    429     ``too_many_jobs``, ``upload_quota`` (``Retry-After``)
too little free disk (:mod:`.quotas`)  507     ``insufficient_storage``
:func:`api_error`                      any     as given
other HTTP errors                      any     ``not_found``, ``method_not_allowed``, ...
unexpected exception                   500     ``internal_error`` (logged, no details leaked)
=====================================  ======  ================================================
"""

from __future__ import annotations

from flask import jsonify, request
from werkzeug.exceptions import HTTPException, RequestEntityTooLarge

from server.capture import CaptureError
from server.fourier import RigDataError
from server.jobs import SubmitError

CAPTURE_STATUS = {"unsupported_format": 415, "image_too_large": 413, "bad_geometry": 400}
"""HTTP status of CaptureError codes (others: 422)."""

SESSION_STATUS = {"not_a_zip": 415, "archive_too_large": 413, "image_too_large": 413, "too_many_texels": 413}
"""HTTP status of RigDataError codes of rig-session uploads (others: 422)."""


class ApiError(Exception):
    """An API answer other than success: ``status``, ``code``, ``message`` and optional extra fields."""

    def __init__(self, status, code, message, **extra):
        super().__init__(message)
        self.status, self.code, self.message, self.extra = status, code, message, extra


def api_error(status, code, message, **extra):
    """Raise an :class:`ApiError` (views call this the way flaskr calls ``abort``)."""
    raise ApiError(status, code, message, **extra)


def error_response(status, code, message, **extra):
    """The JSON response of an error."""
    body = {"error": {"code": code, "message": message, "status": status, **extra}}
    response = jsonify(body)
    response.status_code = status
    return response


def _is_api():
    return request.path.startswith("/api/")


def init_app(app):
    """Register the error handlers."""

    @app.errorhandler(ApiError)
    def _api(error):
        return error_response(error.status, error.code, error.message, **error.extra)

    @app.errorhandler(SubmitError)
    def _submit(error):
        return error_response(400, **error.as_dict())

    @app.errorhandler(CaptureError)
    def _capture(error):
        status = CAPTURE_STATUS.get(error.code, 422)
        return error_response(status, error.code, error.message, field=getattr(error, "field", None))

    @app.errorhandler(RigDataError)
    def _session(error):
        message = error.message[:1].upper() + error.message[1:]
        return error_response(SESSION_STATUS.get(error.code, 422), error.code, message, field="session")

    @app.errorhandler(RequestEntityTooLarge)
    def _too_large(error):
        limit = app.config["MAX_CONTENT_LENGTH"] / 2**20
        advice = ("Record a smaller texel grid or crop the photos to the sample, or ask the operator to raise "
                  "SVBRDF_MAX_CONTENT_LENGTH." if request.blueprint == "rig" else
                  "Send photos straight from the camera (JPEG or HEIC), not raw or 16-bit files.")
        return error_response(413, "upload_too_large",
                              f"The upload is larger than the {limit:g} MB this server accepts. {advice}")

    @app.errorhandler(HTTPException)
    def _http(error):
        if not _is_api():
            return error
        code = (error.name or "error").lower().replace(" ", "_")
        response = error_response(error.code, code, error.description or error.name)
        if error.code == 405 and error.valid_methods:
            response.headers["Allow"] = ", ".join(error.valid_methods)
        return response

    @app.errorhandler(Exception)
    def _unexpected(error):
        app.logger.exception("unhandled error on %s %s", request.method, request.path)
        return error_response(500, "internal_error", "The server hit an unexpected error. Try again; if it "
                                                     "keeps failing, report what you did.")
