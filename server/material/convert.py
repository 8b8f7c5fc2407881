"""Conversion of paper-model SVBRDFs (Blinn-Phong, Model A) to GGX maps for export.

Every export uses GGX (docs/conventions.md). A ``blinn_phong`` or ``model_a``
SVBRDF is converted per texel by matching its specular lobe, as the flash
camera sees it, with a GGX lobe:

1. **Closed form.** Both source models read alpha from the roughness map
   (``alpha = roughness**2``). For Blinn-Phong that alpha *is* the Beckmann
   alpha of its exponent e, ``alpha = sqrt(2 / (e + 2))``, and Model A with
   exponent 2 is exactly Beckmann; GGX alpha ~ Beckmann alpha is the start.
2. **Numerical refinement** on a 1-D table of source alphas (log-spaced from
   :data:`~server.material.microfacet.ALPHA_MIN` to 1): for the head-on
   geometry (viewer along the normal, ``wo = n``), the GGX alpha' and a
   specular scale k minimise the solid-angle-weighted squared difference of
   the reflected radiance per unit irradiance over the hemisphere of light
   directions,

   .. math:: E(\\alpha', k) = \\int_{\\Omega} \\big(k\\, K_{ggx}(\\omega_i; \\alpha')
             - K_{src}(\\omega_i; \\alpha)\\big)^2 \\cos^2\\theta_i \\, d\\omega_i

   with k in closed form (linear least squares) and alpha' by three rounds of a
   shrinking log-spaced grid search. Fresnel is the same Schlick factor in both
   models and is left out of the fit (exact for the mirror-like part of the
   lobe, where ``wi.h`` is near 1). The quadrature runs over the half-vector
   angle on a log grid (resolves alpha down to ALPHA_MIN); the lobes are
   isotropic so the azimuth integrates out.
3. **Per texel**, the table is interpolated in log alpha. Anisotropic Model A
   texels map alpha_t and alpha_b through the same table (the axes are treated
   as separable), then back to glTF roughness and anisotropy strength; the
   rotation is kept. The scale becomes ``specular' = clip(k * specular, 0, 1)``.

The report measures the result, not the table: the relative RMS difference
``sqrt(E / int K_src**2 cos**2)`` is evaluated on a full 2-D hemisphere for up
to ``n_check`` distinct texel parameter sets.

Examples
--------
>>> from server.material import SVBRDF
>>> src = SVBRDF.constant((4, 4), roughness=0.4, model="blinn_phong")
>>> ggx, report = to_ggx(src)
>>> ggx.model, report["source_model"], bool(report["rel_rms_error_max"] < 0.2)
('ggx', 'blinn_phong', True)
"""

from __future__ import annotations

import numpy as np

from . import blinn_phong, ggx, model_a
from .microfacet import ALPHA_MIN, roughness_to_alpha

_SOURCES = {"blinn_phong": blinn_phong, "model_a": model_a}

_THETA_H = np.concatenate([[0.0], np.geomspace(1e-6, np.pi / 4 - 1e-6, 1199)])


def to_ggx(svbrdf, *, table_size=48, n_check=32):
    """Convert a ``blinn_phong`` or ``model_a`` SVBRDF to GGX maps.

    Parameters
    ----------
    svbrdf : SVBRDF
        Source maps; ``svbrdf.model`` names the source model. A ``ggx``
        SVBRDF is returned as a copy with zero error.
    table_size : int
        Number of source alphas in the fitted table (>= 8).
    n_check : int
        Number of distinct texel parameter sets on which the report's error is
        measured by 2-D quadrature (>= 1).

    Returns
    -------
    converted : SVBRDF
        model ``"ggx"``; diffuse and normal maps unchanged, roughness (and
        anisotropy) refitted, specular scaled. ``metadata["converted_from"]``
        names the source model.
    report : dict
        ``source_model``, ``rel_rms_error_mean`` / ``rel_rms_error_max`` (over
        the checked texels), ``n_checked``, ``table`` (``alpha_source``,
        ``alpha_ggx``, ``specular_scale``, ``rel_rms_error`` lists),
        ``specular_clipped_fraction`` and ``method``.

    Raises
    ------
    ValueError
        For an unknown source model or bad ``table_size`` / ``n_check``.
    """
    from .svbrdf import SVBRDF

    if not isinstance(svbrdf, SVBRDF):
        raise ValueError(f"svbrdf must be an SVBRDF, got {type(svbrdf).__name__}")
    if not (isinstance(table_size, (int, np.integer)) and table_size >= 8):
        raise ValueError(f"table_size must be an integer >= 8, got {table_size!r}")
    if not (isinstance(n_check, (int, np.integer)) and n_check >= 1):
        raise ValueError(f"n_check must be an integer >= 1, got {n_check!r}")
    if svbrdf.model == "ggx":
        out = svbrdf.copy()
        return out, {"source_model": "ggx", "rel_rms_error_mean": 0.0, "rel_rms_error_max": 0.0,
                     "n_checked": 0, "table": None, "specular_clipped_fraction": 0.0, "method": "identity"}
    if svbrdf.model not in _SOURCES:
        raise ValueError(f"svbrdf.model must be one of {sorted(_SOURCES) + ['ggx']}, got {svbrdf.model!r}")
    src = _SOURCES[svbrdf.model]
    params = src.parameters(svbrdf.metadata)
    anisotropic = src.ANISOTROPIC and svbrdf.is_anisotropic

    table_alpha = np.geomspace(ALPHA_MIN, 1.0, int(table_size))
    fit_alpha, fit_scale, fit_err = fit_table(src, params, table_alpha)

    def lookup(alpha):
        la = np.log(alpha)
        lt = np.log(table_alpha)
        return (np.exp(np.interp(la, lt, np.log(fit_alpha))),
                np.exp(np.interp(la, lt, np.log(fit_scale))))

    alpha = roughness_to_alpha(svbrdf.roughness, svbrdf.anisotropy if anisotropic else None)
    ab, kb = lookup(alpha.b)
    if anisotropic:
        at, kt = lookup(alpha.t)
        scale = np.sqrt(kt * kb)
        strength = np.sqrt(np.clip((at - ab) / np.maximum(1.0 - ab, 1e-12), 0.0, 1.0))
        strength = np.where(ab < 1.0, strength, 0.0)
        extra = {"anisotropy": strength, "anisotropy_rotation": svbrdf.anisotropy_rotation}
    else:
        at, scale = ab, kb
        extra = {"anisotropy": None, "anisotropy_rotation": None}
    raw_specular = svbrdf.specular * scale[..., None]
    specular = np.clip(raw_specular, 0.0, 1.0)
    metadata = dict(svbrdf.metadata, converted_from=svbrdf.model)
    out = svbrdf.replace(specular=specular, roughness=np.sqrt(ab), model="ggx", metadata=metadata,
                         normal=svbrdf.normal.copy(), diffuse=svbrdf.diffuse.copy(), **extra)
    out_alpha = roughness_to_alpha(out.roughness, out.anisotropy)

    errors = _check(src, params, alpha, out_alpha, scale, int(n_check))
    return out, {
        "source_model": svbrdf.model,
        "rel_rms_error_mean": float(np.mean(errors)),
        "rel_rms_error_max": float(np.max(errors)),
        "n_checked": int(errors.size),
        "table": {"alpha_source": table_alpha.tolist(), "alpha_ggx": fit_alpha.tolist(),
                  "specular_scale": fit_scale.tolist(), "rel_rms_error": fit_err.tolist()},
        "specular_clipped_fraction": float(np.mean(raw_specular != specular)),
        "method": "head-on hemisphere least squares of K cos(theta_i) on a log-alpha table, "
                  "anisotropic axes mapped separately",
    }


def fit_table(src, params, alpha_source):
    """Fit GGX alpha and specular scale to a source lobe for each source alpha.

    Parameters
    ----------
    src : module
        A model module (``blinn_phong`` or ``model_a``).
    params : dict
        ``src.parameters(metadata)``.
    alpha_source : (T,) ndarray
        Source alphas (isotropic).

    Returns
    -------
    alpha_ggx, scale, rel_rms_error : (T,) ndarray
    """
    alpha_source = np.asarray(alpha_source, np.float64)
    h, wi, wo, w = _head_on_samples(_THETA_H, np.zeros(1))
    a = alpha_source[:, None]
    target = src.lobe(h, wi, wo, a, a, params=params) * wi[..., 2]               # (T, S)
    norm = np.sum(w * target * target, axis=-1)
    best = alpha_source.copy()
    span = 4.0
    for _ in range(3):
        cand = np.clip(best[:, None] * np.geomspace(1.0 / span, span, 17), ALPHA_MIN, 1.0)  # (T, C)
        model = ggx.lobe(h, wi, wo, cand[..., None], cand[..., None], params={}) * wi[..., 2]  # (T, C, S)
        ab = np.sum(w * model * target[:, None], axis=-1)
        aa = np.sum(w * model * model, axis=-1)
        k = ab / aa
        err = np.maximum(norm[:, None] - k * ab, 0.0)     # residual of the least-squares scale
        pick = np.argmin(err, axis=1)
        rows = np.arange(alpha_source.size)
        best, scale, e = cand[rows, pick], k[rows, pick], err[rows, pick]
        span = span ** (1.0 / 8.0)
    return best, scale, np.sqrt(e / norm)


def _head_on_samples(theta_h, phi):
    """Half vectors on a (theta_h, phi) grid for wo = n; wi mirrors wo about h. Weights are d omega_i."""
    th, ph = np.meshgrid(theta_h, phi, indexing="ij")
    st = np.sin(th)
    h = np.stack([st * np.cos(ph), st * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    wo = np.broadcast_to(np.array([0.0, 0.0, 1.0]), h.shape)
    wi = 2.0 * h[:, 2:3] * h - wo
    # d omega_i = sin(theta_i) d theta_i d phi with theta_i = 2 theta_h; trapezoid in theta_h
    dth = np.concatenate([[0.5 * (theta_h[1] - theta_h[0])], 0.5 * (theta_h[2:] - theta_h[:-2]),
                          [0.5 * (theta_h[-1] - theta_h[-2])]])
    dphi = 2.0 * np.pi / phi.size
    w = (np.sin(2.0 * th) * 2.0 * dth[:, None] * dphi).reshape(-1)
    return h, wi, wo, w


def _check(src, params, alpha_src, alpha_ggx, scale, n_check):
    """Relative RMS error of the converted lobes on up to n_check distinct texels (2-D quadrature)."""
    keys = np.stack([alpha_src.t.ravel(), alpha_src.b.ravel()], -1)
    _, first = np.unique(np.round(np.log(keys), 3), axis=0, return_index=True)
    pick = np.sort(first)[np.unique(np.linspace(0, first.size - 1, n_check).round().astype(int))]
    h, wi, wo, w = _head_on_samples(_THETA_H[::4], (np.arange(96) + 0.5) * (2 * np.pi / 96))
    flat = lambda a: a.ravel()[pick][:, None]
    target = src.lobe(h, wi, wo, flat(alpha_src.t), flat(alpha_src.b), params=params) * wi[..., 2]
    fitted = (flat(scale) * ggx.lobe(h, wi, wo, flat(alpha_ggx.t), flat(alpha_ggx.b), params={})
              * wi[..., 2])
    return np.sqrt(np.sum(w * (fitted - target) ** 2, axis=-1) / np.sum(w * target ** 2, axis=-1))
