"""Photos in, result folder out: the one reconstruction pipeline.

The command line, the job queue and the benchmark all call :func:`reconstruct`,
so decoding, input checks, the camera model and export happen the same way
whichever front the user came through:

1. decode the photos (:func:`server.capture.load_photo`), sRGB linearised
   unless the caller says they are already linear;
2. check them (:func:`server.capture.validate_capture`): errors raise a
   :class:`server.capture.CaptureError` with a message the user can act on,
   warnings travel with the result;
3. build the camera from EXIF (35 mm-equivalent focal length, else 28 mm);
4. run the method's ``fit``;
5. export (:func:`server.export.export_result`) with the method's extra
   images (e.g. a confidence map) and sub-results (e.g. a master tile).

A method is a module with a ``fit`` function::

    fit(flash, noflash, *, camera, progress, **options) -> FitResult

where ``flash`` and ``noflash`` are :class:`server.capture.Photo` (``noflash``
None for flash-only methods) and ``progress(stage, fraction, **details)``
reports the fraction of the method's own work done, in [0, 1].

Monitor-rig sessions (a folder of part photos, :mod:`server.fourier.session`)
take the same road in :func:`reconstruct_session`: read and check the session
(:func:`check_session`: missing photos or frequencies, calibration, saturation),
solve (:func:`server.fourier.solve`), export (:func:`server.fourier.session.export`),
with the same progress stages, warnings and timings. Their method is
:data:`SESSION_METHOD`; it is not in :data:`METHODS`, which lists the
photo methods.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import time
from pathlib import Path

from server.capture import Photo, focal_px, load_photo, validate_capture
from server.material import Camera, SVBRDF


@dataclasses.dataclass
class FitResult:
    """What a method's ``fit`` returns.

    Parameters
    ----------
    svbrdf : SVBRDF
        The result maps.
    extra_images : dict
        Auxiliary per-pixel images by name, e.g. ``{"confidence": (H, W)}``.
    extra_results : dict
        Auxiliary SVBRDFs by name, e.g. ``{"tile": master_tile}``.
    info : dict
        JSON-serialisable method report (settings, per-stage timings,
        iterations, loss curve, warnings); goes into the manifest as ``method``.
    """

    svbrdf: SVBRDF
    extra_images: dict = dataclasses.field(default_factory=dict)
    extra_results: dict = dataclasses.field(default_factory=dict)
    info: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Method:
    """A registered reconstruction method.

    Parameters
    ----------
    module : str
        Importable module with a ``fit`` function (imported on first use).
    needs_noflash : bool
        Whether the method needs the no-flash guide photo.
    kind : {"pixel", "tile"}
        "pixel": maps aligned with the photo; "tile": a stationary tile.
    description : str
        One line for users.
    """

    module: str
    needs_noflash: bool
    kind: str
    description: str


METHODS = {
    "twoshot": Method("server.twoshot", needs_noflash=True, kind="pixel",
                      description="two-shot capture (flash + no-flash guide, stationary material; Publication II)"),
    "oneshot": Method("server.oneshot", needs_noflash=False, kind="tile", description="one-shot capture (one flash photo, neural texture descriptor, tileable tile; Publication III)"),
}
"""Reconstruction methods by name, one line each."""

SESSION_METHOD = "fourier"
"""The method name of rig-session reconstructions (:func:`reconstruct_session`)."""

SESSION_SKIPPED_OPTIONS = ("priors", "progress")
"""Keyword parameters of :func:`server.fourier.solve` that are not session options (no JSON values)."""


def reconstruct(method, flash, noflash=None, output=None, *, options=None, colorspace="srgb",
                focal_35mm=None, progress=None):
    """Run one reconstruction method end to end.

    Parameters
    ----------
    method : str
        A key of :data:`METHODS`.
    flash : Photo, path, bytes or file object
        The flash photo.
    noflash : Photo, path, bytes or file object, optional
        The no-flash guide photo (required by methods with ``needs_noflash``).
    output : str or Path, optional
        Result folder to write; None skips the export.
    options : dict, optional
        Keyword options of the method's ``fit``.
    colorspace : {"srgb", "linear"}
        Encoding of the photo files.
    focal_35mm : float, optional
        35 mm-equivalent focal length overriding EXIF.
    progress : callable, optional
        ``progress(stage, fraction, **details)``; ``fraction`` in [0, 1] of the
        whole run; stages "checks", the method's own, then "export".

    Returns
    -------
    result : FitResult
        With ``info`` extended by ``warnings`` and ``timings``.
    written : dict
        File name -> Path of the result folder (empty without ``output``).

    Raises
    ------
    ValueError
        Unknown method, missing no-flash photo, bad options.
    server.capture.CaptureError
        Input photos that cannot be used, with the reason.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of: {', '.join(METHODS) or 'none installed'}")
    spec = METHODS[method]
    if spec.needs_noflash and noflash is None:
        raise ValueError(f"method {method!r} needs a no-flash photo as well as the flash photo")
    report = progress or (lambda stage, fraction, **details: None)
    timings = {}
    started = time.perf_counter()

    report("checks", 0.0)
    flash = _as_photo(flash, colorspace, "flash")
    noflash = _as_photo(noflash, colorspace, "no-flash") if spec.needs_noflash else None
    warnings = validate_capture(flash, noflash, strict=True)
    focal = focal_px(flash) if focal_35mm is None else None
    camera = (Camera(flash.width, flash.height, focal.px) if focal is not None
              else Camera.from_focal_35mm(flash.width, flash.height, focal_35mm))
    timings["checks_s"] = time.perf_counter() - started

    fit = importlib.import_module(spec.module).fit
    fit_started = time.perf_counter()
    result = fit(flash, noflash, camera=camera,
                 progress=lambda stage, fraction, **d: report(stage, 0.05 + 0.85 * fraction, **d),
                 **(options or {}))
    timings["fit_s"] = time.perf_counter() - fit_started

    method_warnings = list(result.info.get("warnings", []))
    result.info = dict(result.info, warnings=[w.as_dict() for w in warnings] + method_warnings)
    written = {}
    if output is not None:
        report("export", 0.9)
        export_started = time.perf_counter()
        capture = {"flash": _photo_record(flash), "noflash": _photo_record(noflash) if noflash else None,
                   "focal_35mm": focal.focal_35mm if focal is not None else focal_35mm,
                   "focal_from_exif": bool(focal.from_exif) if focal is not None else False}
        written = _export(result, output, flash, camera, method, capture, timings)
        timings["export_s"] = time.perf_counter() - export_started
    timings["total_s"] = time.perf_counter() - started
    result.info["timings"] = dict(result.info.get("timings", {}), **{k: round(v, 3) for k, v in timings.items()})
    report("done", 1.0)
    return result, written


def _as_photo(source, colorspace, role):
    if isinstance(source, Photo):
        return source
    if source is None:
        raise ValueError(f"the {role} photo is missing")
    name = str(source) if isinstance(source, (str, Path)) else role
    return load_photo(source, colorspace=colorspace, name=name)


def _photo_record(photo):
    return {"name": photo.source_name, "size": list(photo.size), "colorspace": photo.colorspace,
            "exif": photo.exif}


def _export(result, output, flash, camera, method, capture, timings):
    from server.export import export_result

    info = dict(result.info)
    method_timings = info.pop("timings", {})
    extra = {"method": {"name": method, **info}, "capture": capture,
             "timings": dict(method_timings, **{k: round(v, 3) for k, v in timings.items()})}
    return export_result(result.svbrdf, output, photo=flash.linear, camera=camera, manifest_extra=extra,
                         extra_images=result.extra_images, extra_results=result.extra_results)


def session_options():
    """The options of rig-session reconstructions: name -> default.

    The keyword parameters of :func:`server.fourier.solve` except
    :data:`SESSION_SKIPPED_OPTIONS`, e.g. ``coarse_size``, ``stages``,
    ``fit_kurtosis``, ``max_saturated``.
    """
    from server.fourier import solve

    return {p.name: p.default for p in inspect.signature(solve).parameters.values()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name not in SESSION_SKIPPED_OPTIONS}


def check_session(folder, *, max_saturated=None, max_texels=None, max_pixels=None):
    """Read a rig session folder and check it the way the solver will.

    Parameters
    ----------
    folder : str or Path
        The session folder.
    max_saturated : float, optional
        Largest tolerated fraction of saturated measurements (default: the
        solver's, :func:`server.fourier.check_saturation`).
    max_texels, max_pixels : int, optional
        Limits of :func:`server.fourier.session.read_session`.

    Returns
    -------
    measurements : server.fourier.Measurements
    rig : server.fourier.Rig
    warnings : list of dict
        ``{"code", "severity", "message"}``: saturated measurements that will be ignored.

    Raises
    ------
    server.fourier.RigDataError
        Whatever makes the session unusable, with its ``code``.
    """
    from server.fourier import check_saturation
    from server.fourier.session import read_session

    meas, rig = read_session(folder, max_texels=max_texels, max_pixels=max_pixels)
    limit = {} if max_saturated is None else {"max_fraction": max_saturated}
    fraction = check_saturation(meas, **limit)
    warnings = []
    if fraction > 0:
        warnings.append({"code": "saturated_measurements", "severity": "warning",
                         "message": f"{100 * fraction:.1f}% of the measurements come from saturated photos and "
                                    "are ignored; a shorter exposure keeps them"})
    return meas, rig, warnings


def reconstruct_session(folder, output=None, *, options=None, max_texels=None, max_pixels=None, progress=None):
    """Solve a rig session folder end to end (the rig's :func:`reconstruct`).

    Parameters
    ----------
    folder : str or Path
        The session folder (``session.json`` and ``photos/``).
    output : str or Path, optional
        Result folder to write; None skips the export.
    options : dict, optional
        Keyword options of :func:`server.fourier.solve` (JSON values; not
        ``priors``).
    max_texels, max_pixels : int, optional
        Limits of :func:`check_session`.
    progress : callable, optional
        ``progress(stage, fraction, **details)`` with stages "checks",
        "solve" (``message``: the solver's level, stage and iteration),
        "export" and "done"; ``fraction`` in [0, 1] of the whole run.

    Returns
    -------
    result : server.fourier.FourierResult
        With ``info`` extended by ``warnings`` and ``timings``.
    written : dict
        File name -> Path of the result folder (empty without ``output``).

    Raises
    ------
    server.fourier.RigDataError
        An unusable session, with the reason.
    ValueError
        Bad options.
    """
    from server.fourier import solve
    from server.fourier.session import export

    options = dict(options or {})
    unknown = sorted(set(options) - set(session_options()))
    if unknown:
        raise ValueError(f"unknown session option(s) {', '.join(unknown)}; accepted: {', '.join(session_options())}")
    report = progress or (lambda stage, fraction, **details: None)
    timings = {}
    started = time.perf_counter()
    report("checks", 0.0)
    meas, rig, warnings = check_session(folder, max_saturated=options.get("max_saturated"),
                                        max_texels=max_texels, max_pixels=max_pixels)
    timings["checks_s"] = time.perf_counter() - started

    solve_started = time.perf_counter()
    result = solve(meas, rig, progress=lambda fraction, text: report("solve", 0.05 + 0.85 * fraction, message=text),
                   **options)
    timings["fit_s"] = time.perf_counter() - solve_started
    result.info = dict(result.info, warnings=warnings + list(result.info.get("warnings", [])))
    written = {}
    if output is not None:
        report("export", 0.9)
        export_started = time.perf_counter()
        session = {"texels": list(meas.shape), "frequencies": len(meas.frequencies),
                   "saturated_fraction": result.info.get("saturated_fraction", 0.0)}
        written = export(result, output, rig=rig,
                         manifest_extra={"capture": {"rig": rig.to_dict(), "session": session},
                                         "timings": {k: round(v, 3) for k, v in timings.items()},
                                         "warnings": result.info["warnings"]})
        timings["export_s"] = time.perf_counter() - export_started
    timings["total_s"] = time.perf_counter() - started
    result.info["timings"] = {k: round(v, 3) for k, v in timings.items()}
    report("done", 1.0)
    return result, written
