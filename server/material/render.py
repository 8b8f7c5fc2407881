"""The renderer: radiance of SVBRDF maps under point lights, and its exact derivatives.

This is the single source of truth for appearance (docs/conventions.md):
synthetic data, every fitting loss, previews and the benchmark call it.

Radiance of texel p toward the eye e under a point light at l with intensity I
(per RGB channel k), following the conventions of
:mod:`server.material.microfacet` (f_r excludes the cosine):

.. math::

    L_k = \\frac{I_k}{r^2}\\, \\cos_i\\, f_k,\\qquad
    f_k = \\frac{\\rho_{d,k}}{\\pi} + F_k\\, K,\\qquad
    F_k = F_{0,k} + (1 - F_{0,k})(1 - \\omega_i\\cdot h)^5

with ``wi = (l - p) / r``, ``r = |l - p|``, ``wo = (e - p) / |e - p|``,
``cos_i = n.wi`` and K the model's specular shape factor (``D G2 / (4 n.wi
n.wo)`` for GGX; see each model's module). A texel is *lit and seen* when
``wi_z``, ``wo_z`` (the geometric normal is +z) and ``n.wi``, ``n.wo`` all
exceed :data:`~server.material.microfacet.COS_EPS`; elsewhere radiance and
every derivative are zero.

**Precision.** Everything is computed in float64. Outputs are float32 by
default; pass ``dtype=np.float64`` to keep full precision (finite-difference
checks, careful optimisers).

Derivation of the derivatives
-----------------------------
Let ``c_k = I_k / r**2`` (independent of the maps). The map parameters enter as
follows.

* Diffuse: ``dL_k / d rho_{d,j} = delta_kj c_k cos_i / pi``.
* Specular: ``dL_k / d F0_j = delta_kj c_k cos_i K (1 - (1 - wi.h)**5)``
  (``wi.h`` does not depend on the maps).
* Roughness r and anisotropy s enter only K, through alpha_t and alpha_b:
  ``dL_k / dr = c_k F_k cos_i (dK/dalpha_t dalpha_t/dr + dK/dalpha_b dalpha_b/dr)``
  and ``dL_k / ds = c_k F_k cos_i dK/dalpha_t dalpha_t/ds``.
* The raw normal m and the rotation phi enter the frame (t, b, n). K depends
  on the frame through the local coordinates ``w.t, w.b, w.n`` of h, wi, wo, so
  with the model's partials, treating t, b, n as independent,
  ``g_t = sum_w dK/dw_x w`` (w in h, wi, wo), ``g_b`` with ``dK/dw_y``, ``g_n``
  with ``dK/dw_z``; :func:`~server.material.microfacet.frame_vjp` maps these
  to ``dK/dm`` and ``dK/dphi``. The cosine adds ``d cos_i / dn = wi``. Hence
  ``dL_k / dq = c_k (F_k cos_i dK/dq + f_k d cos_i / dq)`` for q in (m, phi).

The vector-Jacobian product for upstream gradients ``gbar_k`` (one image per
light) sums over channels first, ``w_K = sum_k gbar_k c_k F_k cos_i`` and
``w_c = sum_k gbar_k c_k f_k``, and accumulates ``w_K dK/dalpha``,
``w_K g_{t,b,n}`` and ``w_c wi`` over the lights. Since alpha's derivatives and
the frame do not depend on the light, they are applied once after the loop:
one light's intermediates are alive at a time, and no per-pixel Jacobian is
formed.

Examples
--------
A flat white diffuse sample lit head-on from the camera:
``L = rho / pi * cos_i / r**2``.

>>> from server.material import SVBRDF, Camera, flash_light, render
>>> cam = Camera.from_fov(3, 3, 90.0)
>>> m = SVBRDF.constant((3, 3), diffuse=1.0, specular=0.0)
>>> img = render(m, cam.surface_points(), cam.position, flash_light(cam))
>>> bool(np.isclose(img[1, 1, 0], 1 / np.pi)), bool(np.isclose(img[1, 2, 0], 2 ** -1.5 / np.pi))
(True, True)
"""

from __future__ import annotations

import typing

import numpy as np

from .geometry import PointLight
from .microfacet import COS_EPS, frame_vjp, roughness_to_alpha, schlick_weight, tangent_frame
from .registry import BRDF_MODELS
from .svbrdf import SVBRDF


def render(svbrdf, points, eye, lights, *, model=None, dtype=np.float32):
    """Render the radiance leaving every texel toward the eye.

    Parameters
    ----------
    svbrdf : SVBRDF
        The maps, (H, W).
    points : (H, W, 3) array_like
        World positions of the texels (``Camera.surface_points()``).
    eye : (3,) array_like
        World position of the viewer.
    lights : PointLight or sequence of PointLight
        One light, or a non-empty list of them.
    model : str, optional
        A key of ``BRDF_MODELS``; default ``svbrdf.model``.
    dtype : {np.float32, np.float64}
        Output dtype (the computation is float64).

    Returns
    -------
    radiance : (H, W, 3) or (L, H, W, 3) ndarray
        Linear RGB radiance: one image for a single PointLight, a stack for a list.

    Raises
    ------
    ValueError
        For a bad ``svbrdf``, ``points``, ``eye``, ``lights``, ``model`` or ``dtype``.
    """
    setup = _setup(svbrdf, points, eye, lights, model, dtype)
    out = np.empty((len(setup.lights),) + svbrdf.shape + (3,), setup.dtype)
    for i, light in enumerate(setup.lights):
        out[i] = _shade_light(setup, light, grad=False).radiance
    return out[0] if setup.single else out


def render_jacobian(svbrdf, points, eye, light, *, model=None, dtype=np.float32):
    """Radiance under one light and its per-pixel Jacobian with respect to every present map.

    Parameters
    ----------
    svbrdf, points, eye, model, dtype
        As for :func:`render`.
    light : PointLight
        A single light.

    Returns
    -------
    radiance : (H, W, 3) ndarray
    jacobian : dict
        Map name -> (H, W, 3, C) ndarray, ``d radiance[..., k] / d map[..., c]``,
        C = 3 for diffuse, specular and normal (the raw vector, normalised
        inside the renderer), 1 for roughness, anisotropy and
        anisotropy_rotation. Every map present in ``svbrdf`` has an entry;
        maps a model ignores get zeros.
    """
    if not isinstance(light, PointLight):
        raise ValueError(f"light must be a single PointLight, got {type(light).__name__}")
    setup = _setup(svbrdf, points, eye, light, model, dtype)
    s = _shade_light(setup, light, grad=True)
    cc = s.c * s.cos_i[..., None]                     # (H, W, 3)
    ccf = cc * s.fresnel                               # c_k F_k cos_i
    diag = np.arange(3)
    jac = {}
    j = np.zeros(cc.shape + (3,))
    j[..., diag, diag] = cc / np.pi
    jac["diffuse"] = j
    j = np.zeros(cc.shape + (3,))
    j[..., diag, diag] = cc * (s.k * (1.0 - s.w5))[..., None]
    jac["specular"] = j
    alpha = setup.alpha
    jac["roughness"] = (ccf * (s.dk_dat * alpha.dt_droughness + s.dk_dab * alpha.db_droughness)[..., None])[..., None]
    gk_m, gk_phi = frame_vjp(setup.frame, s.gk_t, s.gk_b, s.gk_n)
    # the cosine depends on n alone: frame_vjp with g_t = g_b = 0, in closed form
    n = setup.frame.n
    gc_m = (s.wi - np.einsum("...i,...i->...", s.wi, n)[..., None] * n) / setup.frame.m_norm[..., None]
    jac["normal"] = ccf[..., None] * gk_m[..., None, :] + (s.c * s.f)[..., None] * gc_m[..., None, :]
    if svbrdf.is_anisotropic:
        if setup.anisotropic:
            jac["anisotropy"] = (ccf * (s.dk_dat * alpha.dt_danisotropy)[..., None])[..., None]
            jac["anisotropy_rotation"] = (ccf * gk_phi[..., None])[..., None]
        else:
            jac["anisotropy"] = np.zeros(cc.shape + (1,))
            jac["anisotropy_rotation"] = np.zeros(cc.shape + (1,))
    order = [name for name in svbrdf.maps() if name in jac]
    return s.radiance, {name: jac[name].astype(setup.dtype) for name in order}


def render_vjp(svbrdf, points, eye, lights, grad_out, *, model=None, dtype=np.float32):
    """Radiance and the vector-Jacobian product, summed over lights (for gradient-based fits).

    Parameters
    ----------
    svbrdf, points, eye, lights, model, dtype
        As for :func:`render`.
    grad_out : ndarray
        d loss / d radiance, shaped like ``render``'s output: (H, W, 3) for one
        PointLight, (L, H, W, 3) for a list.

    Returns
    -------
    radiance : ndarray
        As :func:`render` returns it.
    grads : dict
        Map name -> ndarray shaped like that map (``svbrdf.maps()``):
        ``sum_{l, k} grad_out[l, ..., k] d radiance[l, ..., k] / d map``.

    See Also
    --------
    render_with_vjp : the same product when ``grad_out`` depends on the radiance.
    """
    setup = _setup(svbrdf, points, eye, lights, model, dtype)
    go = _grad_out(setup, svbrdf.shape, grad_out)
    rad = np.empty((len(setup.lights),) + svbrdf.shape + (3,), setup.dtype)

    def shaded():                                   # one light's intermediates alive at a time
        for i, light in enumerate(setup.lights):
            s = _shade_light(setup, light, grad=True)
            rad[i] = s.radiance
            yield s, go[i]

    grads = _vjp(setup, svbrdf, shaded())
    return (rad[0] if setup.single else rad), grads


def render_with_vjp(svbrdf, points, eye, lights, *, model=None, dtype=np.float32):
    """Radiance now, and a function for its vector-Jacobian product later.

    For losses on the rendering itself, whose upstream gradient is only known
    once the radiance is: one shading pass instead of :func:`render` followed
    by :func:`render_vjp`. Every light's intermediates (about 40 float64
    values per texel) stay alive until ``vjp`` is released.

    Parameters
    ----------
    svbrdf, points, eye, lights, model, dtype
        As for :func:`render`.

    Returns
    -------
    radiance : ndarray
        As :func:`render` returns it.
    vjp : callable
        ``vjp(grad_out) -> grads``, with ``grad_out`` and ``grads`` as for
        :func:`render_vjp`; may be called more than once.
    """
    setup = _setup(svbrdf, points, eye, lights, model, dtype)
    shaded = [_shade_light(setup, light, grad=True) for light in setup.lights]
    rad = np.stack([s.radiance for s in shaded])

    def vjp(grad_out):
        go = _grad_out(setup, svbrdf.shape, grad_out)
        return _vjp(setup, svbrdf, zip(shaded, go))

    return (rad[0] if setup.single else rad), vjp


def _grad_out(setup, shape, grad_out):
    """``grad_out`` checked against the render's output shape, as float64 (L, H, W, 3)."""
    go = np.asarray(grad_out, np.float64)
    want = ((len(setup.lights),) if not setup.single else ()) + shape + (3,)
    if go.shape != want:
        raise ValueError(f"grad_out must have shape {want} (like render's output), got {go.shape}")
    if not np.all(np.isfinite(go)):
        raise ValueError("grad_out contains NaN or infinite values")
    return go[None] if setup.single else go


def _vjp(setup, svbrdf, shaded_and_grads):
    """Map gradients from ``(shaded light, its grad_out)`` pairs (see the module's derivation)."""
    shape = svbrdf.shape
    g_rho = np.zeros(shape + (3,))
    g_f0 = np.zeros(shape + (3,))
    acc_at = np.zeros(shape)
    acc_ab = np.zeros(shape)
    acc_t = np.zeros(shape + (3,))
    acc_b = np.zeros(shape + (3,))
    acc_n = np.zeros(shape + (3,))
    for s, go in shaded_and_grads:
        gc = go * s.c                                   # gbar_k c_k
        gcc = gc * s.cos_i[..., None]
        g_rho += gcc / np.pi
        g_f0 += gcc * (s.k * (1.0 - s.w5))[..., None]
        w_k = np.einsum("...k,...k->...", gcc, s.fresnel)
        w_c = np.einsum("...k,...k->...", gc, s.f)
        acc_at += w_k * s.dk_dat
        acc_ab += w_k * s.dk_dab
        acc_t += w_k[..., None] * s.gk_t
        acc_b += w_k[..., None] * s.gk_b
        acc_n += w_k[..., None] * s.gk_n + w_c[..., None] * s.wi
    alpha = setup.alpha
    g_m, g_phi = frame_vjp(setup.frame, acc_t, acc_b, acc_n)
    grads = {"diffuse": g_rho, "specular": g_f0,
             "roughness": acc_at * alpha.dt_droughness + acc_ab * alpha.db_droughness,
             "normal": g_m}
    if svbrdf.is_anisotropic:
        if setup.anisotropic:
            grads["anisotropy"] = acc_at * alpha.dt_danisotropy
            grads["anisotropy_rotation"] = g_phi
        else:
            grads["anisotropy"] = np.zeros(shape)
            grads["anisotropy_rotation"] = np.zeros(shape)
    order = [name for name in svbrdf.maps() if name in grads]
    return {name: grads[name].astype(setup.dtype) for name in order}


def render_flash(svbrdf, camera, *, intensity=1.0, offset=(0.0, 0.0, 0.0), model=None, dtype=np.float32):
    """The head-on flash photo of ``svbrdf`` seen by ``camera`` (texel grid = pixel grid).

    Parameters
    ----------
    svbrdf : SVBRDF
        Maps of shape (camera.height, camera.width).
    camera : Camera
    intensity : float or (3,) array_like
        Flash intensity per channel.
    offset : (3,) array_like
        Flash position relative to the camera (world units).
    model, dtype
        As for :func:`render`.

    Returns
    -------
    (H, W, 3) ndarray
    """
    from .geometry import Camera, flash_light

    if not isinstance(camera, Camera):
        raise ValueError(f"camera must be a Camera, got {type(camera).__name__}")
    if isinstance(svbrdf, SVBRDF) and (camera.height, camera.width) != svbrdf.shape:
        raise ValueError(f"camera is {camera.height} x {camera.width} pixels, svbrdf maps are "
                         f"{svbrdf.shape[0]} x {svbrdf.shape[1]}")
    return render(svbrdf, camera.surface_points(), camera.position,
                  flash_light(camera, intensity, offset), model=model, dtype=dtype)


def brdf(svbrdf, wi, wo, *, model=None, dtype=np.float32):
    """Evaluate f_r (without the cosine) per texel for given directions.

    Parameters
    ----------
    svbrdf : SVBRDF
        Maps, (H, W).
    wi, wo : (H, W, 3) array_like
        Unit world directions toward the light and toward the viewer (broadcastable).
    model, dtype
        As for :func:`render`.

    Returns
    -------
    (H, W, 3) ndarray
        f_r, zero where either direction is back-facing (see the module notes).
    """
    setup = _base(svbrdf, model, dtype)
    shape = svbrdf.shape + (3,)
    wi = _directions("wi", wi, shape)
    wo = _directions("wo", wo, shape)
    e = _evaluate(setup, wi, wo, grad=False)
    return np.where(e.front[..., None], e.f, 0.0).astype(dtype)


class _Setup(typing.NamedTuple):
    model: typing.Any          # the model's module
    params: dict               # its global parameters
    dtype: type                # output dtype
    anisotropic: bool          # the model reads anisotropy and the SVBRDF has it
    diffuse: np.ndarray        # float64 maps
    specular: np.ndarray
    alpha: typing.Any          # microfacet.Alpha
    frame: typing.Any          # microfacet.Frame
    points: np.ndarray | None = None
    eye: np.ndarray | None = None
    lights: list | None = None
    single: bool = False


class _Eval(typing.NamedTuple):
    front: np.ndarray
    wi: np.ndarray
    cos_i: np.ndarray
    k: np.ndarray
    w5: np.ndarray
    fresnel: np.ndarray
    f: np.ndarray
    grad: typing.Any
    h: np.ndarray
    wo: np.ndarray


class _Shaded(typing.NamedTuple):
    radiance: np.ndarray      # (H, W, 3), output dtype
    c: np.ndarray             # I / r^2, zero where not lit and seen
    cos_i: np.ndarray
    k: np.ndarray
    w5: np.ndarray
    fresnel: np.ndarray
    f: np.ndarray
    wi: np.ndarray
    dk_dat: np.ndarray | None = None
    dk_dab: np.ndarray | None = None
    gk_t: np.ndarray | None = None
    gk_b: np.ndarray | None = None
    gk_n: np.ndarray | None = None


def _model(svbrdf, model):
    if not isinstance(svbrdf, SVBRDF):
        raise ValueError(f"svbrdf must be an SVBRDF, got {type(svbrdf).__name__}")
    name = svbrdf.model if model is None else model
    if name not in BRDF_MODELS:
        raise ValueError(f"model must be one of {sorted(BRDF_MODELS)}, got {name!r}")
    mod = BRDF_MODELS[name]
    return mod, mod.parameters(svbrdf.metadata)


def _check_dtype(dtype):
    dt = np.dtype(dtype)
    if dt not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise ValueError(f"dtype must be float32 or float64, got {dt}")
    return dt.type


def _directions(name, w, shape):
    w = np.asarray(w, np.float64)
    try:
        w = np.broadcast_to(w, shape)
    except ValueError:
        raise ValueError(f"{name} must broadcast to {shape}, got {w.shape}") from None
    if not np.all(np.isfinite(w)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return w


def _base(svbrdf, model, dtype):
    mod, params = _model(svbrdf, model)
    dtype = _check_dtype(dtype)
    anisotropic = mod.ANISOTROPIC and svbrdf.is_anisotropic
    alpha = roughness_to_alpha(svbrdf.roughness, svbrdf.anisotropy if anisotropic else None)
    frame = tangent_frame(svbrdf.normal, svbrdf.anisotropy_rotation if anisotropic else None)
    return _Setup(mod, params, dtype, anisotropic, svbrdf.diffuse.astype(np.float64),
                  svbrdf.specular.astype(np.float64), alpha, frame)


def _setup(svbrdf, points, eye, lights, model, dtype):
    base = _base(svbrdf, model, dtype)
    pts = np.asarray(points, np.float64)
    if pts.shape != svbrdf.shape + (3,):
        raise ValueError(f"points must have shape {svbrdf.shape + (3,)} (the maps' (H, W) plus 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points contains NaN or infinite values")
    eye = np.asarray(eye, np.float64)
    if eye.shape != (3,) or not np.all(np.isfinite(eye)):
        raise ValueError(f"eye must be 3 finite numbers, got {eye!r}")
    single = isinstance(lights, PointLight)
    light_list = [lights] if single else list(lights) if isinstance(lights, (list, tuple)) else None
    if not light_list or not all(isinstance(li, PointLight) for li in light_list):
        raise ValueError("lights must be a PointLight or a non-empty list of PointLight")
    return base._replace(points=pts, eye=eye, lights=light_list, single=single)


def _unit(v):
    norm = np.sqrt(np.einsum("...i,...i->...", v, v))
    return v / np.maximum(norm, 1e-300)[..., None], norm


def _evaluate(setup, wi, wo, *, grad):
    """BRDF terms for world directions; back-facing texels get safe stand-ins (masked by ``front``)."""
    frame = setup.frame
    n = frame.n
    cos_i = np.einsum("...i,...i->...", n, wi)
    cos_o = np.einsum("...i,...i->...", n, wo)
    front = (wi[..., 2] > COS_EPS) & (wo[..., 2] > COS_EPS) & (cos_i > COS_EPS) & (cos_o > COS_EPS)
    f3 = front[..., None]
    wi = np.where(f3, wi, n)
    wo = np.where(f3, wo, n)
    h, _ = _unit(wi + wo)
    hl, il, ol = frame.local(h), frame.local(wi), frame.local(wo)
    alpha = setup.alpha
    out = setup.model.lobe(hl, il, ol, alpha.t, alpha.b, params=setup.params, grad=grad)
    k, lg = out if grad else (out, None)
    w5 = schlick_weight(np.einsum("...i,...i->...", wi, h))
    f0 = setup.specular
    fresnel = f0 + (1.0 - f0) * w5[..., None]
    f = setup.diffuse / np.pi + fresnel * k[..., None]
    return _Eval(front, wi, il[..., 2], k, w5, fresnel, f, lg, h, wo)


def _shade_light(setup, light, *, grad):
    to_light, r = _unit(np.asarray(light.position, np.float64) - setup.points)
    to_eye, _ = _unit(setup.eye - setup.points)
    e = _evaluate(setup, to_light, to_eye, grad=grad)
    c = np.where(e.front[..., None], np.asarray(light.intensity) / np.maximum(r * r, 1e-300)[..., None], 0.0)
    radiance = (c * e.f * e.cos_i[..., None]).astype(setup.dtype)
    if not grad:
        return _Shaded(radiance, c, e.cos_i, e.k, e.w5, e.fresnel, e.f, e.wi)
    lg = e.grad
    zero = np.zeros_like(e.k)
    # g_axis = sum_w dK/dw_axis * w over the directions the lobe depends on
    # (H, W, 3 local axes, 3 world components): a sum of outer products
    gk = sum(p[..., :, None] * w[..., None, :] for p, w in ((lg.h, e.h), (lg.wi, e.wi), (lg.wo, e.wo))
             if p is not None)
    return _Shaded(radiance, c, e.cos_i, e.k, e.w5, e.fresnel, e.f, e.wi,
                   zero if lg.alpha_t is None else lg.alpha_t,
                   zero if lg.alpha_b is None else lg.alpha_b, gk[..., 0, :], gk[..., 1, :], gk[..., 2, :])
