"""Grey or coloured specular: the fit uses a grey specular unless the highlight is coloured like a metal's.

A dielectric's highlight has the light's colour, a metal's the metal's own.
:func:`highlight_colour` measures what the highlight adds to the photo beyond
the homogeneous fit's diffuse shading, and :func:`choose_specular` decides
from it and from a homogeneous fit with an RGB specular
(:func:`server.oneshot._homogeneous.homogeneous_fit`); the manifest records
the :class:`SpecularChoice` and its reason.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.capture import CLIP_LEVEL, clipped_mask, luminance
from server.oneshot._homogeneous import INITIAL_FIT_SIDE, _shading
from server.oneshot._working import working_photo

SPECULAR_CHOICES = ("auto", "grey", "rgb")
"""Values of the ``specular`` option: decided from the photo (:func:`choose_specular`), or given."""
METAL_SATURATION = 0.3
"""A coloured specular is chosen when the highlight's colour, or the RGB homogeneous fit's F0, is this saturated."""
METAL_COST_RATIO = 0.9
"""... and explains the photo this much better (cost over the grey fit's)."""
METAL_RESIDUAL = 0.05
"""A highlight whose colour departs this much from white plus the diffuse colour is a metal's ..."""
METAL_HIGHLIGHT = 0.5
"""... when what it adds is at least this fraction of the diffuse level there (it is measured, not a residue)."""
METAL_DOMINANT = 4.0
"""A coloured highlight (saturation at least :data:`METAL_DOMINANT_SATURATION`) this many times the diffuse
level is a metal's: a dielectric's that strong is white (black leather, aluminium-like lacquers: below 0.02)."""
METAL_DOMINANT_SATURATION = 0.15
"""Least saturation of a highlight :data:`METAL_DOMINANT` times the diffuse level for it to be a metal's."""


@dataclasses.dataclass(frozen=True)
class SpecularChoice:
    """Grey or coloured specular albedo, decided from the photo (:func:`choose_specular`).

    Attributes
    ----------
    mode : {"grey", "rgb"}
    reason : str
        One sentence for the manifest.
    f0_rgb : (float, float, float)
        F0 of the coloured homogeneous fit.
    saturation : float
        ``1 - min / max`` of ``f0_rgb``: 0 for a grey highlight.
    cost_ratio : float
        Cost of the coloured homogeneous fit over the grey one (below 1: it explains the photo better).
    highlight_rgb : (float, float, float)
        Colour the highlight adds (:func:`highlight_colour`), largest channel 1.
    highlight_saturation, highlight_strength : float
        Its ``1 - min/max``, and its luminance over the diffuse level there.

    The measured fields are None when the mode was given, not decided.
    """

    mode: str
    reason: str
    f0_rgb: tuple
    saturation: float | None = None
    cost_ratio: float | None = None
    highlight_rgb: tuple | None = None
    highlight_saturation: float | None = None
    highlight_strength: float | None = None

    def as_dict(self):
        """JSON-ready description."""
        return dataclasses.asdict(self)


def highlight_colour(photo, camera, material, offset):
    """The colour of what the highlight adds to the photo, beyond the homogeneous fit's diffuse shading.

    On a copy :data:`~server.oneshot._homogeneous.INITIAL_FIT_SIDE` px wide, over the unclipped pixels
    where the fitted lobe is at least 5% of its peak: the photo less the
    fit's diffuse rendering, summed. A dielectric adds the light's (white)
    colour, plus some of its diffuse colour where the constant fit is off; a
    metal adds its own colour; a mosaic with a metal foil mostly the foil's,
    whose lobe is many times a dielectric's.

    Returns
    -------
    rgb : (3,) ndarray
        The excess, divided by its largest channel (zeros when there is none).
    strength : float
        The excess's luminance over the diffuse rendering's there.
    """
    small, cam, _ = working_photo(photo, camera, INITIAL_FIT_SIDE)
    lobe, diffuse = _shading(material, cam, offset, small.shape[:2])
    lobe = lobe.sum(-1)
    core = (lobe >= 0.05 * lobe.max()) & ~clipped_mask(small, CLIP_LEVEL, axis=-1)
    if not core.any():
        return np.zeros(3), 0.0
    excess = np.maximum((small[core] - diffuse[core]).sum(axis=0), 0.0)
    rgb = excess / max(float(excess.max()), 1e-12)
    return rgb, float(luminance(excess[None, None])[0, 0] / max(float(luminance(diffuse[core][None]).sum()), 1e-12))


def choose_specular(grey, grey_cost, coloured, coloured_cost, highlight):
    """Grey or RGB specular: RGB where the photo's highlight is coloured, as a metal's is.

    A dielectric's highlight has the light's colour, a metal's the metal's.
    What the highlight adds (:func:`highlight_colour`) is written as
    ``a * white + b * diffuse colour + residual`` (least squares); a
    dielectric's is white plus some of its diffuse colour (``b >= 0``, a
    residual of 1-2%). Everyday coloured metals are warm (gold, copper,
    brass, bronze: red >= green >= blue); a bluish or greenish excess is the
    camera's white balance or the constant diffuse's error, not a metal (on
    real photos of wood, plaster and leather the excess is that, and
    ill-conditioned where the diffuse is near grey). Any of three warm signs
    says metal:

    - the excess is saturated (``1 - min/max`` at least
      :data:`METAL_SATURATION`), strong (at least :data:`METAL_HIGHLIGHT` of
      the diffuse level there), and its residual reaches
      :data:`METAL_RESIDUAL` of its top channel, or ``b < 0`` by as much: a
      colour neither the light nor the diffuse has (a gold foil among grey
      and teal cards);
    - the highlight is :data:`METAL_DOMINANT` times the diffuse level and
      coloured (saturation at least :data:`METAL_DOMINANT_SATURATION`): a
      metal filling the frame, whose "diffuse" is its own lobe's tail;
    - the coloured homogeneous fit (:func:`~server.oneshot._homogeneous.homogeneous_fit` with
      ``specular="rgb"``) has a saturated warm F0 and explains the photo
      clearly better (cost at most :data:`METAL_COST_RATIO` of the grey fit's).

    A grey specular otherwise: a free colour would only pick up the diffuse
    colour's noise.

    Parameters
    ----------
    grey : SVBRDF
        The grey homogeneous fit (1 x 1).
    grey_cost : float
        Its cost.
    coloured : SVBRDF
        The coloured homogeneous fit (1 x 1).
    coloured_cost : float
        Its cost.
    highlight : ((3,) ndarray, float)
        :func:`highlight_colour` of the grey fit.

    Returns
    -------
    SpecularChoice
    """
    f0 = np.asarray(coloured.specular, np.float64).reshape(-1, 3)[0]
    saturation = float(1.0 - f0.min() / max(f0.max(), 1e-12))
    ratio = float(coloured_cost / max(grey_cost, 1e-12))
    excess, strength = highlight
    diffuse = np.asarray(grey.diffuse, np.float64).reshape(-1, 3)[0]
    basis = np.stack([np.ones(3), diffuse / max(float(diffuse.max()), 1e-12)], axis=1)
    coefficients = np.linalg.lstsq(basis, excess, rcond=None)[0]
    b = float(coefficients[1])
    residual = float(np.abs(excess - basis @ coefficients).max())
    excess_saturation = float(1.0 - excess.min()) if excess.max() > 0 else 0.0
    colour = "(" + ", ".join(f"{v:.2f}" for v in excess) + ")"
    def warm(rgb):
        return bool(rgb[0] >= rgb[1] - 0.02 and rgb[1] >= rgb[2] - 0.02)

    signs = []
    departure = max(residual, -b)
    if (departure >= METAL_RESIDUAL and excess_saturation >= METAL_SATURATION and strength >= METAL_HIGHLIGHT
            and warm(excess)):
        signs.append(f"it adds the colour {colour}, which neither the light nor the diffuse colour has "
                     f"(departure {departure:.2f})")
    if strength >= METAL_DOMINANT and excess_saturation >= METAL_DOMINANT_SATURATION and warm(excess):
        signs.append(f"it is {strength:.1f} times the diffuse level and coloured {colour}")
    if saturation >= METAL_SATURATION and ratio <= METAL_COST_RATIO and warm(f0):
        signs.append(f"a coloured specular explains the photo {1 - ratio:.0%} better than a grey one")
    if signs:
        mode, reason = "rgb", "the highlight is coloured like a metal's: " + "; ".join(signs)
    else:
        mode = "grey"
        reason = (f"the highlight has the light's colour, as a dielectric's: it adds {colour} (saturation "
                  f"{excess_saturation:.2f}, {strength:.2f} of the diffuse level), white plus the diffuse colour to "
                  f"within {departure:.2f}; a warm metal's is saturated, strong and departs by {METAL_RESIDUAL} or more")
    return SpecularChoice(mode, reason, tuple(float(v) for v in f0), saturation, ratio,
                          tuple(float(v) for v in excess), excess_saturation, strength)
