"""The multi-flash method's one entry point: :func:`fit` registers the photos, fits the maps, reports the coverage."""

from __future__ import annotations

import time

import numpy as np

from server.capture import CaptureError, find_highlight, luminance
from server.methods import METHODS, FitResult

from ._coverage import coverage_counts, coverage_picture, coverage_report
from ._fit import fit_maps
from ._register import observe, place, registration_report

__all__ = ["fit", "DEFAULTS", "MIN_HIGHLIGHT_CONTRAST"]

DEFAULTS = METHODS["multiflash"].defaults()
"""Default options of :func:`fit` (the schema: :data:`server.multiflash.options.OPTIONS`)."""

MIN_HIGHLIGHT_CONTRAST = 0.25
"""Log contrast of a photo's blurred brightest spot over its median below which it shows no flash."""

_STAGES = (("register", 0.25), ("fit", 0.7), ("output", 0.05))


class _Progress:
    """Maps a stage's own fraction to the method's overall fraction."""

    def __init__(self, report):
        self.report = report
        self.starts, total = {}, 0.0
        for name, weight in _STAGES:
            self.starts[name] = (total, weight)
            total += weight

    def stage(self, name):
        """``progress(fraction)`` of one stage."""
        start, weight = self.starts[name]
        return lambda fraction: self.report and self.report(name, min(1.0, start + weight * float(fraction)))


def _highlight_warnings(photos):
    """A warning per photo that shows no flash highlight; the reference without one is refused."""
    warnings = []
    for index, photo in enumerate(photos):
        contrast = find_highlight(luminance(np.asarray(photo.linear)), percentiles=(50, 99.9)).contrast
        if contrast >= MIN_HIGHLIGHT_CONTRAST:
            continue
        message = (f"Flash photo {index + 1} of {len(photos)} shows no light from the flash (its brightest spot "
                   f"stands out by {contrast:.2f}, at least {MIN_HIGHLIGHT_CONTRAST} expected).")
        if index == 0:
            raise CaptureError(message + " The first photo is the reference: force the flash on, hold the phone "
                               "above the sample with the flash spot in view, and take it again.",
                               code="no_highlight")
        warnings.append({"code": "no_highlight", "severity": "warning", "photo": index,
                         "message": message + " It adds little; take it again with the flash on."})
    return warnings


def _fitted_lights(observations, report):
    """Flash positions (N, 3) after the fit: the camera plus the fitted offset, or as given."""
    offset = report.get("flash_offset")
    if observations.lights_known or offset is None:
        return np.asarray(observations.lights, np.float64)
    return observations.eyes + np.einsum("nji,j->ni", observations.rotations, np.asarray(offset, np.float64))


def fit(capture, *, progress=None, **options):
    """Reconstruct per-pixel maps from a few flash photos of a flat sample (see :mod:`server.multiflash`).

    Parameters
    ----------
    capture : server.capture.Capture
        Two or more flash photos (the first is the reference: the maps' frame
        is its view of the sample, made fronto-parallel), an optional no-flash
        guide and optional geometry.
    progress : callable, optional
        ``progress(stage, fraction)``: stages ``"register"``, ``"fit"`` and
        ``"output"``, ``fraction`` of the whole method in [0, 1].
    **options
        Any of :data:`DEFAULTS` (:data:`server.multiflash.options.OPTIONS`).

    Returns
    -------
    FitResult
        ``svbrdf``: GGX maps of the texel grid (up to ``size`` texels on the
        long side); ``extra_images["confidence"]`` (H, W) in [0, 1] and
        ``extra_images["coverage"]`` (the coverage picture,
        :mod:`server.multiflash._coverage`) and ``extra_images["photo_share"]``
        (H, W), the share of the photos that saw each texel; ``info``: ``registration``
        (per photo: viewing angle, distance ratio, reprojection RMS, masked
        share; ``texel_to_photo``), ``fit``, ``coverage``, ``confidence``,
        ``timings``, ``warnings``.

    Raises
    ------
    server.capture.CaptureError
        Fewer than two flash photos, a reference photo without a flash
        highlight, a photo that cannot be placed on the reference
        (:class:`server.capture.NoOverlap`).
    """
    started = time.perf_counter()
    settings = {**DEFAULTS, **METHODS["multiflash"].check_options(options)}
    photos = capture.flash
    if len(photos) < 2:
        raise CaptureError(f"The multi-flash method needs at least 2 flash photos taken from different places, got "
                           f"{len(photos)}.", code="photo_count")
    steps = _Progress(progress)
    warnings = _highlight_warnings(photos)
    focal_35mm = None if capture.focal_from_exif else capture.focal_35mm
    placement = place(capture, size=settings["size"], focal_35mm=focal_35mm, progress=steps.stage("register"))
    observations = observe(capture, placement, clip_level=settings["clip_level"])
    registration = registration_report(observations, placement)
    registered = time.perf_counter()
    anisotropic = {"auto": "auto", "on": True, "off": False}[settings["anisotropic"]]
    fitted = fit_maps(observations, specular=settings["specular"], anisotropic=anisotropic,
                      iterations=settings["iterations"], fit_texels=settings["fit_texels"],
                      fit_flash_offset=settings["flash_position"] == "fit" and not observations.lights_known,
                      priors=settings["priors"], progress=steps.stage("fit"))
    finished_fit = time.perf_counter()
    points = observations.points()
    lights = _fitted_lights(observations, fitted.report)
    picture = coverage_picture(observations.seen, points, observations.eyes, lights)
    coverage = coverage_report(observations.seen, points, observations.eyes, lights)
    counts = coverage_counts(observations.seen)
    confidence = np.where(counts > 0, fitted.confidence, 0.0).astype(np.float32)
    steps.stage("output")(1.0)
    warnings += registration.pop("warnings") + [{"code": "fit", "severity": "warning", "message": text}
                                                for text in fitted.report.get("warnings", [])]
    if coverage["seen_by_at_least"]["2"] < 0.5:
        warnings.append({"code": "little_overlap", "severity": "warning",
                         "message": f"Only {100 * coverage['seen_by_at_least']['2']:.0f} % of the maps was seen by "
                                    f"two photos or more; elsewhere they are a guess from one view. Keep the same "
                                    f"part of the sample in the middle of every shot."})
    info = {
        "method": "multiflash",
        "settings": settings,
        "registration": registration,
        "fit": fitted.report,
        "coverage": coverage,
        "confidence": {"median": float(np.median(confidence)), "mean": float(np.mean(confidence))},
        "timings": {"registration_s": round(registered - started, 3),
                    "photometric_s": round(finished_fit - registered, 3),
                    "method_s": round(time.perf_counter() - started, 3)},
        "warnings": warnings,
    }
    share = (counts / len(photos)).astype(np.float32)
    return FitResult(svbrdf=fitted.svbrdf, extra_images={"confidence": confidence, "coverage": picture,
                                                         "photo_share": share}, info=info)
