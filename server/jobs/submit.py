"""The submitting side of jobs: requests checked against the method contract, inputs stored, the job queued.

Bad input is refused here, before anything is queued, with a :class:`SubmitError`
(unknown method, missing photo, options the method's schema does not allow) or
the :class:`server.capture.CaptureError` / :class:`server.fourier.RigDataError`
of the photos or the session, and leaves nothing in the data directory.
"""

from __future__ import annotations

import json
import secrets
import shutil

from server.capture import DEFAULT_LIMITS, ROLES, CaptureError, check_photo, load_photo, read_capture
from server.fourier.session import unpack_session
from server.methods import METHODS, OptionError, PhotoCountError

from .store import new_record

__all__ = ["SubmitError", "PHOTO_ROLES", "method_catalogue", "default_method", "submit_photos", "submit_session",
           "check_upload", "decode_photo"]

PHOTO_ROLES = {"flash": "Flash photo", "noflash": "No-flash photo"}
"""Upload roles and the names used for them in messages."""

_EXTENSIONS = {"JPEG": "jpg", "PNG": "png", "HEIF": "heic"}

GEOMETRY_FILE = "capture.json"
"""Where a job keeps the known geometry of its photos."""


class SubmitError(ValueError):
    """A job request that cannot be accepted (not a photo problem).

    Attributes
    ----------
    code : str
        ``unknown_method``, ``missing_photo``, ``photo_count`` (more or fewer
        flash photos than the method takes), ``missing_session`` or ``bad_options``.
    message : str
        What to change, in words for the user.
    field : str or None
        The request field at fault.
    option : str or None
        For ``bad_options`` in ``options``: the option at fault.
    """

    def __init__(self, code, message, *, field=None, option=None):
        super().__init__(message)
        self.code, self.message, self.field, self.option = code, message, field, option

    def as_dict(self):
        """``{"code", "message", "field"}``, and ``"option"`` where there is one."""
        out = {"code": self.code, "message": self.message, "field": self.field}
        return dict(out, option=self.option) if self.option else out


def method_catalogue():
    """The registered reconstruction methods as JSON-ready dicts.

    Returns
    -------
    list of dict
        :meth:`server.methods.Method.catalogue_entry`: ``name``,
        ``description``, ``inputs`` ("photos" or "session"), ``kind``,
        ``photos`` (how many flash photos, ``{"min", "max"}``, and whether the
        no-flash guide is ``required``, ``optional`` or ``unused``; None for
        session methods) and ``options`` (a JSON Schema object of the
        method's options); ``unavailable`` with the reason where the method
        cannot load here.
    """
    out = []
    for spec in METHODS.values():
        entry = spec.catalogue_entry()
        try:
            spec.load()
        except ImportError as error:
            entry["unavailable"] = f"cannot be loaded on this server: {error}"
        out.append(entry)
    return out


def default_method():
    """The photo method used when a request names none: ``twoshot``."""
    return "twoshot"


def _method(name, inputs):
    """The :class:`server.methods.Method` called ``name`` that takes ``inputs``, else a SubmitError."""
    usable = [m for m, spec in METHODS.items() if spec.inputs == inputs]
    if name not in usable:
        raise SubmitError("unknown_method", f"Unknown method {name!r} for {inputs}; choose one of: "
                                            f"{', '.join(usable)}.", field="method")
    spec = METHODS[name]
    try:
        spec.load()
    except ImportError as error:
        raise SubmitError("unknown_method", f"Method {name!r} cannot be loaded on this server ({error}).",
                          field="method") from None
    return spec


def _options(spec, options):
    try:
        return spec.check_options(options)
    except OptionError as error:
        raise SubmitError("bad_options", f"{error}.", field="options", option=error.option) from None


def submit_photos(jobs, *, flash, noflash=None, geometry=None, method=None, options=None, colorspace="srgb",
                  focal_35mm=None, client=None):
    """Check a photo capture and queue its reconstruction (:meth:`server.jobs.Jobs.submit`).

    ``flash`` is the list of flash photo files in the order taken (one
    ``bytes`` is a list of one); their count and the guide are checked
    against the method's :class:`server.methods.PhotoNeeds`; ``geometry``
    (``capture.json`` bytes, its entries in the order of ``flash``) is
    checked against them and kept beside the photos.
    """
    spec = _method(default_method() if method is None else method, "photos")
    options = _options(spec, options)
    if focal_35mm is not None and not (isinstance(focal_35mm, (int, float)) and 4 <= focal_35mm <= 1000):
        raise SubmitError("bad_options", f"focal_35mm must be a focal length between 4 and 1000 mm, "
                                         f"got {focal_35mm!r}.", field="focal_35mm")
    if colorspace not in ("srgb", "linear"):
        raise SubmitError("bad_options", f"colorspace must be 'srgb' or 'linear', got {colorspace!r}.",
                          field="colorspace")
    flash = [flash] if isinstance(flash, (bytes, bytearray)) else [data for data in (flash or []) if data]
    if not flash:
        raise SubmitError("missing_photo", "The flash photo is missing: take a photo with the flash on "
                                           "and upload it as 'flash'.", field="flash")
    try:
        warnings = spec.photos.check(len(flash), bool(noflash), method=spec.name)
    except PhotoCountError as error:
        raise SubmitError("missing_photo" if error.field == "noflash" else "photo_count", str(error),
                          field=error.field) from None
    if noflash and spec.photos.guide == "unused":
        noflash = None
    many = len(flash) > 1
    files = [(f"flash{index + 1}" if many else "flash", "flash", data) for index, data in enumerate(flash)]
    if noflash:
        files.append(("noflash", "noflash", noflash))
    with jobs.check_slots:
        photos = [decode_photo(data, role, colorspace, jobs.settings.max_pixels) for _, role, data in files]
        capture = read_capture(photos[:len(flash)], photos[-1] if noflash else None, focal_35mm=focal_35mm,
                               geometry=geometry or None)
    warnings += list(capture.issues)
    job_id = secrets.token_urlsafe(18)
    folder = jobs.jobs_dir / job_id
    folder.mkdir()
    inputs = {"colorspace": colorspace, "focal_35mm": focal_35mm, "flash": []}
    for (stem, role, data), photo in zip(files, photos):
        name = f"{stem}.{_EXTENSIONS.get(photo.format, 'img')}"
        (folder / name).write_bytes(data)
        entry = {"file": name, "format": photo.format, "size": list(photo.size), "bytes": len(data)}
        if role == "flash":
            inputs["flash"].append(entry)
        else:
            inputs["noflash"] = entry
    if capture.geometry is not None:       # kept in the photos' order, under their names in the job's folder
        document = capture.geometry.as_dict()
        for entry, photo in zip(document["photos"], inputs["flash"]):
            entry["file"] = photo["file"]
        (folder / GEOMETRY_FILE).write_text(json.dumps(document, indent=1))
        inputs["geometry"] = {"file": GEOMETRY_FILE, "photos": len(capture.geometry.photos),
                              "rectified": capture.geometry.rectified}
    record = new_record(job_id, method=spec.name, options=options, inputs=inputs, warnings=warnings, client=client)
    jobs.store.create(record)
    jobs.tasks.run_job(job_id, 1)
    return record


def submit_session(jobs, archive, *, method="fourier", options=None, client=None):
    """Check a zipped rig session and queue its solve (:meth:`server.jobs.Jobs.submit_session`)."""
    spec = _method(method, "session")
    if not archive:
        raise SubmitError("missing_session", "The session archive is missing: upload a zip of the session "
                                             "folder as 'session'.", field="session")
    options = _options(spec, options)
    job_id = secrets.token_urlsafe(18)
    folder = jobs.jobs_dir / job_id
    settings = jobs.settings
    try:
        with jobs.check_slots:
            unpacked = unpack_session(archive, folder / "session", max_bytes=settings.max_session_bytes)
            session, warnings = spec.load().load_session(folder / "session", max_saturated=options.get("max_saturated"),
                                                         max_texels=settings.max_session_texels,
                                                         max_pixels=settings.max_pixels)
        meas = session.measurements
        inputs = {"session": {"bytes": len(archive), **unpacked, "texels": list(meas.shape),
                              "frequencies": len(meas.frequencies)}}
        record = new_record(job_id, method=spec.name, options=options, inputs=inputs, warnings=warnings,
                            client=client)
        jobs.store.create(record)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    jobs.tasks.run_job(job_id, 1)
    return record


def check_upload(jobs, data, *, role="flash", method=None, colorspace="srgb"):
    """Check one photo as job submission would, without submitting (``POST /api/v1/checks``).

    The same steps as :func:`submit_photos`: :func:`decode_photo`, then the
    per-photo checks of :func:`server.capture.validate_capture`
    (:func:`server.capture.check_photo`) with the method's smallest side
    (``min_side_pair`` for a method that needs the no-flash photo, else
    ``min_side_flash_only``). The pair's checks (shape, alignment) need
    both photos and are left to the submission.

    Parameters
    ----------
    jobs : server.jobs.Jobs
    data : bytes
        The photo file.
    role : {"flash", "noflash"}
    method : str, optional
        A photo method; default :func:`default_method`.
    colorspace : {"srgb", "linear"}

    Returns
    -------
    dict
        ``ok`` (no errors), ``errors`` and ``warnings`` (lists of ``{"code",
        "message", "value", "threshold"}``; an undecodable file is one error
        with the decoder's code, e.g. ``unsupported_format``,
        ``corrupt_image``, ``image_too_large``) and ``measures``
        (:class:`server.capture.PhotoCheck`).

    Raises
    ------
    SubmitError
        No photo, an unknown role, method or colorspace.
    """
    spec = _method(default_method() if method is None else method, "photos")
    if role not in ROLES:
        raise SubmitError("bad_options", f"role must be one of {', '.join(ROLES)}, got {role!r}.", field="role")
    if colorspace not in ("srgb", "linear"):
        raise SubmitError("bad_options", f"colorspace must be 'srgb' or 'linear', got {colorspace!r}.",
                          field="colorspace")
    if not data:
        raise SubmitError("missing_photo", "The photo is missing: send it as the 'photo' file.", field="photo")
    limits = DEFAULT_LIMITS
    min_side = limits.min_side_pair if spec.photos.guide == "required" else limits.min_side_flash_only
    with jobs.check_slots:
        try:
            photo = decode_photo(data, role, colorspace, jobs.settings.max_pixels)
        except CaptureError as error:
            return {"ok": False, "errors": [{"code": error.code, "message": str(error), "value": None,
                                             "threshold": None}], "warnings": [], "measures": {}}
        issues, measures = check_photo(photo, role, min_side=min_side, limits=limits)
    entry = lambda issue: {"code": issue.code, "message": issue.message, "value": issue.value,
                           "threshold": issue.threshold}
    errors = [entry(i) for i in issues if i.severity == "error"]
    return {"ok": not errors, "errors": errors, "warnings": [entry(i) for i in issues if i.severity == "warning"],
            "measures": measures}


def decode_photo(data, role, colorspace, max_pixels):
    """Decode an uploaded photo; a :class:`CaptureError` names the upload field (``role``)."""
    try:
        return load_photo(data, colorspace=colorspace, max_pixels=max_pixels, name=PHOTO_ROLES[role])
    except CaptureError as error:
        error.field = role
        raise
