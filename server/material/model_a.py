"""Anisotropic "Model A" lobe of Publication II (two-shot capture), after Brady et al.

========================  ===========  ==========  ==============
parameter                 type         default     differentiable
========================  ===========  ==========  ==============
diffuse rho_d             RGB          --          yes
specular F0               RGB          --          yes
roughness r               scalar map   --          yes
anisotropy s              scalar map   None (0)    yes
anisotropy_rotation phi   scalar map   0           yes
normal                    vector map   flat        yes (through normalisation)
kurtosis exponent a       global       2.0         no (``metadata["model_a_exponent"]``)
========================  ===========  ==========  ==============

The lobe is a function of the half vector's slope ``s = (h_x, h_y) / h_z`` in
the tangent plane, shaped by a 2 x 2 SPD matrix
``S = R(phi) diag(1 / alpha_t**2, 1 / alpha_b**2) R(phi)^T`` built from the
same roughness, anisotropy and rotation maps as GGX (alpha_t, alpha_b from
:func:`~server.material.microfacet.roughness_to_alpha`). In the rotated shading
frame (t, b, n) S is diagonal, so ``s^T S s = (h_t / (h_n alpha_t))**2 +
(h_b / (h_n alpha_b))**2``.

Normalisation (our choice, the thesis leaves it open): the slope density
``P(s) = N exp(-(s^T S s)**(a/2))`` integrates to one over the plane, so
``N = a sqrt(det S) / (2 pi Gamma(2 / a)) = a / (2 pi Gamma(2 / a) alpha_t alpha_b)``
and ``D(h) = P(s) / h_z**4`` is a normalised microfacet distribution
(projected area one). As for Blinn-Phong, visibility is implicit
(``G = (n.wi)(n.wo)``), giving

.. math::

    f_r = \\frac{\\rho_d}{\\pi} + F(\\omega_i\\cdot h)\\,\\frac{N}{4 h_z^4}
          \\exp\\!\\left(-(s^T S s)^{a/2}\\right)

With a = 2 the distribution is exactly the anisotropic Beckmann distribution;
a < 2 gives heavier tails (higher kurtosis). For a <= 1 the derivative is
singular at the lobe peak (the value stays finite). F is Schlick's Fresnel.
The implicit visibility darkens grazing views as for Blinn-Phong (specular
albedo about ``cos(theta_o)**2`` for narrow lobes).

References
----------
Brady, Lawrence, Peers, Weimer, "genBRDF: discovering new analytic BRDFs with
genetic programming", SIGGRAPH 2014 ("Model A"). Aittala, Weyrich, Lehtinen,
"Two-shot SVBRDF capture for stationary materials", SIGGRAPH 2015 (Publication II).

Examples
--------
>>> from server.material import SVBRDF, Camera, render_flash
>>> m = SVBRDF.constant((6, 8), anisotropy=0.5, model="model_a")
>>> m.metadata["model_a_exponent"] = 1.5
>>> render_flash(m, Camera.from_fov(8, 6, 60.0)).shape
(6, 8, 3)
"""

from __future__ import annotations

import math

import numpy as np

from .microfacet import LobeGrad

NAME = "model_a"
ANISOTROPIC = True
"""The model reads the anisotropy maps."""

DEFAULT_EXPONENT = 2.0


def parameters(metadata):
    """The kurtosis exponent ``a`` from ``metadata.get("model_a_exponent", 2.0)``.

    Raises
    ------
    ValueError
        If the exponent is not a finite positive number.
    """
    a = metadata.get("model_a_exponent", DEFAULT_EXPONENT)
    try:
        a = float(a)
    except (TypeError, ValueError):
        raise ValueError(f"metadata['model_a_exponent'] must be a number, got {a!r}") from None
    if not (math.isfinite(a) and a > 0):
        raise ValueError(f"metadata['model_a_exponent'] must be finite and > 0, got {a}")
    return {"exponent": a}


def normalisation(exponent, alpha_t, alpha_b):
    """N = a / (2 pi Gamma(2 / a) alpha_t alpha_b): unit integral of the slope density."""
    return exponent / (2.0 * np.pi * math.gamma(2.0 / exponent) * alpha_t * alpha_b)


def lobe(h, wi, wo, alpha_t, alpha_b, *, params, grad=False):
    """The specular shape factor K = N exp(-q**(a/2)) / (4 h_z**4), q = s^T S s.

    Notes
    -----
    With P = (a / 2) q**(a/2 - 1), q_t = (h_t / (h_z alpha_t))**2, q_b likewise:
    dK/dh_t = -2 K P h_t / (h_z alpha_t)**2, dK/dh_b likewise,
    dK/dh_z = K (2 P q - 4) / h_z, dK/dalpha_t = K (2 P q_t - 1) / alpha_t.
    """
    a = params["exponent"]
    x, y, z = h[..., 0], h[..., 1], h[..., 2]
    ut, ub = x / (z * alpha_t), y / (z * alpha_b)
    qt, qb = ut * ut, ub * ub
    q = qt + qb
    z2 = z * z
    k = normalisation(a, alpha_t, alpha_b) * np.exp(-q ** (0.5 * a)) / (4.0 * z2 * z2)
    if not grad:
        return k
    p = 0.5 * a * np.maximum(q, 1e-300) ** (0.5 * a - 1.0)
    kp2 = 2.0 * k * p
    dh = np.stack([-kp2 * ut / (z * alpha_t), -kp2 * ub / (z * alpha_b), (kp2 * q - 4.0 * k) / z], axis=-1)
    return k, LobeGrad(dh, None, None, (kp2 * qt - k) / alpha_t, (kp2 * qb - k) / alpha_b)
