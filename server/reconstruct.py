"""Photos or a rig session in, result folder out: the one reconstruction pipeline.

The command line, the job queue and the benchmark all call :func:`reconstruct`,
so checks, the camera model and export happen the same way whichever method
and front the user came through (the method contract: :mod:`server.methods`):

1. check the options against the method's schema
   (:meth:`server.methods.Method.check_options`);
2. read and check the input. Photo methods: the photo counts against the
   method's needs (:meth:`server.methods.PhotoNeeds.check`; a guide the
   method does not use is dropped with a warning), then
   :func:`server.capture.read_capture` decodes the photos (sRGB linearised
   unless the caller says they are already linear), checks them (errors
   raise a :class:`server.capture.CaptureError` with a message the user can
   act on) and builds the camera from EXIF (35 mm-equivalent focal length,
   else 28 mm). Session methods: the method module's ``load_session``
   (missing photos or frequencies, calibration, saturation; errors raise a
   :class:`server.fourier.RigDataError`). Warnings travel with the result;
3. run the method's ``fit`` on the :class:`server.capture.Capture` (or the session);
4. export (:func:`server.export.export_result`) with the method's extra
   images (e.g. a confidence map) and sub-results (e.g. a master tile):
   maps at 2048 px on the long side, ``material.glb``, ``result.zip``, and
   with the export options EXR maps (``exr``) and ``result_full.zip``
   (``full_resolution``).
"""

from __future__ import annotations

import dataclasses
import time

from server.capture import Capture, read_capture
from server.export import export_result
from server.methods import METHODS

__all__ = ["reconstruct"]


def reconstruct(method, inputs, output=None, *, guide=None, geometry=None, options=None, colorspace="srgb",
                focal_35mm=None, max_pixels=None, max_texels=None, progress=None):
    """Run one reconstruction method end to end.

    Parameters
    ----------
    method : str
        A key of :data:`server.methods.METHODS`.
    inputs : Capture, photo, sequence of photos, or a session
        Photo methods: a :class:`server.capture.Capture`, or the flash
        photo(s) in the order taken, each a Photo, path, bytes or file
        object. Session methods: the session folder (or what the method's
        ``load_session`` accepts).
    output : str or Path, optional
        Result folder to write; None skips the export.
    guide : Photo, path, bytes or file object, optional
        The no-flash guide photo (photo methods; not with a Capture, which
        holds its own).
    geometry : dict, optional
        Known geometry of the photos (:attr:`server.capture.Capture.geometry`).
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
        Unknown method; :class:`server.methods.PhotoCountError` for photos the
        method does not take; :class:`server.methods.OptionError` for bad options.
    server.capture.CaptureError
        Input photos that cannot be used, with the reason.
    server.fourier.RigDataError
        A session that cannot be used, with the reason.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of: {', '.join(METHODS)}")
    spec = METHODS[method]
    options, export_options = spec.split_options(options)
    if spec.inputs == "session" and guide is not None:
        raise ValueError(f"method {method!r} reconstructs a rig session; it takes no no-flash photo")
    report = progress or (lambda stage, fraction, **details: None)
    timings = {}
    started = time.perf_counter()
    module = spec.load()

    report("checks", 0.0)
    if spec.inputs == "session":
        capture, warnings = module.load_session(inputs, max_saturated=options.get("max_saturated"),
                                                max_texels=max_texels, max_pixels=max_pixels)
        photo, camera = None, None
    else:
        capture, warnings = _photo_capture(spec, inputs, guide=guide, geometry=geometry, colorspace=colorspace,
                                           focal_35mm=focal_35mm, max_pixels=max_pixels)
        photo, camera = capture.photo.linear, capture.camera
    record = capture.record()
    timings["checks_s"] = time.perf_counter() - started

    fit_started = time.perf_counter()
    result = module.fit(capture, **options,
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


def _photo_capture(spec, inputs, *, guide, geometry, **reading):
    """The checked :class:`Capture` of a photo method's inputs (a guide it does not use dropped), and its warnings."""
    given = inputs if isinstance(inputs, Capture) else None
    if given is not None and (guide is not None or geometry is not None):
        raise ValueError("a Capture holds its own guide photo and geometry; pass neither beside it")
    n_flash = len(given.flash) if given else len(inputs) if isinstance(inputs, (list, tuple)) else 1
    has_guide = (given.guide if given else guide) is not None
    warnings = spec.photos.check(n_flash, has_guide, method=spec.name)
    unused = spec.photos.guide == "unused"
    if given is None:
        capture = read_capture(inputs, None if unused else guide, geometry=geometry, **reading)
    else:
        capture = dataclasses.replace(given, guide=None) if unused and has_guide else given
    return capture, warnings + list(capture.issues)
