"""Normalised isotropic Blinn-Phong: the model of Publication III (one-shot capture).

========================  ===========  ==========  ==============
parameter (map)           type         default     differentiable
========================  ===========  ==========  ==============
diffuse rho_d             RGB          --          yes
specular F0 (rho_s)       RGB          --          yes
roughness r               scalar       --          yes (exponent via alpha = r**2)
anisotropy, rotation      --           ignored     zero derivative
normal                    vector       flat        yes (through normalisation)
========================  ===========  ==========  ==============

The exponent comes from the same roughness map as GGX, through the Beckmann
correspondence (Walter et al. 2007, eq. 30): ``alpha = max(r**2, ALPHA_MIN)``,
``e = 2 / alpha**2 - 2``. The lobe is the normalised Blinn-Phong microfacet
distribution ``D = (e + 2) / (2 pi) (n.h)**e`` (unit projected area) with the
implicit visibility ``G = (n.wi)(n.wo)``, i.e. the microfacet BRDF
``D G F / (4 n.wi n.wo) = F D / 4``:

.. math::

    f_r = \\frac{\\rho_d}{\\pi} + F(\\omega_i\\cdot h)\\,\\frac{e + 2}{8\\pi}\\,(n\\cdot h)^e
        = \\frac{\\rho_d}{\\pi} + F\\,\\frac{(n\\cdot h)^e}{4\\pi\\alpha^2}

F is Schlick's Fresnel with F0 = the specular map, so the head-on specular
albedo matches the GGX reading of that map (the thesis, 2.3.2: "we include
the Fresnel effects via the Schlick approximation"). Compared with the thesis'
eq. 2.8, ``rho_s (n.h)**e``, this fixes the normalisation so that the specular
map means the same amount of reflected energy at every roughness.

Consequence of the implicit visibility: for a narrow lobe the specular albedo
is about ``cos(theta_o)**2`` (0.25 at 60 degrees), and under a flash
(wi = wo at angle theta) the highlight is ``cos(theta)**2 / G2`` times that of
the full microfacet BRDF with the same D; the fit in
:func:`server.material.to_ggx` absorbs this for the head-on geometry.

References
----------
Blinn, "Models of light reflection for computer synthesized pictures", SIGGRAPH 1977.
Walter et al., "Microfacet models for refraction through rough surfaces", EGSR 2007.
Aittala, Aila, Lehtinen, "Reflectance modeling by neural texture synthesis", SIGGRAPH 2016
(Publication III).

Examples
--------
>>> from server.material import SVBRDF, Camera, render_flash
>>> cam = Camera.from_fov(8, 6, 60.0)
>>> render_flash(SVBRDF.constant((6, 8), model="blinn_phong"), cam).shape
(6, 8, 3)
"""

from __future__ import annotations

import numpy as np

from .microfacet import LobeGrad

NAME = "blinn_phong"
ANISOTROPIC = False
"""The model ignores the anisotropy maps (their derivatives are zero)."""


def parameters(metadata):
    """Global model parameters from ``SVBRDF.metadata`` (none)."""
    return {}


def exponent(alpha):
    """Blinn-Phong exponent ``e = 2 / alpha**2 - 2`` of a Beckmann/GGX alpha."""
    alpha = np.asarray(alpha, np.float64)
    return 2.0 / (alpha * alpha) - 2.0


def lobe(h, wi, wo, alpha_t, alpha_b, *, params, grad=False):
    """The specular shape factor K = (n.h)**e / (4 pi alpha**2), alpha = alpha_b.

    Notes
    -----
    dK/dh_z = K e / h_z; dK/dalpha = K (-2 / alpha + ln(h_z) de/dalpha) with
    de/dalpha = -4 / alpha**3. K does not depend on wi, wo (other than via h) or alpha_t.
    """
    alpha = alpha_b
    z = h[..., 2]
    e = exponent(alpha)
    k = z ** e / (4.0 * np.pi * alpha * alpha)
    if not grad:
        return k
    dh = np.zeros(k.shape + (3,))
    dh[..., 2] = k * e / z
    dalpha = k * (-2.0 / alpha - 4.0 * np.log(z) / (alpha * alpha * alpha))
    return k, LobeGrad(dh, None, None, None, dalpha)
