"""The rig simulator: measurements by brute-force integration of the renderer's BRDF over the monitor.

This is the ground truth the solver is tested against; it shares nothing with
the solver's Gaussian model (:mod:`server.fourier.model`) except the rig
geometry.

Image formation (the thesis, eq. 5.2), with the conventions of
:mod:`server.fourier.rig`: the radiance of texel p toward the eye e under a
monitor showing grey levels P(X) is

.. math::

    L(p \\to e) = \\int_{\\text{monitor}} f_r(\\omega_i, \\omega_o)\\, \\max(0, n\\cdot\\omega_i)\\,
        R\\, E(\\cos\\theta_m)\\, P(X)\\, \\frac{\\cos\\theta_m}{|X - p|^2}\\, dA(X)

with :math:`\\omega_i = (X - p)/|X - p|`, :math:`\\cos\\theta_m = -N\\cdot\\omega_i`
(N the monitor normal), R the white radiance and E the emission falloff. f_r is
the material's own BRDF: :func:`server.material.brdf` (isotropic GGX is
evaluated by the same formulas, inline, for speed; a test checks it against
``brdf``). By linearity the complex measurement under the windowed plane wave
is the same integral with :math:`P = w(x) e^{-i\\omega^T x}`.

Quadrature
----------
Per texel, the monitor is covered by a tensor grid of nodes ``u_a`` x ``v_b``
that runs from edge to edge and is *graded* around the mirror point
(u0, v0) of the texel's true normal (:class:`_GradedGrid`): the node density
at a distance d from it is ``1 / (beta sqrt(a^2 + d^2)) + 1 / cell_m``, so
the spacing is about ``h0 = beta a`` at the peak, about ``beta d`` in the
lobe's tails and at most ``cell_m`` far away, with ``beta = 2 / fine_cells``
and ``h0 = min(cell_m / fine_sub, 0.1 alpha D)`` (alpha the GGX width, D the
distance to the mirror point: the peak gets ~13 nodes across its width
whatever the roughness). A fixed node count per axis (the largest any texel
needs) keeps the work vectorised; a texel with less to resolve gets a
proportionally finer grid. The integrand (BRDF, cosines, emission, window)
is evaluated at the nodes, diffuse and specular alike, and interpolated
linearly along each axis; the pattern's plane wave is integrated *exactly*
against the interpolant (a Filon rule: each node's weight is the transform
of its hat function, :func:`_hat_weights`), so the error is that of the
interpolation, ~c h^2 on the smooth grid map at every frequency, rather
than growing with the frequency times the cell size as for a midpoint
rule; Richardson extrapolation against every other node cancels that term
(:func:`_richardson_weights`). ``cell_m`` must stay below half the shortest
pattern wavelength (6.6 mm at frequency 40 on a 53 cm monitor). The
per-texel sums are separable DFTs (float32 matrix products over v, then a
weighted sum over u).

The default (6 mm, ``fine_cells`` 8, ``fine_sub`` 8) is within 0.5 % *per
coefficient* (each coefficient of at least 1 % of DC; smaller ones within
0.5 % of 1 % of DC) of a twice finer, 4x more finely graded grid for
roughness >= 0.1 (tests; docs/fourier.md, "Simulator convergence", has
the table and a comparison with the former uniform midpoint scheme).

Photos (:func:`capture`): :func:`part_photos` makes the four part photos of
each frequency, with a constant ambient term (it cancels in the
recombination) and, optionally, the display's own error
(:func:`display_error`: frame dither and pixel hold of the binary frames);
:func:`expose` adds read noise and shot noise (variance
``read_noise**2 + shot_noise * I``) and clips at ``white_level``, flagging
what saturated. For a session photographed off axis, :func:`off_axis_view`
gives a perspective camera's homography and :func:`photograph` the photos it
takes (noise is added after, per photo pixel).
"""

from __future__ import annotations

import cv2
import numpy as np

from server.capture import clipped_mask
from server.material import SVBRDF, brdf
from server.material.microfacet import COS_EPS, roughness_to_alpha

from .data import Measurements
from .patterns import FREQUENCIES, PART_SIGNS, on_counts, pattern_parts
from .rig import Rig


def simulate(material, rig, points, *, frequencies=FREQUENCIES, cell_m=0.006, fine_cells=8, fine_sub=8,
             chunk=64):
    """Noise-free measurements of a material on the rig, and the DC (window-only) image.

    Parameters
    ----------
    material : SVBRDF
        Maps of shape (H, W), any model (isotropic GGX is the fast path).
    rig : Rig
    points : (H, W, 3) array_like
        World positions of the texels.
    frequencies : (J, 2) array_like
        Pattern frequencies (default all 37).
    cell_m : float
        Largest node spacing on the monitor (metres), far from the specular peak.
    fine_cells : float
        Grading ``2 / fine_cells``: the spacing grows as that fraction of the
        distance from the peak, reaching ``cell_m`` about ``fine_cells / 2``
        cells of ``cell_m`` away.
    fine_sub : float
        The spacing at the mirror point is at most ``cell_m / fine_sub`` (finer for glossy texels).
    chunk : int
        Texels integrated at a time (memory ~ chunk x nodes x 150 bytes).

    Returns
    -------
    z : (H, W, J, 3) complex128 ndarray
        Measurements (in the rig's radiance units).
    dc : (H, W, 3) float64 ndarray
        The measurement under the window alone (frequency (0, 0)), which the
        part photos need.
    """
    if not isinstance(material, SVBRDF):
        raise ValueError(f"material must be an SVBRDF, got {type(material).__name__}")
    if not isinstance(rig, Rig):
        raise ValueError(f"rig must be a Rig, got {type(rig).__name__}")
    pts = np.asarray(points, np.float64)
    if pts.shape != material.shape + (3,):
        raise ValueError(f"points must have shape {material.shape + (3,)}, got {pts.shape}")
    freq = np.asarray(frequencies, np.float64).reshape(-1, 2)
    if not (cell_m > 0 and fine_cells > 0 and fine_sub >= 1 and int(chunk) >= 1):
        raise ValueError("cell_m and fine_cells must be positive, fine_sub and chunk at least 1, got "
                         f"{cell_m!r}, {fine_cells!r}, {fine_sub!r}, {chunk!r}")
    freq_all = np.vstack([freq, [[0.0, 0.0]]])
    rows, cols = material.shape
    n = rows * cols
    flat = {name: arr.reshape(n, -1) for name, arr in material.maps().items()}
    p = pts.reshape(n, 3)
    normal = _unit(flat["normal"].astype(np.float64))
    alpha = roughness_to_alpha(flat["roughness"][:, 0]).b
    grid = _GradedGrid(rig, p, normal, alpha, float(cell_m), 2.0 / float(fine_cells), float(fine_sub))
    out = np.zeros((n, len(freq_all), 3), np.complex128)
    fast = material.model == "ggx" and not material.is_anisotropic
    for start in range(0, n, int(chunk)):
        sl = slice(start, min(n, start + int(chunk)))
        sub = {k: v[sl] for k, v in flat.items()}
        out[sl] = _integrate(material, sub, p[sl], normal[sl], alpha[sl], rig, grid.nodes(sl), freq_all, fast)
    out = out.reshape(rows, cols, len(freq_all), 3) * rig.radiance
    return out[:, :, :-1], out[:, :, -1].real


def part_photos(z, dc, *, ambient=0.0, photo_error=None):
    """Noise-free part photos of every frequency: what the camera sees under the four parts (module notes).

    Parameters
    ----------
    z : (H, W, J, 3) complex ndarray
        Noise-free measurements (:func:`simulate`).
    dc : (H, W, 3) ndarray
        The window-only measurement.
    ambient : float or (H, W, 3) array_like
        Constant ambient radiance added to every photo (it cancels in the recombination).
    photo_error : (J, 4, H, W, 3) array_like, optional
        Added to the photos: the display's deviation from the ideal parts (:func:`display_error`).

    Returns
    -------
    (J, 4, H, W, 3) float64 ndarray
        ``I1..I4`` per frequency, with ``I1 - I2 = Re z`` and ``I3 - I4 = -Im z`` (without ``photo_error``).
    """
    z = np.asarray(z)
    dc = np.asarray(dc, np.float64)
    if z.ndim != 4 or dc.shape != z.shape[:2] + (3,):
        raise ValueError(f"z must be (H, W, J, 3) and dc (H, W, 3), got {z.shape} and {dc.shape}")
    amb = np.broadcast_to(np.asarray(ambient, np.float64), dc.shape)
    c, s = z.real, -z.imag
    half = 0.5 * dc[:, :, None]
    photos = np.stack([half + 0.5 * c, half - 0.5 * c, half + 0.5 * s, half - 0.5 * s]) + amb[None, :, :, None]
    photos = np.moveaxis(photos, 3, 0)                                            # (J, 4, H, W, 3)
    if photo_error is not None:
        err = np.asarray(photo_error, np.float64)
        if err.shape != photos.shape:
            raise ValueError(f"photo_error must have shape {photos.shape}, got {err.shape}")
        photos = photos + err
    return np.maximum(photos, 0.0)


def expose(photos, *, rng=None, read_noise=0.0, shot_noise=0.0, white_level=np.inf):
    """Camera noise and clipping of linear photos (any shape): ``(noisy, saturated)``.

    Each value I gets Gaussian noise of variance ``read_noise**2 + shot_noise * I``
    and is clipped at ``white_level``; ``saturated`` marks values that reached it.
    """
    photos = np.asarray(photos, np.float64)
    if not (read_noise >= 0 and shot_noise >= 0 and white_level > 0):
        raise ValueError(f"read_noise and shot_noise must be >= 0 and white_level > 0, got {read_noise!r}, "
                         f"{shot_noise!r}, {white_level!r}")
    rng = np.random.default_rng(rng)
    noisy = photos + rng.standard_normal(photos.shape) * np.sqrt(read_noise ** 2 + shot_noise * photos)
    saturated = clipped_mask(noisy, white_level)
    return np.minimum(noisy, white_level), saturated


def capture(z, dc, *, rng=None, read_noise=0.0, shot_noise=0.0, ambient=0.0, white_level=np.inf,
            photo_error=None, return_photos=False):
    """Simulated part photos of every frequency, recombined as the rig software does.

    Parameters
    ----------
    z : (H, W, J, 3) complex ndarray
        Noise-free measurements (:func:`simulate`).
    dc : (H, W, 3) ndarray
        The window-only measurement.
    rng : Generator or int, optional
    read_noise : float
        Standard deviation of each photo's additive noise.
    shot_noise : float
        Photon noise: each photo value I has extra variance ``shot_noise * I``.
    ambient : float or (H, W, 3) array_like
        Constant ambient radiance added to every photo (it cancels).
    white_level : float
        Photos are clipped here; texels at or above it are flagged invalid.
    photo_error : (J, 4, H, W, 3) array_like, optional
        The display's deviation from the ideal parts (:func:`display_error`).
    return_photos : bool
        Also return the (J, 4, H, W, 3) float32 photos.

    Returns
    -------
    (z, sigma, valid) or (z, sigma, valid, photos)
        Noisy complex measurements (complex64), the per-texel noise standard
        deviation of Re z and Im z (H, W, 3) and the (H, W, J) validity mask.
    """
    photos = part_photos(z, dc, ambient=ambient, photo_error=photo_error)
    noisy, saturated = expose(photos, rng=rng, read_noise=read_noise, shot_noise=shot_noise,
                              white_level=white_level)
    recombined = np.moveaxis(np.tensordot(PART_SIGNS, noisy, axes=(0, 1)), 0, 2).astype(np.complex64)
    amb = np.broadcast_to(np.asarray(ambient, np.float64), photos.shape[2:])
    var = 2 * read_noise ** 2 + shot_noise * (np.asarray(dc, np.float64) + 2 * amb)
    sigma = np.sqrt(np.maximum(var, 1e-30)).astype(np.float32)
    result = (recombined, sigma, ~np.moveaxis(np.any(saturated, axis=(1, 4)), 0, 2))
    if return_photos:
        result += (noisy.astype(np.float32),)
    return result


def display_error(material, rig, points, *, n_frames, frequencies=FREQUENCIES, pixel_hold=(0.0, 0.0),
                  block_px=16, chunk=64):
    """The change of every part photo from showing the parts as timed binary frames on a real panel.

    The rig shows a part of grey levels g as ``n_frames`` black/white frames,
    pixel by pixel white in the first ``floor(g n + u)`` of them with a fixed
    per-pixel dither u (:func:`~server.fourier.patterns.on_counts`, seeded
    ``4 j + k`` as the app seeds it), so each pixel emits ``count / n``
    instead of g (*frame dither*). With ``pixel_hold = (rise, fall)`` the
    panel's pixels follow their commanded value with first-order lags of
    those time constants (frames), starting from the last frame of the part
    shown before (the panel holds it while the camera saves), and light
    emitted after the exposure is lost (*pixel hold*). The deviation from g
    is averaged over blocks of ``block_px`` x ``block_px`` pixels and
    integrated against each texel's radiance kernel at the block centres (a
    midpoint rule: the deviation is small, so the rule's error is second
    order).

    Parameters
    ----------
    material, rig, points
        As :func:`simulate`.
    n_frames : int
        Frames per exposure (the app's default is 120).
    frequencies : (J, 2) array_like
    pixel_hold : (float, float)
        Rise (black to white) and fall time constants in frames; 0 is instant.
    block_px : int
        Monitor pixels per block side.
    chunk : int
        Texels at a time.

    Returns
    -------
    (J, 4, H, W, 3) float64 ndarray
        To add to the part photos (:func:`part_photos`, :func:`capture`).
    """
    if not isinstance(material, SVBRDF) or not isinstance(rig, Rig):
        raise ValueError("material must be an SVBRDF and rig a Rig")
    pts = np.asarray(points, np.float64)
    if pts.shape != material.shape + (3,):
        raise ValueError(f"points must have shape {material.shape + (3,)}, got {pts.shape}")
    if int(n_frames) != n_frames or n_frames < 1 or int(block_px) < 1:
        raise ValueError(f"n_frames and block_px must be positive integers, got {n_frames!r}, {block_px!r}")
    rise, fall = (float(t) for t in pixel_hold)
    if not (rise >= 0 and fall >= 0):
        raise ValueError(f"pixel_hold must be two non-negative time constants, got {pixel_hold!r}")
    freq = np.asarray(frequencies, np.float64).reshape(-1, 2)
    cols, rows = rig.monitor_px
    b = int(block_px)
    edges_r, edges_c = np.arange(0, rows, b), np.arange(0, cols, b)
    count = np.add.reduceat(np.add.reduceat(np.ones((rows, cols)), edges_r, 0), edges_c, 1)
    deviation = np.zeros((len(freq), 4, len(edges_r), len(edges_c)))
    last = np.zeros((rows, cols))                                                 # the panel starts black
    for j, omega in enumerate(freq):
        parts = pattern_parts(omega, (rows, cols), sigma=rig.window_sigma).astype(np.float64)
        for k in range(4):
            on = on_counts(parts[k], int(n_frames), rng=4 * j + k)
            shown = _held_level(on, int(n_frames), last, rise, fall)
            last = (on == n_frames).astype(np.float64)
            deviation[j, k] = np.add.reduceat(np.add.reduceat(shown - parts[k], edges_r, 0), edges_c, 1) / count
    # block centres on the monitor (metres) and areas
    pitch = rig.monitor_size_m[0] / cols
    col_c = np.add.reduceat(np.arange(cols) + 0.5, edges_c) / np.diff(np.append(edges_c, cols))
    row_c = np.add.reduceat(np.arange(rows) + 0.5, edges_r) / np.diff(np.append(edges_r, rows))
    u = (col_c - cols / 2) * pitch
    v = (rows / 2 - row_c) * pitch
    uu, vv = np.meshgrid(u, v)                                                    # (R, C), row-major like deviation
    centres = (np.asarray(rig.monitor_centre) + uu.reshape(-1, 1) * np.asarray(rig.monitor_u)
               + vv.reshape(-1, 1) * np.asarray(rig.monitor_v))
    area = count.reshape(-1) * pitch ** 2
    dev = deviation.reshape(len(freq) * 4, -1).T                                  # (blocks, 4J)
    rows_t, cols_t = material.shape
    n = rows_t * cols_t
    flat = {name: arr.reshape(n, -1) for name, arr in material.maps().items()}
    p = pts.reshape(n, 3)
    normal = _unit(flat["normal"].astype(np.float64))
    alpha = roughness_to_alpha(flat["roughness"][:, 0]).b
    fast = material.model == "ggx" and not material.is_anisotropic
    out = np.zeros((n, 3, len(freq) * 4))
    for start in range(0, n, int(chunk)):
        sl = slice(start, min(n, start + int(chunk)))
        m = sl.stop - sl.start
        wo = _unit(np.asarray(rig.eye) - p[sl])
        wi, cos_i, cos_o, emit, lit = _transport(rig, p[sl], normal[sl], wo, np.broadcast_to(centres, (m,) + centres.shape),
                                                 1.0)
        emit = emit * area
        if fast:
            s1, s2 = _ggx_terms(np.einsum("nmk,nk->nm", wi, wo), cos_i, cos_o, alpha[sl])
            y = (np.stack([np.where(lit, cos_i, 0.0) / np.pi, s1, s2], 1) * emit[:, None]) @ dev   # (m, 3, 4J)
            rho_d, f0 = flat["diffuse"][sl].astype(np.float64), flat["specular"][sl].astype(np.float64)
            out[sl] = rho_d[..., None] * y[:, :1] + f0[..., None] * y[:, 1:2] + y[:, 2:3]
        else:
            sub = {k: v[sl] for k, v in flat.items()}
            terms = np.moveaxis(_brdf_terms(material, sub, wi, wo, cos_i, alpha[sl]) * emit[..., None], 2, 1)
            out[sl] = terms @ dev
    out = out.reshape(rows_t, cols_t, 3, len(freq), 4) * rig.radiance
    return np.transpose(out, (3, 4, 0, 1, 2))


def _held_level(on, n, start, rise, fall):
    """Mean emitted level over n frames of pixels commanded white for the first ``on`` frames, then black.

    First-order response per frame (factor ``q = exp(-1 / tau)`` of the remaining gap), from the level ``start``.
    """
    q_on = np.exp(-1.0 / rise) if rise > 0 else 0.0
    q_off = np.exp(-1.0 / fall) if fall > 0 else 0.0
    steps = np.arange(n + 1)
    pow_on, pow_off = (q_on ** steps)[on], (q_off ** steps)[n - on]               # tables: on is 0..n
    lit = on - (1 - start) * q_on * (1 - pow_on) / (1 - q_on)                    # sum of levels while commanded on
    top = np.where(on > 0, 1 - (1 - start) * pow_on, start)                      # level at the end of that phase
    dark = top * q_off * (1 - pow_off) / (1 - q_off)                              # sum while commanded off
    return (lit + dark) / n


def off_axis_view(rig, shape, size_m, *, oversample=3.0, roll_deg=10.0):
    """A camera at the rig's eye photographing the texel grid in perspective: (homography, photo size).

    A pinhole at ``rig.eye`` looking at the origin, rolled by ``roll_deg``,
    with the focal length at which the texel grid's smallest footprint is
    ``oversample`` photo pixels across.

    Returns
    -------
    homography : (3, 3) ndarray
        Texel (col, row) -> photo pixel (x, y), the session's ``homography``.
    size : (int, int)
        Photo (width, height) holding the whole grid with a margin.
    """
    rows, cols = (int(v) for v in shape)
    eye = np.asarray(rig.eye, np.float64)
    zc = -eye / np.linalg.norm(eye)
    xc = np.cross(zc, [0.0, 0.0, 1.0])
    if np.linalg.norm(xc) < 1e-9:
        xc = np.array([1.0, 0.0, 0.0])
    xc /= np.linalg.norm(xc)
    yc = np.cross(zc, xc)
    a = np.radians(roll_deg)
    rot = np.stack([np.cos(a) * xc + np.sin(a) * yc, -np.sin(a) * xc + np.cos(a) * yc, zc])   # world -> camera
    h = size_m / cols
    plane = np.array([[h, 0, -(cols - 1) / 2 * h], [0, -h, (rows - 1) / 2 * h], [0, 0, 0], [0, 0, 1.0]])
    project = np.column_stack([rot, -rot @ eye]) @ plane                          # texel -> camera (unit focal)
    corners = np.array([[c, r, 1.0] for c in (-0.5, cols - 0.5) for r in (-0.5, rows - 0.5)])
    cam = corners @ project.T
    xy = cam[:, :2] / cam[:, 2:]
    # the smallest texel footprint (at the far side) in unit-focal image units, from the Jacobian at the corners
    step = []
    for c, r, _ in corners:
        for d in ((1, 0), (0, 1)):
            q0, q1 = project @ [c, r, 1.0], project @ [c + d[0], r + d[1], 1.0]
            step.append(np.linalg.norm(q1[:2] / q1[2] - q0[:2] / q0[2]))
    focal = oversample / min(step)
    margin = 4.0
    lo = xy.min(0) * focal - margin
    size = tuple(int(np.ceil(v)) for v in (xy.max(0) - xy.min(0)) * focal + 2 * margin)
    k = np.array([[focal, 0, -lo[0]], [0, focal, -lo[1]], [0, 0, 1.0]])
    hom = k @ project
    return hom / hom[2, 2], size


def photograph(photos, homography, size):
    """Texel-grid photos (..., H, W, 3) as the camera of ``homography`` sees them: (..., h, w, 3) float32.

    Each photo pixel shows the texel it sees (nearest texel: a texel's value is
    uniform over its footprint), black outside the grid; ``read_session``
    rectifies them back.
    """
    photos = np.asarray(photos, np.float32)
    lead, (rows, cols) = photos.shape[:-3], photos.shape[-3:-1]
    flat = photos.reshape((-1, rows, cols, 3))
    out = np.stack([cv2.warpPerspective(img, np.asarray(homography, np.float64), tuple(size),
                                        flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT) for img in flat])
    return out.reshape(lead + out.shape[1:])


def simulate_measurements(material, rig, points, *, rng=None, frequencies=FREQUENCIES, read_noise=0.0,
                          shot_noise=0.0, ambient=0.0, white_level=np.inf, n_frames=None, pixel_hold=(0.0, 0.0),
                          **quadrature):
    """:func:`simulate` then :func:`capture`: a ready :class:`~server.fourier.data.Measurements`.

    ``quadrature`` passes ``cell_m``, ``fine_cells``, ``fine_sub`` and ``chunk`` on.
    ``n_frames`` (and ``pixel_hold``) adds the display's error (:func:`display_error`).
    A zero ``read_noise`` and ``shot_noise`` gives sigma = 1e-4 of the DC level
    (the solver needs a positive noise scale).
    """
    z, dc = simulate(material, rig, points, frequencies=frequencies, **quadrature)
    error = None
    if n_frames:
        error = display_error(material, rig, points, n_frames=n_frames, frequencies=frequencies,
                              pixel_hold=pixel_hold)
    noisy, sigma, valid = capture(z, dc, rng=rng, read_noise=read_noise, shot_noise=shot_noise,
                                  ambient=ambient, white_level=white_level, photo_error=error)
    if read_noise == 0 and shot_noise == 0:
        sigma = np.full(sigma.shape, max(1e-4 * float(np.mean(dc)), 1e-12), np.float32)
    return Measurements(noisy, frequencies, points, sigma, valid)


class _GradedGrid:
    """Per-texel node positions (monitor u and v, metres), graded around each texel's mirror point.

    The node density at a distance d from the mirror point is
    ``1 / (beta sqrt(a^2 + d^2)) + 1 / cell_m``: spacing ``~beta a`` at the
    peak, ``~beta d`` in the lobe's tails and at most ``cell_m`` far away. Its
    integral ``G(d) = asinh(d / a) / beta + d / cell_m`` is smooth, so the
    nodes are a smooth map of equally spaced ones (Richardson extrapolation
    relies on that).
    """

    def __init__(self, rig, p, normal, alpha, cell_m, beta, fine_sub):
        wo = _unit(np.asarray(rig.eye) - p)
        refl = 2 * (normal * wo).sum(-1, keepdims=True) * normal - wo
        nd = refl @ rig.normal
        tau = ((np.asarray(rig.monitor_centre) - p) @ rig.normal) / np.where(nd < -1e-9, nd, -1e-9)
        tau = np.maximum(tau, 0.0)
        hit = p + tau[:, None] * refl - np.asarray(rig.monitor_centre)
        width, height = rig.monitor_size_m
        self.half = (width / 2, height / 2)
        self.centre = (np.clip(hit @ np.asarray(rig.monitor_u), -width / 2, width / 2),
                       np.clip(hit @ np.asarray(rig.monitor_v), -height / 2, height / 2))
        distance = np.where(tau > 0, tau, np.linalg.norm(np.asarray(rig.monitor_centre) - p, axis=-1))
        self.a = np.clip(_PEAK * alpha * distance, 1e-6, cell_m / fine_sub) / beta
        self.cell, self.beta = cell_m, beta
        self.count = [2 * int(np.ceil(np.max(self._g(c + half, self.a) + self._g(half - c, self.a)) / 2)) + 1
                      for c, half in zip(self.centre, self.half)]

    def _g(self, d, a):
        """Node-count measure from the peak to a distance d >= 0."""
        return np.arcsinh(d / a) / self.beta + d / self.cell

    def _g_inv(self, g, a):
        d = g * self.cell                        # an upper bound; Newton on the concave G then climbs from below
        for _ in range(40):
            d = np.maximum(d - (self._g(d, a) - g) / (1 / (self.beta * np.sqrt(a * a + d * d)) + 1 / self.cell), 0)
        return d

    def nodes(self, sl):
        """((n, Nu), (n, Nv)) node coordinates of the texels ``sl``, each from edge to edge."""
        out = []
        a = self.a[sl, None]
        for centre, half, count in zip(self.centre, self.half, self.count):
            lo, hi = self._g(centre[sl, None] + half, a), self._g(half - centre[sl, None], a)
            t = -lo + (lo + hi) * np.linspace(0.0, 1.0, count)[None]
            d = np.sign(t) * self._g_inv(np.abs(t), a)
            out.append(np.clip(centre[sl, None] + d, -half, half))
        return tuple(out)


_PEAK = 0.1
"""Node spacing at a texel's mirror point as a fraction of alpha x distance (the GGX peak's width on the monitor
is ~1.3 alpha x distance)."""


def _richardson_weights(nodes, k):
    """Filon weights (n, N, J) of an odd node row (n, N), Richardson-extrapolated from every other node.

    The linear-interpolation error of a smooth integrand on a smoothly graded
    grid is ~c h^2, so ``(4 W_h - W_2h) / 3`` cancels it (Romberg's step).
    """
    phase = np.exp(-1j * nodes[..., None] * k)                                    # (n, N, J)
    w = 4 * _hat_weights(nodes, k, phase)
    w[:, ::2] -= _hat_weights(nodes[:, ::2], k, phase[:, ::2])
    return w / 3


def _hat_weights(nodes, k, phase):
    """Transforms of the hat functions of a node row: (n, N) nodes, (J,) wavenumbers (1/m) -> (n, N, J).

    ``W[a, j] = int hat_a(u) exp(-i k_j u) du``, hat_a the piecewise-linear
    function that is 1 at node a and 0 at the others, over [u_0, u_N-1];
    ``phase`` is ``exp(-i k u_a)``.
    """
    h = np.diff(nodes, axis=-1)[..., None]                                        # (n, N-1, 1)
    x = h * k
    small = np.abs(x) < 0.05
    xs = np.where(small, 1.0, x)
    c, s = np.cos(xs), np.sin(xs)
    # A(x) = int_0^1 t exp(-i x t) dt; the other end's share is exp(-i x) conj(A(x))
    a = np.where(small, 0.5 - x * x / 8 - 1j * (x / 3 - x ** 3 / 30),
                 ((c + xs * s - 1) + 1j * (xs * c - s)) / (xs * xs)) * h
    w = np.zeros(nodes.shape + (len(k),), np.complex128)
    w[..., :-1, :] = phase[..., 1:, :] * np.conj(a)                               # node a, segment to its right
    w[..., 1:, :] += phase[..., :-1, :] * a                                       # node a + 1, segment to its left
    return w


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _transport(rig, p, normal, wo, positions, area):
    """Geometry of texels (n, 3) toward monitor points (n, m, 3): wi, cos_i, cos_o and the emission factor."""
    d = positions - p[:, None, :]
    r2 = np.einsum("nmk,nmk->nm", d, d)
    wi = d / np.sqrt(r2)[..., None]
    cos_m = -(wi @ rig.normal)
    cos_i = np.einsum("nmk,nk->nm", wi, normal)
    cos_o = (normal * wo).sum(-1)[:, None]
    lit = (cos_m > 0) & (wi[..., 2] > COS_EPS) & (cos_i > COS_EPS) & (cos_o > COS_EPS) & (wo[:, None, 2] > COS_EPS)
    emit = np.where(lit, rig.emission(cos_m) * np.maximum(cos_m, 0) / r2 * area, 0.0)
    return wi, cos_i, cos_o, emit, lit


def _grid_transport(rig, p, normal, wo, u, v):
    """:func:`_transport` on per-texel tensor grids of monitor points (u (n, Nu), v (n, Nv), metres).

    Every dot product with ``d = X - p = (C - p) + u U + v V`` is affine in
    (u, v) (U, V orthonormal, both normal to N), so no (n, m, 3) arrays are
    formed. Returns ``cos_i, cos_o, wi.wo, emit, lit`` flattened to (n, Nu Nv)
    (u major), emit without the area.
    """
    c0 = np.asarray(rig.monitor_centre) - p                                       # (n, 3)
    mu, mv = np.asarray(rig.monitor_u), np.asarray(rig.monitor_v)
    uu, vv = u[:, :, None], v[:, None, :]

    def dot(a):                                                                   # d . a for a (n, 3) or (3,)
        a = np.broadcast_to(a, c0.shape)
        return ((c0 * a).sum(-1)[:, None, None] + uu * (a @ mu)[:, None, None] + vv * (a @ mv)[:, None, None])

    r2 = ((c0 * c0).sum(-1)[:, None, None] + uu * uu + vv * vv + 2 * uu * (c0 @ mu)[:, None, None]
          + 2 * vv * (c0 @ mv)[:, None, None])
    inv_r = 1 / np.sqrt(r2)
    cos_m = -(c0 @ rig.normal)[:, None, None] * inv_r
    cos_i = dot(normal) * inv_r
    wiwo = dot(wo) * inv_r
    cos_o = (normal * wo).sum(-1)[:, None]
    lit = ((cos_m > 0) & (dot(np.array([0.0, 0.0, 1.0])) * inv_r > COS_EPS) & (cos_i > COS_EPS)
           & (cos_o[:, :, None] > COS_EPS) & (wo[:, 2, None, None] > COS_EPS))
    emit = np.where(lit, rig.emission(cos_m) * np.maximum(cos_m, 0) / r2, 0.0)
    n = len(p)
    return cos_i.reshape(n, -1), cos_o, wiwo.reshape(n, -1), emit.reshape(n, -1), lit.reshape(n, -1)


def _ggx_terms(wiwo, cos_i, cos_o, alpha):
    """Isotropic GGX: (1 - w5) K and w5 K times cos_i, per (texel, point) (the renderer's formulas).

    ``wiwo`` is wi . wo, ``cos_i`` and ``cos_o`` the cosines with the normal (n, m); ``alpha`` (n,).
    """
    hlen = np.sqrt(np.maximum(2 + 2 * wiwo, 1e-300))
    cos_h = (cos_i + cos_o) / hlen
    dot_ih = np.clip((1 + wiwo) / hlen, 0.0, 1.0)
    a2 = (alpha * alpha)[:, None]
    q = cos_h * cos_h * (a2 - 1) + 1
    d = a2 / (np.pi * q * q)
    ci, co = np.maximum(cos_i, COS_EPS), np.maximum(cos_o, COS_EPS)
    lam_i = 0.5 * (np.sqrt(1 + a2 * (1 - ci * ci) / (ci * ci)) - 1)
    lam_o = 0.5 * (np.sqrt(1 + a2 * (1 - co * co) / (co * co)) - 1)
    k = d / (1 + lam_i + lam_o) / (4 * ci * co)
    w5 = (1 - dot_ih) ** 5
    spec = k * ci
    return spec * (1 - w5), spec * w5


def _brdf_terms(material, sub, wi, wo, cos_i, alpha):
    """Generic path: full f_r cos_i per channel (n, m, 3) from :func:`server.material.brdf`."""
    m = cos_i.shape[1]
    maps = {}
    for name, v in sub.items():
        tiled_map = np.repeat(v[:, None, :], m, axis=1)
        maps[name] = tiled_map[..., 0] if v.shape[1] == 1 else tiled_map
    tiled = material.replace(**maps, metadata=dict(material.metadata))
    f = brdf(tiled, wi, np.broadcast_to(wo[:, None, :], wi.shape), dtype=np.float64)
    return f * np.maximum(cos_i, 0)[..., None]


def _integrate(material, sub, p, normal, alpha, rig, nodes, freq, fast):
    """Measurements (n, J, 3) of texels ``p`` (n, 3) on their graded node grids ``nodes``."""
    n = len(p)
    u, v = nodes                                                                  # (n, Nu), (n, Nv)
    nu, nv = u.shape[1], v.shape[1]
    wo = _unit(np.asarray(rig.eye) - p)
    sigma = rig.window_sigma / rig.scale                                          # window, metres
    window = (np.exp(-0.5 * (u / sigma[0]) ** 2)[:, :, None] * np.exp(-0.5 * (v / sigma[1]) ** 2)[:, None, :])
    if fast:
        cos_i, cos_o, wiwo, emit, lit = _grid_transport(rig, p, normal, wo, u, v)
        emit = emit * window.reshape(n, -1)
        s1, s2 = _ggx_terms(wiwo, cos_i, cos_o, alpha)
        terms = np.stack([np.where(lit, cos_i, 0.0) / np.pi, s1, s2], 1) * emit[:, None]   # (n, 3, m)
    else:
        uu = np.broadcast_to(u[:, :, None], (n, nu, nv)).reshape(n, -1, 1)
        vv = np.broadcast_to(v[:, None, :], (n, nu, nv)).reshape(n, -1, 1)
        positions = np.asarray(rig.monitor_centre) + uu * np.asarray(rig.monitor_u) + vv * np.asarray(rig.monitor_v)
        wi, cos_i, cos_o, emit, lit = _transport(rig, p, normal, wo, positions, 1.0)
        emit = emit * window.reshape(n, -1)
        terms = np.moveaxis(_brdf_terms(material, sub, wi, wo, cos_i, alpha) * emit[..., None], 2, 1)
    k = rig.scale * freq                                                          # (J, 2) wavenumbers (1/m)
    w1, w2 = _richardson_weights(u, k[:, 0]), _richardson_weights(v, k[:, 1])     # (n, Nu, J), (n, Nv, J)
    # the sum over v as real float32 matrix products, one per texel (float32 is ~1e-6 relative here)
    g = terms.reshape(n, -1, nv).astype(np.float32)                               # (n, C Nu, Nv)
    w2_real = np.concatenate([w2.real, w2.imag], -1).astype(np.float32)           # (n, Nv, 2J)
    q = (g @ w2_real).reshape(n, -1, nu, 2, len(k)).astype(np.float64)
    y = np.einsum("ncaj,naj->njc", q[..., 0, :] + 1j * q[..., 1, :], w1)         # (n, J, C)
    if fast:
        rho_d, f0 = sub["diffuse"].astype(np.float64), sub["specular"].astype(np.float64)
        return rho_d[:, None, :] * y[..., :1] + f0[:, None, :] * y[..., 1:2] + y[..., 2:3]
    return y
