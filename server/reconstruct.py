"""Photos or a rig session in, result folder out: the one reconstruction pipeline.

The command line, the job queue and the benchmark all call :func:`reconstruct`,
so checks, the camera model and export happen the same way whichever method
and front the user came through (the method contract: :mod:`server.methods`):

1. check the options against the method's schema
   (:meth:`server.methods.Method.check_options`);
2. read and check the input. Photo methods: decode the photos
   (:func:`server.capture.load_photo`, sRGB linearised unless the caller says
   they are already linear), check them (:func:`server.capture.validate_capture`;
   errors raise a :class:`server.capture.CaptureError` with a message the user
   can act on) and build the camera from EXIF (35 mm-equivalent focal length,
   else 28 mm). Session methods: the method module's ``load_session``
   (missing photos or frequencies, calibration, saturation; errors raise a
   :class:`server.fourier.RigDataError`). Warnings travel with the result;
3. run the method's ``fit``;
4. export (:func:`server.export.export_result`) with the method's extra
   images (e.g. a confidence map) and sub-results (e.g. a master tile):
   maps at 2048 px on the long side, ``material.glb``, ``result.zip``, and
   with the export options EXR maps (``exr``) and ``result_full.zip``
   (``full_resolution``).
"""

from __future__ import annotations

import time
from pathlib import Path

from server.capture import Photo, focal_px, load_photo, validate_capture
from server.export import export_result
from server.material import Camera
from server.methods import METHODS

__all__ = ["reconstruct"]


def reconstruct(method, capture, noflash=None, output=None, *, options=None, colorspace="srgb", focal_35mm=None,
                max_pixels=None, max_texels=None, progress=None):
    """Run one reconstruction method end to end.

    Parameters
    ----------
    method : str
        A key of :data:`server.methods.METHODS`.
    capture : Photo, path, bytes, file object, or a session
        Photo methods: the flash photo. Session methods: the session folder
        (or what the method's ``load_session`` accepts).
    noflash : Photo, path, bytes or file object, optional
        The no-flash guide photo (required by methods with ``needs_noflash``).
    output : str or Path, optional
        Result folder to write; None skips the export.
    options : dict, optional
        The method's options and the export options
        (:attr:`server.methods.Method.user_options`: ``exr``,
        ``full_resolution``).
    colorspace : {"srgb", "linear"}
        Encoding of the photo files.
    focal_35mm : float, optional
        35 mm-equivalent focal length overriding EXIF.
    max_pixels : int, optional
        Largest photo (width x height) read.
    max_texels : int, optional
        Largest texel grid of a session.
    progress : callable, optional
        ``progress(stage, fraction, **details)``; ``fraction`` in [0, 1] of the
        whole run; stages "checks", the method's own, then "export" and "done".

    Returns
    -------
    result : server.methods.FitResult
        With ``info`` extended by ``warnings`` and ``timings``.
    written : dict
        File name -> Path of the result folder (empty without ``output``).

    Raises
    ------
    ValueError
        Unknown method, missing no-flash photo;
        :class:`server.methods.OptionError` for bad options.
    server.capture.CaptureError
        Input photos that cannot be used, with the reason.
    server.fourier.RigDataError
        A session that cannot be used, with the reason.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of: {', '.join(METHODS)}")
    spec = METHODS[method]
    options, export_options = spec.split_options(options)
    if spec.needs_noflash and noflash is None:
        raise ValueError(f"method {method!r} needs a no-flash photo as well as the flash photo")
    if spec.inputs == "session" and noflash is not None:
        raise ValueError(f"method {method!r} reconstructs a rig session; it takes no no-flash photo")
    report = progress or (lambda stage, fraction, **details: None)
    timings = {}
    started = time.perf_counter()
    module = spec.load()

    report("checks", 0.0)
    if spec.inputs == "session":
        session, warnings = module.load_session(capture, max_saturated=options.get("max_saturated"),
                                                max_texels=max_texels, max_pixels=max_pixels)
        arguments, keywords = (session,), {}
        record, photo, camera = session.record(), None, None
    else:
        flash = _as_photo(capture, colorspace, "flash", max_pixels)
        guide = _as_photo(noflash, colorspace, "no-flash", max_pixels) if spec.needs_noflash else None
        warnings = [issue.as_dict() for issue in validate_capture(flash, guide, strict=True)]
        focal = focal_px(flash) if focal_35mm is None else None
        camera = (Camera(flash.width, flash.height, focal.px) if focal is not None
                  else Camera.from_focal_35mm(flash.width, flash.height, focal_35mm))
        arguments, keywords = (flash, guide), {"camera": camera}
        record = {"flash": _photo_record(flash), "noflash": _photo_record(guide) if guide else None,
                  "focal_35mm": focal.focal_35mm if focal is not None else focal_35mm,
                  "focal_from_exif": bool(focal.from_exif) if focal is not None else False}
        photo = flash.linear
    timings["checks_s"] = time.perf_counter() - started

    fit_started = time.perf_counter()
    result = module.fit(*arguments, **keywords, **options,
                        progress=lambda stage, fraction, **d: report(stage, 0.05 + 0.85 * fraction, **d))
    timings["fit_s"] = time.perf_counter() - fit_started

    result.info = dict(result.info, warnings=warnings + list(result.info.get("warnings", [])))
    written = {}
    if output is not None:
        report("export", 0.9)
        export_started = time.perf_counter()
        info = dict(result.info)
        method_timings = info.pop("timings", {})
        extra = {"method": {"name": method, **info}, "capture": record,
                 "timings": dict(method_timings, **{k: round(v, 3) for k, v in timings.items()})}
        formats = ("png16", "exr", "gltf") if export_options["exr"] else ("png16", "gltf")
        written = export_result(result.svbrdf, output, photo=photo, camera=camera, manifest_extra=extra,
                                extra_images=result.extra_images, extra_results=result.extra_results,
                                formats=formats, full_resolution=export_options["full_resolution"])
        timings["export_s"] = time.perf_counter() - export_started
    timings["total_s"] = time.perf_counter() - started
    result.info["timings"] = dict(result.info.get("timings", {}), **{k: round(v, 3) for k, v in timings.items()})
    report("done", 1.0)
    return result, written


def _as_photo(source, colorspace, role, max_pixels):
    if isinstance(source, Photo):
        return source
    if source is None:
        raise ValueError(f"the {role} photo is missing")
    name = str(source) if isinstance(source, (str, Path)) else role
    limit = {} if max_pixels is None else {"max_pixels": max_pixels}
    return load_photo(source, colorspace=colorspace, name=name, **limit)


def _photo_record(photo):
    return {"name": photo.source_name, "size": list(photo.size), "colorspace": photo.colorspace,
            "exif": photo.exif}
