"""GGX (Trowbridge-Reitz) microfacet BRDF: the default model and the model of every export.

========================  ===========  ==========  ==============
parameter (map)           type         default     differentiable
========================  ===========  ==========  ==============
diffuse rho_d             RGB          --          yes
specular F0               RGB          --          yes
roughness r               scalar       --          yes (alpha = r**2 >= ALPHA_MIN)
anisotropy s              scalar       None (0)    yes
anisotropy_rotation phi   scalar, rad  0           yes
normal                    vector       flat        yes (through normalisation)
========================  ===========  ==========  ==============

.. math::

    f_r(\\omega_i, \\omega_o) = \\frac{\\rho_d}{\\pi}
        + \\frac{D(h)\\, G_2(\\omega_i, \\omega_o)\\, F(\\omega_i\\cdot h)}{4\\, |n\\cdot\\omega_i|\\, |n\\cdot\\omega_o|}

with D the anisotropic GGX distribution (alpha_t along the tangent, alpha_b
along the bitangent, :func:`~server.material.microfacet.roughness_to_alpha`),
G2 the height-correlated Smith masking-shadowing
``1 / (1 + Lambda(wi) + Lambda(wo))`` and F Schlick's Fresnel with F0 = the
specular map. This is glTF 2.0's metallic-roughness specular lobe (with
KHR_materials_specular / KHR_materials_anisotropy), without multiple
scattering, so the lobe loses energy at high roughness.

This module provides the specular shape factor ``K = D G2 / (4 n.wi n.wo)``
(``f_r = rho_d / pi + F K``); the renderer adds the diffuse term and Fresnel.

References
----------
Walter, Marschner, Li, Torrance, "Microfacet models for refraction through rough
surfaces", EGSR 2007. Heitz, "Understanding the masking-shadowing function in
microfacet-based BRDFs", JCGT 3(2), 2014. Burley, "Physically-based shading at
Disney", SIGGRAPH course 2012. Khronos glTF 2.0 specification, Appendix B.

Examples
--------
>>> from server.material import SVBRDF, Camera, flash_light, render
>>> cam = Camera.from_fov(8, 6, 60.0)
>>> img = render(SVBRDF.constant((cam.height, cam.width)), cam.surface_points(),
...              cam.position, flash_light(cam), model="ggx")
>>> img.shape, img.dtype
((6, 8, 3), dtype('float32'))
"""

from __future__ import annotations

from .microfacet import LobeGrad, ggx_d, smith_lambda

NAME = "ggx"
ANISOTROPIC = True
"""The model reads the anisotropy maps."""


def parameters(metadata):
    """Global model parameters from ``SVBRDF.metadata`` (GGX has none)."""
    return {}


def lobe(h, wi, wo, alpha_t, alpha_b, *, params, grad=False):
    """The specular shape factor K = D G2 / (4 n.wi n.wo) and, with ``grad``, its partials.

    Parameters
    ----------
    h, wi, wo : (..., 3) ndarray
        Local coordinates of the half vector, light and view directions (z > 0).
    alpha_t, alpha_b : (...) ndarray
        Roughness along the tangent and the bitangent.
    params : dict
        From :func:`parameters` (unused).
    grad : bool
        Also return a :class:`~server.material.microfacet.LobeGrad`.

    Notes
    -----
    With ``c = G2 / (4 iz oz)``, ``G2 = 1 / (1 + Li + Lo)``:
    dK/dh = c dD/dh; dK/dwi = -D c G2 dLi/dwi - (K / iz) e_z (same for wo);
    dK/dalpha = c dD/dalpha - D c G2 (dLi/dalpha + dLo/dalpha).
    """
    iz, oz = wi[..., 2], wo[..., 2]
    inv4 = 1.0 / (4.0 * iz * oz)
    if not grad:
        d = ggx_d(h, alpha_t, alpha_b)
        g2 = 1.0 / (1.0 + smith_lambda(wi, alpha_t, alpha_b) + smith_lambda(wo, alpha_t, alpha_b))
        return d * g2 * inv4
    d, dd_h, dd_at, dd_ab = ggx_d(h, alpha_t, alpha_b, grad=True)
    li, dli_w, dli_at, dli_ab = smith_lambda(wi, alpha_t, alpha_b, grad=True)
    lo, dlo_w, dlo_at, dlo_ab = smith_lambda(wo, alpha_t, alpha_b, grad=True)
    g2 = 1.0 / (1.0 + li + lo)
    c = g2 * inv4
    k = d * c
    dk_dlam = -k * g2
    dk_wi = dk_dlam[..., None] * dli_w
    dk_wi[..., 2] -= k / iz
    dk_wo = dk_dlam[..., None] * dlo_w
    dk_wo[..., 2] -= k / oz
    return k, LobeGrad(c[..., None] * dd_h, dk_wi, dk_wo,
                       c * dd_at + dk_dlam * (dli_at + dlo_at),
                       c * dd_ab + dk_dlam * (dli_ab + dlo_ab))
