"""Isotropic or anisotropic lobe: the fit is anisotropic where the flash highlight is elongated.

An isotropic lobe under the co-located flash, lit over its mirror point, makes
a round highlight on the plane; an anisotropic one stretches it along the
tangent, the rougher direction (glTF KHR_materials_anisotropy, ``alpha_t >=
alpha_b``; docs/conventions.md). On brushed metal the tangent is across the
grooves (:mod:`server.synth.materials._brushed_metal`): the highlight
streaks across the brushing direction.

:func:`choose_anisotropy` decides on a copy of the photo
:data:`MEASURE_SIDE` px wide:

1. :func:`highlight_elongation`: the weighted second moments, in world
   (x, y) about the mirror point, of what the photo holds beyond the
   homogeneous fit's diffuse shading, inside the largest disc about the
   mirror point that the frame holds (so the frame's shape does not count);
   the major axis is the tangent's start;
2. the homogeneous material fitted again with an isotropic lobe and with an
   anisotropic one started along that axis (the residuals of
   :func:`~server.oneshot._homogeneous.homogeneous_fit`, the mirror point
   kept; the anisotropy as the vector of :mod:`server.oneshot._maps`);
3. anisotropic where the anisotropic lobe lowers the cost by at least
   :data:`GAIN_MIN` and its strength is at least :data:`STRENGTH_MIN`.

The :class:`AnisotropyChoice` goes to the manifest; an anisotropic choice
also gives the homogeneous material the fitted strength and tangent, which
start the tile's anisotropy channels.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.capture import CLIP_LEVEL, clipped_mask, luminance
from server.material import SVBRDF, PointLight, render
from server.material.microfacet import roughness_from_logit, roughness_logit
from server.material.registry import BRDF_MODELS
from server.oneshot._data import tone
from server.oneshot._homogeneous import _shading
from server.oneshot._maps import anisotropy_of
from server.oneshot._working import working_photo

ANISOTROPY_CHOICES = ("auto", "on", "off")
"""Values of the ``anisotropic`` option: decided from the photo (:func:`choose_anisotropy`), or given."""
MEASURE_SIDE = 64
"""Long side (px) of the copy of the photo the highlight is measured and the lobes fitted on."""
GAIN_MIN = 0.25
"""The anisotropic lobe must lower the homogeneous fit's cost by at least this fraction ..."""
STRENGTH_MIN = 0.2
"""... with a strength of at least this, for the fit to be anisotropic."""
START_ELONGATIONS = (1.0, 4.0)
"""Elongations ``alpha_t / alpha_b - 1`` the anisotropic lobe's fit starts from, along the measured axis."""


@dataclasses.dataclass(frozen=True)
class AnisotropyChoice:
    """Isotropic or anisotropic lobe, decided from the photo (:func:`choose_anisotropy`).

    Attributes
    ----------
    mode : {"isotropic", "anisotropic"}
    reason : str
        One sentence for the manifest.
    strength : float or None
        Anisotropy strength of the anisotropic homogeneous fit (glTF, in [0, 1]).
    rotation_deg : float or None
        Its tangent, degrees counter-clockwise from +x (image right) toward +y (up the image), in [0, 180).
    elongation : float or None
        The highlight's measured elongation: the square root of the ratio of its second moments (1: round).
    axis_deg : float or None
        The measured major axis, as ``rotation_deg``.
    cost_ratio : float or None
        Cost of the anisotropic homogeneous fit over the isotropic one's (below 1: it explains the photo better).

    The measured fields are None when the mode was given or the model has no anisotropic lobe.
    """

    mode: str
    reason: str
    strength: float | None = None
    rotation_deg: float | None = None
    elongation: float | None = None
    axis_deg: float | None = None
    cost_ratio: float | None = None

    def as_dict(self):
        """JSON-ready description."""
        return dataclasses.asdict(self)


def highlight_elongation(photo, camera, material, offset):
    """The flash highlight's elongation and major axis, from its second moments about the mirror point.

    Parameters
    ----------
    photo : (H, W, 3) ndarray
        Linear flash photo (any size; measured on a copy :data:`MEASURE_SIDE` px wide).
    camera : Camera
        Its camera.
    material : SVBRDF
        The 1 x 1 homogeneous fit at unit light intensity.
    offset : (float, float)
        World (x, y) of the mirror point.

    Returns
    -------
    elongation : float
        ``sqrt(l1 / l2)`` of the moments' eigenvalues (1: round).
    axis : float
        Angle of the major axis, radians in [0, pi), counter-clockwise from +x toward +y (world axes: y up
        the image).
    """
    small, cam, _ = working_photo(photo, camera, MEASURE_SIDE)
    _, diffuse = _shading(material, cam, offset, small.shape[:2])
    excess = np.maximum(luminance(small.astype(np.float64)) - luminance(diffuse), 0.0)
    excess[clipped_mask(small, CLIP_LEVEL, axis=-1)] = 0.0
    points = cam.surface_points()
    dx, dy = points[..., 0] - offset[0], points[..., 1] - offset[1]
    corners = cam.surface_points()[[0, 0, -1, -1], [0, -1, 0, -1]]
    radius = min(abs(offset[0] - corners[:, 0]).min(), abs(offset[1] - corners[:, 1]).min())
    weight = excess * (np.hypot(dx, dy) <= radius)
    total = max(float(weight.sum()), 1e-12)
    cxx, cyy, cxy = (float(np.sum(weight * a * b)) / total for a, b in ((dx, dx), (dy, dy), (dx, dy)))
    spread = np.hypot(cxx - cyy, 2 * cxy)
    major, minor = 0.5 * (cxx + cyy + spread), max(0.5 * (cxx + cyy - spread), 1e-12)
    return float(np.sqrt(major / minor)), float(np.mod(0.5 * np.arctan2(2 * cxy, cxx - cyy), np.pi))


def _fit_lobe(small, cam, material, offset, model, w_start):
    """The homogeneous material refitted with an isotropic lobe (``w_start`` None) or an anisotropic one.

    Returns (cost, log diffuse, log specular, roughness logit, anisotropy vector or None).
    """
    from scipy.optimize import least_squares

    points = cam.surface_points()
    target = tone(small.astype(np.float64))
    clipped = clipped_mask(small, CLIP_LEVEL)
    shape = small.shape[:2]
    specular = material.specular[0, 0].astype(np.float64)
    n_spec = 1 if np.all(specular == specular[0]) else 3
    eye = np.array([offset[0], offset[1], cam.distance])
    light = PointLight(tuple(eye))

    def maps(p):
        spec = np.exp(p[3:3 + n_spec])
        roughness = float(roughness_from_logit(p[3 + n_spec]))
        strength, rotation = anisotropy_of(p[4 + n_spec:6 + n_spec], roughness) if w_start is not None else (None, 0)
        return SVBRDF.constant(shape, diffuse=np.exp(p[:3]), specular=spec if n_spec == 3 else float(spec[0]),
                               roughness=roughness, anisotropy=strength, anisotropy_rotation=rotation, model=model)

    def residual(p):
        r = tone(render(maps(p), points, eye, light, dtype=np.float64)) - target
        return np.where(clipped, np.minimum(r, 0.0), r).ravel()

    p0 = np.concatenate([np.log(np.maximum(material.diffuse[0, 0].astype(np.float64), 1e-3)),
                         np.log(np.maximum(specular[:n_spec], 1e-3)),
                         [roughness_logit(float(material.roughness[0, 0]))],
                         [] if w_start is None else w_start])
    fit = least_squares(residual, p0, loss="soft_l1", f_scale=0.05, diff_step=1e-4, max_nfev=40 + 10 * n_spec,
                        x_scale=np.r_[np.ones(4 + n_spec), [] if w_start is None else [1.0, 1.0]])
    p = fit.x
    return (float(fit.cost), p[:3], p[3:3 + n_spec], float(p[3 + n_spec]),
            None if w_start is None else p[4 + n_spec:6 + n_spec])


def choose_anisotropy(photo, camera, material, offset, *, model, mode="auto"):
    """Isotropic or anisotropic, and the homogeneous material that starts the tile (the module's steps).

    Parameters
    ----------
    photo : (H, W, 3) ndarray
        Linear flash photo.
    camera : Camera
        Its camera.
    material : SVBRDF
        The 1 x 1 homogeneous fit at unit light intensity (isotropic).
    offset : (float, float)
        World (x, y) of the mirror point.
    model : str
        BRDF model name; one without an anisotropic lobe is isotropic whatever ``mode``.
    mode : {"auto", "on", "off"}
        Decide from the photo, or anisotropic ("on": the fitted strength and tangent, however small) or isotropic.

    Returns
    -------
    material : SVBRDF
        ``material`` where isotropic; the anisotropic homogeneous fit (with ``anisotropy`` and
        ``anisotropy_rotation``) where anisotropic.
    choice : AnisotropyChoice
    """
    if mode not in ANISOTROPY_CHOICES:
        raise ValueError(f"anisotropic must be one of {ANISOTROPY_CHOICES} (got {mode!r})")
    if mode == "off":
        return material, AnisotropyChoice("isotropic", "given")
    if not BRDF_MODELS[model].ANISOTROPIC:
        return material, AnisotropyChoice("isotropic", f"the {model} model has no anisotropic lobe")
    elongation, axis = highlight_elongation(photo, camera, material, offset)
    small, cam, _ = working_photo(photo, camera, MEASURE_SIDE)
    iso_cost = _fit_lobe(small, cam, material, offset, model, None)[0]
    fits = [_fit_lobe(small, cam, material, offset, model, e * np.array([np.cos(2 * axis), np.sin(2 * axis)]))
            for e in START_ELONGATIONS]
    cost, log_diffuse, log_specular, logit, w = min(fits, key=lambda f: f[0])
    roughness = float(roughness_from_logit(logit))
    strength, rotation = (float(v) for v in anisotropy_of(w, roughness))
    ratio = cost / max(iso_cost, 1e-300)
    measured = dict(strength=strength, rotation_deg=float(np.degrees(rotation)), elongation=elongation,
                    axis_deg=float(np.degrees(axis)), cost_ratio=float(ratio))
    if mode == "auto" and (ratio > 1.0 - GAIN_MIN or strength < STRENGTH_MIN):
        return material, AnisotropyChoice(
            "isotropic", f"an anisotropic lobe (strength {strength:.2f}) explains the photo "
            f"{100 * (1 - ratio):.0f}% better, under the {100 * GAIN_MIN:.0f}% (and strength {STRENGTH_MIN}) "
            "an anisotropic fit needs", **measured)
    specular = np.exp(log_specular)
    fitted = SVBRDF.constant((1, 1), diffuse=np.exp(log_diffuse),
                             specular=specular if specular.size == 3 else float(specular[0]), roughness=roughness,
                             anisotropy=strength, anisotropy_rotation=rotation, model=model)
    reason = ("given" if mode == "on" else
              f"the highlight is elongated {elongation:.2f}:1 and an anisotropic lobe explains the photo "
              f"{100 * (1 - ratio):.0f}% better (tangent {np.degrees(rotation):.0f} degrees, strength {strength:.2f})")
    return fitted, AnisotropyChoice("anisotropic", reason, **measured)
