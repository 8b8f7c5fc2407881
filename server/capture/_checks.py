r"""Input checks: is this capture good enough to reconstruct from?

The checks report structured :class:`Issue` findings rather than raising, so
a client can show every problem at once; :func:`validate_capture` raises the
matching :class:`CaptureError` for the first error. All thresholds live in
one :class:`CheckLimits`; pass a modified copy
(``dataclasses.replace(DEFAULT_LIMITS, ...)``) to change them.

========================  ===============  ==============================================
code                      severity         measure (``Issue.value``)
========================  ===============  ==============================================
``too_small``             error            short side, pixels
``too_dark``              error            99th percentile of linear luminance
``clipped_highlight``     warning, error   area fraction with a channel >= ``clip_level``
``highlight_off_centre``  warning          distance of the brightest blurred spot from
                                           the centre over the half-diagonal
``blurred``               warning, error   estimated blur, pixels at the analysis
                                           size (:func:`blur_px`)
``flash_not_fired``       warning          none: EXIF Flash contradicts the photo's role
``no_texture``            warning          detail contrast (:func:`texture_contrast`)
``size_mismatch``         error            relative aspect-ratio difference of the pair
``not_aligned``           error            alignment residual over the long side, or
                                           the correlation when that failed
========================  ===============  ==============================================

Measures are taken on the photo scaled down to ``analysis_side`` pixels
(long side), so they describe what a method working at about that size sees.
:func:`check_photo` checks one photo in its role and returns the measures
with the issues: job submission (:func:`validate_capture`) and the web
page's photo check (``POST /api/v1/checks``) both go through it.

The measures behind ``blurred`` and ``no_texture`` are those of
:mod:`._image_measures` (:func:`blur_px`, :func:`texture_contrast`).

A photo with no material in it (a uniform frame: a covered lens, a blank
wall, a camera showing a test colour) warns ``no_texture``: its detail
contrast, the standard deviation of the sRGB analysis luminance minus its
blur by a 64th of the long side (:func:`texture_contrast`), is below
``texture_warning`` (0.006, about 1.5 code steps). On the repository's 16
real photos it is at least 0.012 (a smooth plastic); a grey JPEG frame with
2-step noise gives 0.004, a uniform one 0. A flash photo also says whether
it shows the flash highlight (``highlight_contrast`` of the measures):
without it the photo "looks blank"; with it and a ``blurred`` finding the
blur explains the missing detail and ``no_texture`` is not added. Noise on
a blank frame can read as blur, so a blank photo may have both findings.

Clipping and the flash highlight are found by the helpers every method
uses: a channel at or above ``clip_level`` is clipped (:func:`clipped_mask`),
and the highlight is the peak of a 64-pixel thumbnail of the luminance
blurred by :data:`OFF_CENTRE_SIGMA` of its side (:func:`find_highlight`).

Examples
--------
>>> import numpy as np
>>> black = Photo.from_array(np.zeros((200, 200, 3), np.float32))
>>> [(issue.code, issue.severity) for issue in check_flash_photo(black)]
[('too_dark', 'error')]
>>> validate_capture(black)
Traceback (most recent call last):
    ...
server.capture._errors.TooDark: The flash photo is almost black. Turn the flash on and make sure nothing covers it. Then take it again.
"""

from __future__ import annotations

import dataclasses

import typing

import cv2
import numpy as np

from ._align import Alignment, align_pair
from ._colour import linear_to_srgb, luminance
from ._errors import (
    AlignmentError,
    Blurred,
    ImageTooSmall,
    OverExposed,
    SizeMismatch,
    TooDark,
)
from ._masks import CLIP_LEVEL, clipped_mask, find_highlight, off_centre_distance
from ._image_measures import blur_px, texture_contrast
from ._photo import Photo

__all__ = ["Issue", "CheckLimits", "DEFAULT_LIMITS", "PhotoCheck", "ROLES", "check_photo", "check_flash_photo",
           "check_pair", "validate_capture"]

ROLES = ("flash", "noflash")
"""The roles of a photo in a capture."""

OFF_CENTRE_SIGMA = 0.08
"""Sigma of the blur that finds the highlight for ``highlight_off_centre``, a fraction of the thumbnail's side."""

SEVERITIES = ("warning", "error")
_ERRORS = {
    "too_small": ImageTooSmall,
    "too_dark": TooDark,
    "clipped_highlight": OverExposed,
    "blurred": Blurred,
    "size_mismatch": SizeMismatch,
    "not_aligned": AlignmentError,
}
_ROLE = {"flash": "flash photo", "noflash": "no-flash photo", "pair": "pair of photos"}


@dataclasses.dataclass(frozen=True)
class Issue:
    """One finding of a capture check.

    Attributes
    ----------
    code : str
        Machine-readable kind (table in the module docstring).
    severity : {'warning', 'error'}
        An error stops the capture; a warning is shown to the user.
    message : str
        What is wrong and what to do, for the user.
    value : float or None
        The measured quantity.
    threshold : float or None
        The limit it was compared with.
    photo : {'flash', 'noflash', 'pair'}
        Which photo the finding is about.
    """

    code: str
    severity: str
    message: str
    value: float | None = None
    threshold: float | None = None
    photo: str = "flash"

    def __post_init__(self):
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity must be one of {SEVERITIES}, got {self.severity!r}")
        if self.photo not in _ROLE:
            raise ValueError(f"photo must be one of {tuple(_ROLE)}, got {self.photo!r}")

    def as_dict(self):
        """The issue as a JSON-ready dict."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class CheckLimits:
    """Thresholds of the capture checks.

    Attributes
    ----------
    min_side_flash_only : int
        Smallest short side (pixels) of a flash photo used alone (one-shot
        method): one 128-pixel tile must fit.
    min_side_pair : int
        Smallest short side of the photos of a pair (two-shot method): two
        192-pixel tiles must fit side by side.
    dark_level : float
        Error if the 99th percentile of linear luminance is below this
        (about sRGB 39/255: the brightest parts are still nearly black).
    clip_level : float
        Linear value at or above which a channel counts as saturated
        (:data:`server.capture.CLIP_LEVEL`, 0.98, about sRGB 253/255).
    clip_warning, clip_error : float
        Saturated area fractions for a warning and for an error.
    off_centre_warning : float
        Warn when the brightest blurred spot lies farther from the centre
        than this fraction of the half-diagonal ...
    off_centre_contrast : float
        ... and stands out: log(peak / median) of the blurred image at least
        this.
    blur_warning, blur_error : float
        Estimated blur (:func:`blur_px`, pixels at the analysis size) for a
        warning and for an error.
    texture_warning : float
        Warn ``no_texture`` below this detail contrast (:func:`texture_contrast`).
    max_aspect_difference : float
        Relative aspect-ratio difference above which a pair is mismatched.
    max_residual : float
        Largest alignment residual, as a fraction of the flash photo's long side.
    min_correlation : float
        Smallest structure correlation of an aligned pair (unrelated photos
        give about 0; a real pair 0.3 and more).
    analysis_side : int
        Long side (pixels) the photos are measured at.
    """

    min_side_flash_only: int = 128
    min_side_pair: int = 384
    dark_level: float = 0.02
    clip_level: float = CLIP_LEVEL
    clip_warning: float = 0.02
    clip_error: float = 0.15
    off_centre_warning: float = 0.8
    off_centre_contrast: float = 0.25
    blur_warning: float = 4.5
    blur_error: float = 9.0
    texture_warning: float = 0.006
    max_aspect_difference: float = 0.01
    max_residual: float = 0.004
    min_correlation: float = 0.1
    analysis_side: int = 1024

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"{field.name} must be a non-negative number, got {value!r}")
        if self.clip_warning > self.clip_error or self.blur_warning > self.blur_error:
            raise ValueError("warning thresholds must not exceed error thresholds")


DEFAULT_LIMITS = CheckLimits()
"""The thresholds used when none are given."""


def _photo(photo, name):
    if not isinstance(photo, Photo):
        raise ValueError(f"{name} must be a Photo (see load_photo or Photo.from_array), got {type(photo).__name__}")
    return photo


def _limits(limits):
    if limits is None:
        return DEFAULT_LIMITS
    if not isinstance(limits, CheckLimits):
        raise ValueError(f"limits must be a CheckLimits, got {type(limits).__name__}")
    return limits


def _analysis_luminance(photo, side):
    """Linear luminance scaled to at most ``side`` pixels on the long side."""
    lum = luminance(photo.linear)
    scale = side / max(lum.shape)
    if scale < 1:
        size = (max(1, round(lum.shape[1] * scale)), max(1, round(lum.shape[0] * scale)))
        lum = cv2.resize(lum, size, interpolation=cv2.INTER_AREA)
    return lum


def _too_small(photo, min_side, role):
    short = min(photo.height, photo.width)
    if short >= min_side:
        return []
    return [Issue(
        "too_small", "error",
        f"The {_ROLE[role]} is only {photo.width} x {photo.height} pixels; at least {min_side} pixels "
        "on the short side are needed. Take it at the camera's full resolution.",
        float(short), float(min_side), role,
    )]


def _too_dark(level, limits, role):
    if level >= limits.dark_level:
        return []
    advice = "Turn the flash on and make sure nothing covers it." if role == "flash" else "Add more light."
    return [Issue(
        "too_dark", "error",
        f"The {_ROLE[role]} is almost black. {advice} Then take it again.",
        level, limits.dark_level, role,
    )]


def _clipped(fraction, limits):
    if fraction < limits.clip_warning:
        return []
    severity = "error" if fraction >= limits.clip_error else "warning"
    return [Issue(
        "clipped_highlight", severity,
        f"{fraction:.0%} of the flash photo is overexposed (pure white), so its colour and shine "
        "cannot be measured there. Hold the phone a little farther away, or lower the exposure, "
        "and take it again.",
        fraction, limits.clip_error if severity == "error" else limits.clip_warning, "flash",
    )]


def _highlight(lum):
    """The flash highlight of the analysis luminance: :func:`find_highlight` on a 64-pixel thumbnail, and its shape."""
    thumb_scale = 64 / max(lum.shape)
    thumb = cv2.resize(
        lum, (max(1, round(lum.shape[1] * thumb_scale)), max(1, round(lum.shape[0] * thumb_scale))),
        interpolation=cv2.INTER_AREA,
    )
    return find_highlight(thumb, sigma=OFF_CENTRE_SIGMA), thumb.shape


def _shows_highlight(spot, limits):
    return spot.background > 0 and spot.contrast >= limits.off_centre_contrast


def _off_centre(spot, shape, limits):
    if not _shows_highlight(spot, limits):
        return []  # no distinct bright spot to locate
    distance = off_centre_distance(spot.peak, shape)
    if distance <= limits.off_centre_warning:
        return []
    return [Issue(
        "highlight_off_centre", "warning",
        "The flash highlight is near the edge of the photo, so the camera was probably tilted. "
        "Hold the phone parallel to the surface, looking straight down at it.",
        distance, limits.off_centre_warning, "flash",
    )]


def _no_texture(value, highlight, limits, role):
    if value >= limits.texture_warning:
        return []
    if role == "flash" and not highlight:
        message = ("The flash photo looks blank: no texture and no flash highlight (is the lens covered, or "
                   "is the material out of the frame?). Point the camera at the material, flash on, and take it again.")
    else:
        message = (f"The {_ROLE[role]} shows almost no texture, so the maps would be a flat guess. Fill the frame "
                   "with the material, in focus, and take it again (a plain surface may still work).")
    return [Issue("no_texture", "warning", message, value, limits.texture_warning, role)]


def _blurred(value, limits, role):
    if value is None or value < limits.blur_warning:
        return []
    severity = "error" if value >= limits.blur_error else "warning"
    return [Issue(
        "blurred", severity,
        f"The {_ROLE[role]} is {'very ' if severity == 'error' else ''}blurred (camera shake or out of "
        "focus). Hold the phone steady, tap the screen to focus on the surface, and take it again.",
        value, limits.blur_error if severity == "error" else limits.blur_warning, role,
    )]


def _blur_measure(lum):
    """:func:`blur_px` of the analysis luminance, or None where there is no content to judge sharpness by."""
    encoded = linear_to_srgb(lum)
    if min(encoded.shape) < 16 or float(encoded.std()) < 1e-3:
        return None
    return round(blur_px(encoded), 3)


def _flash_tag(photo, role):
    fired = photo.exif.get("flash_fired")
    if role == "flash" and fired is False:
        message = "The camera recorded that its flash did not fire for the flash photo. Turn the flash on (not auto) and take it again."
    elif role == "noflash" and fired is True:
        message = "The camera recorded that its flash fired for the no-flash photo. Turn the flash off for that shot."
    else:
        return []
    return [Issue("flash_not_fired", "warning", message, None, None, role)]


class PhotoCheck(typing.NamedTuple):
    """What :func:`check_photo` found.

    Attributes
    ----------
    issues : list of Issue
        The findings, errors and warnings.
    measures : dict
        What was measured: ``width``, ``height``, ``short_side`` (pixels),
        ``luminance_p99`` (linear), and unless the photo was too small or
        too dark ``blur_px`` (:func:`blur_px`, None without content to
        judge by), ``texture`` (:func:`texture_contrast`) and for a flash
        photo ``clipped_fraction`` and ``highlight_contrast`` (log peak over
        median of the blurred thumbnail, :func:`find_highlight`).
    """

    issues: list
    measures: dict


def check_photo(photo, role="flash", *, min_side=None, limits=None):
    """Check one photo of a capture in its role: the per-photo part of :func:`validate_capture`.

    Parameters
    ----------
    photo : Photo
    role : {"flash", "noflash"}
        A flash photo is also checked for clipping, an off-centre highlight
        and its EXIF flash tag; a no-flash photo for its flash tag.
    min_side : int, optional
        Smallest acceptable short side (pixels); default
        ``limits.min_side_flash_only`` for a flash photo,
        ``limits.min_side_pair`` for a no-flash photo.
    limits : CheckLimits, optional
        Thresholds; default :data:`DEFAULT_LIMITS`.

    Returns
    -------
    PhotoCheck
        Issues with codes ``too_small``, ``too_dark`` (when either, nothing
        else is measured), ``clipped_highlight``, ``highlight_off_centre``,
        ``blurred``, ``flash_not_fired``, ``no_texture``, and the measures.
    """
    photo, limits = _photo(photo, "photo"), _limits(limits)
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    if min_side is None:
        min_side = limits.min_side_flash_only if role == "flash" else limits.min_side_pair
    measures = {"width": photo.width, "height": photo.height, "short_side": min(photo.width, photo.height)}
    issues = _too_small(photo, min_side, role)
    lum = _analysis_luminance(photo, limits.analysis_side)
    measures["luminance_p99"] = float(np.percentile(lum, 99))
    issues += _too_dark(measures["luminance_p99"], limits, role)
    if issues:
        return PhotoCheck(issues, measures)
    measures["blur_px"] = _blur_measure(lum)
    measures["texture"] = texture_contrast(linear_to_srgb(lum))
    highlight = False
    if role == "flash":
        measures["clipped_fraction"] = float(clipped_mask(photo.linear, limits.clip_level, axis=-1).mean())
        spot, shape = _highlight(lum)
        measures["highlight_contrast"] = round(float(spot.contrast), 4)
        highlight = _shows_highlight(spot, limits)
        issues += _clipped(measures["clipped_fraction"], limits) + _off_centre(spot, shape, limits)
    blurred = _blurred(measures["blur_px"], limits, role)
    # a blurred flash photo showing its highlight has its detail blurred away: the blur says why
    no_texture = [] if blurred and highlight else _no_texture(measures["texture"], highlight, limits, role)
    issues += blurred + _flash_tag(photo, role) + no_texture
    return PhotoCheck(issues, measures)


def check_flash_photo(photo, *, min_side=None, limits=None):
    """Check a flash photo (the issues of :func:`check_photo` in the ``"flash"`` role).

    Parameters
    ----------
    photo : Photo
        The flash photo.
    min_side : int, optional
        Smallest acceptable short side (pixels); default
        ``limits.min_side_flash_only``.
    limits : CheckLimits, optional
        Thresholds; default :data:`DEFAULT_LIMITS`.

    Returns
    -------
    issues : list of Issue
        Codes ``too_small``, ``too_dark``, ``clipped_highlight``,
        ``highlight_off_centre``, ``blurred``, ``flash_not_fired``, ``no_texture``; empty if
        the photo is fine. When it is too small or too dark nothing else is
        measured.
    """
    return check_photo(photo, "flash", min_side=min_side, limits=limits).issues


def check_pair(flash, noflash, *, alignment=None, min_side=None, limits=None, **align_options):
    """Check the no-flash photo of a pair and how the two fit together.

    Parameters
    ----------
    flash, noflash : Photo
        The two photos.
    alignment : Alignment, optional
        A result of :func:`align_pair` for these photos; computed if omitted.
    min_side : int, optional
        Smallest acceptable short side of the no-flash photo; default
        ``limits.min_side_pair``.
    limits : CheckLimits, optional
        Thresholds; default :data:`DEFAULT_LIMITS`.
    **align_options
        Passed to :func:`align_pair` when it is run.

    Returns
    -------
    issues : list of Issue
        Codes ``too_small``, ``too_dark``, ``blurred``, ``flash_not_fired``, ``no_texture``
        (of the no-flash photo), ``size_mismatch`` and ``not_aligned``.
        Alignment is not attempted when an error came first.
    """
    flash, noflash, limits = _photo(flash, "flash"), _photo(noflash, "noflash"), _limits(limits)
    if alignment is not None and not isinstance(alignment, Alignment):
        raise ValueError(f"alignment must be an Alignment, got {type(alignment).__name__}")
    issues = check_photo(noflash, "noflash", min_side=min_side, limits=limits).issues
    aspect_f, aspect_n = flash.width / flash.height, noflash.width / noflash.height
    difference = abs(aspect_f / aspect_n - 1.0)
    if difference > limits.max_aspect_difference:
        issues.append(Issue(
            "size_mismatch", "error",
            f"The two photos have different shapes ({flash.width} x {flash.height} and "
            f"{noflash.width} x {noflash.height}). Take both with the same camera settings, holding "
            "the phone the same way (both upright or both sideways).",
            difference, limits.max_aspect_difference, "pair",
        ))
    if any(issue.severity == "error" for issue in issues):
        return issues
    if alignment is None:
        try:
            alignment = align_pair(flash, noflash, min_correlation=limits.min_correlation, **align_options)
        except AlignmentError as error:
            return issues + [Issue("not_aligned", "error", str(error), None, limits.min_correlation, "pair")]
    residual = alignment.residual_px / max(flash.width, flash.height)
    if alignment.correlation < limits.min_correlation:
        issues.append(Issue(
            "not_aligned", "error",
            "The flash and no-flash photos do not show the same spot. Hold the phone still between "
            "the two shots and take both photos again.",
            alignment.correlation, limits.min_correlation, "pair",
        ))
    elif residual > limits.max_residual:
        issues.append(Issue(
            "not_aligned", "error",
            f"The two photos could only be aligned to within {alignment.residual_px:.1f} pixels. "
            "Hold the phone still between the two shots and take both photos again.",
            residual, limits.max_residual, "pair",
        ))
    return issues


def validate_capture(flash, noflash=None, *, strict=True, alignment=None, min_side=None, limits=None):
    """Run every check on a capture; raise for the first error.

    Parameters
    ----------
    flash : Photo
        The flash photo.
    noflash : Photo, optional
        The no-flash photo of a two-shot capture.
    strict : bool, optional
        If True, raise for the first error-severity issue. If False, never
        raise for issues; return them all, errors included.
    alignment : Alignment, optional
        A precomputed :func:`align_pair` result for the pair (saves aligning
        twice).
    min_side : int, optional
        Smallest short side for both photos; default
        ``limits.min_side_flash_only`` alone, ``limits.min_side_pair`` for a
        pair.
    limits : CheckLimits, optional
        Thresholds; default :data:`DEFAULT_LIMITS`.

    Returns
    -------
    issues : list of Issue
        The warnings (and with ``strict=False`` the errors), flash photo first.

    Raises
    ------
    CaptureError
        With ``strict=True``, the subclass matching the first error
        (:class:`ImageTooSmall`, :class:`TooDark`, :class:`OverExposed`,
        :class:`Blurred`, :class:`SizeMismatch`, :class:`AlignmentError`),
        carrying the issue as ``error.issue``.
    """
    limits = _limits(limits)
    if noflash is None:
        if alignment is not None:
            raise ValueError("alignment needs a noflash photo")
        side = limits.min_side_flash_only if min_side is None else min_side
        issues = check_flash_photo(flash, min_side=side, limits=limits)
    else:
        side = limits.min_side_pair if min_side is None else min_side
        issues = check_flash_photo(flash, min_side=side, limits=limits)
        if not any(issue.severity == "error" for issue in issues) or not strict:
            issues += check_pair(flash, noflash, alignment=alignment, min_side=side, limits=limits)
    if strict:
        for issue in issues:
            if issue.severity == "error":
                raise _ERRORS[issue.code](issue.message, issue=issue)
    return issues
