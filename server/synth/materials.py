"""Procedural stationary materials with ground-truth GGX maps.

Every family is a function ``family(shape, *, rng=None, **params) -> SVBRDF``
listed in :data:`MATERIALS`. Conventions, stated once here:

- ``shape`` is (rows, cols). Lengths (``feature_px`` and the other ``*_px``
  parameters) and heights are in pixels (texel widths): a height step of 1
  over one texel is a 45 degree slope.
- ``feature_px`` is each family's main texture scale (bump size, cell size,
  thread pitch, scratch length, tile pitch, ring spacing, stroke width); the
  defaults put several repetitions into a 192 x 192 tile.
- Colours are linear RGB triples in [0, 1]. Angles are in degrees,
  counter-clockwise from world +x (image right) toward world +y (image up).
- Normals come from a height field through :func:`height_to_normal` (so they
  are integrable); ``metadata["height_px_std"]`` records the height field's
  standard deviation (pixels).
- Anisotropy (glTF KHR_materials_anisotropy, see :mod:`server.material.svbrdf`)
  raises the roughness along the tangent. Grooves and fibres running along a
  direction spread the micro-normals *across* it, so the tangent of brushed
  metal and of threads is perpendicular to the brushing or fibre direction and
  the highlight streaks across the grooves, as on real brushed metal or hair.
  Rotations are wrapped into [0, pi).
- Statistics are stationary: every random field is periodic over the map
  (FFT-filtered noise, periodic Voronoi); regular lattices (tiles, weave) are
  periodic with their pitch.
- Randomness comes only from ``rng`` (a Generator or an int seed); the same
  seed gives bit-identical maps. Maps are float32; metadata records
  ``family``, the full ``params`` and ``seed`` (None when a Generator was passed).

Examples
--------
>>> m = MATERIALS["leather"]((48, 64), rng=3)
>>> m.shape, m.diffuse.dtype, m.metadata["family"], m.metadata["seed"]
((48, 64), dtype('float32'), 'leather', 3)
"""

from __future__ import annotations

import functools
import inspect

import numpy as np

from server.material.microfacet import MIN_ROUGHNESS
from server.material.svbrdf import SVBRDF
from server.synth._noise import (as_generator, disk_kernel, fbm_noise, gaussian_noise, height_to_normal,
                                 impulses, line_kernel, periodic_convolve, periodic_warp, smoothstep, voronoi)


def _family(func):
    """Validate ``shape`` and ``rng``, run a family and record its provenance in the metadata."""
    signature = inspect.signature(func)

    @functools.wraps(func)
    def wrapper(shape, *, rng=None, **params):
        shape = _check_shape(shape)
        bound = signature.bind(shape, rng=None, **params)
        bound.apply_defaults()
        values = {k: v for k, v in bound.arguments.items() if k not in ("shape", "rng")}
        seed = int(rng) if isinstance(rng, (int, np.integer)) else None
        material = func(shape, rng=as_generator(rng), **values)
        material.metadata.update(family=func.__name__, params=_jsonable(values), seed=seed)
        return material

    return wrapper


def _check_shape(shape):
    try:
        rows, cols = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be (rows, cols), got {shape!r}") from None
    if rows < 2 or cols < 2:
        raise ValueError(f"shape must be at least (2, 2), got {shape!r}")
    return rows, cols


def _jsonable(values):
    """Parameters as JSON-ready Python values (sequences become lists of floats)."""
    def plain(v):
        if isinstance(v, (tuple, list, np.ndarray)):
            return [plain(x) for x in v]
        return v.item() if isinstance(v, np.generic) else v
    return {k: plain(v) for k, v in values.items()}


def _positive(name, value):
    if not value > 0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return float(value)


def _non_negative(name, value):
    if not value >= 0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return float(value)


def _unit(name, value):
    if not 0 <= value <= 1:
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return float(value)


def _rgb(name, value):
    arr = np.broadcast_to(np.asarray(value, np.float64), (3,))
    if not np.all((arr >= 0) & (arr <= 1)):
        raise ValueError(f"{name} must be a linear RGB triple in [0, 1], got {value!r}")
    return arr


def _choice(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def _build(height, diffuse, specular, roughness, anisotropy=None, rotation=None):
    """Clip to the valid ranges and assemble a float32 SVBRDF from a height field (pixels)."""
    shape = height.shape
    spec = np.broadcast_to(specular, shape + (3,))
    aniso = None if anisotropy is None else np.clip(np.broadcast_to(anisotropy, shape), 0.0, 1.0)
    rot = None if rotation is None else np.mod(np.broadcast_to(rotation, shape), np.pi)
    return SVBRDF(diffuse=np.clip(diffuse, 0.0, 1.0), specular=np.clip(spec, 0.0, 1.0),
                  roughness=np.clip(roughness, MIN_ROUGHNESS, 1.0), normal=height_to_normal(height),
                  anisotropy=aniso, anisotropy_rotation=rot,
                  metadata={"height_px_std": float(np.std(height))})


@_family
def bumpy_plastic(shape, *, rng=None, feature_px=24.0, bump_height=0.6, octaves=3,
                  color=(0.55, 0.06, 0.04), color_variation=0.12, roughness=0.4,
                  roughness_variation=0.05, specular=0.04, mottle_scale=1.0 / 3.0, roughness_scale=0.5):
    """Coloured dielectric with a fractal bump field (moulded or textured plastic, or rough plaster).

    With a rough, pale, nearly uniform albedo and bumps of a few pixels
    (the benchmark's ``plaster_fine_bumps``) the relief shows under the flash
    and little under the diffuse guide light: it must come from the shading.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the maps.
    rng : Generator or int, optional
    feature_px : float
        Size of the largest bumps (pixels); finer octaves halve it.
    bump_height : float
        Standard deviation of the height field (pixels).
    octaves : int
        Number of fBm octaves (1 gives smooth blobs only).
    color : (3,) float
        Mean linear diffuse albedo.
    color_variation : float
        Relative standard deviation of the albedo (mottling).
    roughness, roughness_variation : float
        Mean and standard deviation of the perceptual roughness.
    specular : float
        F0 (grey); 0.04 is typical of plastics (IOR 1.5).
    mottle_scale, roughness_scale : float
        Feature sizes of the albedo mottling and of the roughness variation,
        in units of ``feature_px``.

    Returns
    -------
    SVBRDF
    """
    feature = _positive("feature_px", feature_px)
    if int(octaves) < 1:
        raise ValueError(f"octaves must be >= 1, got {octaves!r}")
    color = _rgb("color", color)
    height = _non_negative("bump_height", bump_height) * fbm_noise(shape, feature, rng, octaves=int(octaves))
    mottle = gaussian_noise(shape, _positive("mottle_scale", mottle_scale) * feature, rng)
    diffuse = color * (1.0 + _non_negative("color_variation", color_variation) * mottle)[..., None]
    rough = _unit("roughness", roughness) + roughness_variation * gaussian_noise(
        shape, _positive("roughness_scale", roughness_scale) * feature, rng)
    return _build(height, diffuse, _unit("specular", specular), rough)


@_family
def leather(shape, *, rng=None, feature_px=16.0, crease_depth=1.2, crease_width_px=2.5,
            pore_depth=0.15, color=(0.30, 0.13, 0.05), crease_darkening=0.45, mottling=0.12,
            roughness=0.45, crease_roughness=0.75, specular=0.04):
    """Grained leather: Voronoi cells separated by creases, fine pores, satin finish.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Mean cell diameter (pixels).
    crease_depth : float
        Depth of the creases between cells (pixels).
    crease_width_px : float
        Decay length of the crease profile ``exp(-d / w)``, d the distance
        difference to the two nearest cell sites (pixels).
    pore_depth : float
        Standard deviation of the fine pore relief (pixels).
    color : (3,) float
        Linear albedo of the cell tops.
    crease_darkening : float in [0, 1]
        Albedo loss at the crease bottoms.
    mottling : float
        Relative albedo variation across cells.
    roughness, crease_roughness : float
        Perceptual roughness on the cells and at the crease bottoms.
    specular : float
        F0 (grey).

    Returns
    -------
    SVBRDF
    """
    feature = _positive("feature_px", feature_px)
    width = _positive("crease_width_px", crease_width_px)
    color = _rgb("color", color)
    f1, f2, _ = voronoi(shape, feature, rng)
    edge = np.maximum(f2 - f1 + 0.6 * gaussian_noise(shape, 1.5, rng), 0.0)
    crease = np.exp(-edge / width)
    swell = gaussian_noise(shape, feature / 2.0, rng)
    height = (-_non_negative("crease_depth", crease_depth) * (crease - 0.15 * swell)
              + _non_negative("pore_depth", pore_depth) * gaussian_noise(shape, 0.7, rng))
    shade = (1.0 - _unit("crease_darkening", crease_darkening) * crease) * (1.0 + mottling * swell)
    rough = (_unit("roughness", roughness) + (_unit("crease_roughness", crease_roughness) - roughness) * crease
             + 0.03 * gaussian_noise(shape, 2.0, rng))
    return _build(height, color * shade[..., None], _unit("specular", specular), rough)


@_family
def woven_fabric(shape, *, rng=None, feature_px=8.0, weave="plain", warp_color=(0.06, 0.10, 0.32),
                 weft_color=(0.50, 0.50, 0.46), thread_height=1.5, gap=0.15, twist_depth=0.2,
                 fibre_depth=0.12, irregularity=0.08, roughness=0.6, anisotropy=0.6, specular=0.04):
    """Woven cloth: warp threads along image columns, weft along rows, with fibre sheen.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Thread pitch (pixels): centre-to-centre distance of neighbouring threads.
    weave : {"plain", "twill"}
        Plain weave (over one, under one) or 2/2 twill (diagonal ribs).
    warp_color, weft_color : (3,) float
        Linear albedo of the vertical (warp) and horizontal (weft) threads;
        the defaults are denim.
    thread_height : float
        Thread thickness (pixels); sets the weave relief.
    gap : float in [0, 1)
        Fraction of the pitch left open between neighbouring threads.
    twist_depth : float
        Relief of the ply twist, diagonal ridges across each thread (pixels).
    fibre_depth : float
        Relief of the fibre streaks along each thread (pixels).
    irregularity : float
        Standard deviation of the smooth wander of thread positions, in pitches.
    roughness : float
        Perceptual roughness (base alpha of the anisotropic lobe).
    anisotropy : float in [0, 1]
        Anisotropy strength on the threads (0 in the gaps); the tangent is
        across the fibres: rotation 0 on warp threads, pi/2 on weft threads.
    specular : float
        F0 (grey).

    Returns
    -------
    SVBRDF
    """
    pitch = _positive("feature_px", feature_px)
    _choice("weave", weave, ("plain", "twill"))
    if not 0 <= gap < 1:
        raise ValueError(f"gap must be in [0, 1), got {gap!r}")
    warp_color, weft_color = _rgb("warp_color", warp_color), _rgb("weft_color", weft_color)
    thick = _non_negative("thread_height", thread_height)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    u = cols / pitch + irregularity * gaussian_noise(shape, 2.0 * pitch, rng)   # across warp threads
    v = rows / pitch + irregularity * gaussian_noise(shape, 2.0 * pitch, rng)   # across weft threads
    period = 2 if weave == "plain" else 4

    def warp_over(i, j):
        return np.where(np.mod(i + j, period) < period // 2, 1.0, -1.0)

    def along(coord, other_index, state):
        """Over/under height along a thread, smoothly between crossings (-1 .. 1)."""
        t = coord - 0.5
        k = np.floor(t)
        w = smoothstep(0.0, 1.0, t - k)
        return state(other_index, k) * (1.0 - w) + state(other_index, k + 1) * w

    def profile(coord):
        """Round cross-section of a thread (0 at its edges, 1 on its axis; NaN in the gap)."""
        x = (coord - np.floor(coord) - 0.5) / ((1.0 - gap) / 2.0)
        return np.where(np.abs(x) <= 1.0, np.sqrt(np.clip(1.0 - x**2, 0.0, 1.0)), np.nan)

    i, j = np.floor(u), np.floor(v)
    warp_prof, weft_prof = profile(u), profile(v)
    warp_state = along(v, i, warp_over)
    weft_state = along(u, j, lambda a, b: -warp_over(b, a))
    tilt = np.tan(np.radians(30.0))
    warp_twist = 0.5 + 0.5 * np.cos(2.0 * np.pi * (2.0 * v + 2.0 * tilt * u))
    weft_twist = 0.5 + 0.5 * np.cos(2.0 * np.pi * (2.0 * u - 2.0 * tilt * v))
    warp_fibre = gaussian_noise(shape, 1.5 * pitch, rng, sigma_across_px=0.6, angle=np.pi / 2)
    weft_fibre = gaussian_noise(shape, 1.5 * pitch, rng, sigma_across_px=0.6, angle=0.0)
    warp_z = thick * (0.35 * warp_state + 0.5 * warp_prof) + twist_depth * warp_twist + fibre_depth * warp_fibre
    weft_z = thick * (0.35 * weft_state + 0.5 * weft_prof) + twist_depth * weft_twist + fibre_depth * weft_fibre
    floor = -0.6 * thick
    warp_z, weft_z = np.nan_to_num(warp_z, nan=floor - 1.0), np.nan_to_num(weft_z, nan=floor - 1.0)
    on_warp = warp_z >= weft_z
    height = np.maximum(np.maximum(warp_z, weft_z), floor)
    on_thread = height > floor
    prof = np.nan_to_num(np.where(on_warp, warp_prof, weft_prof), nan=0.0)
    fibre = np.where(on_warp, warp_fibre, weft_fibre)
    color = np.where(on_warp[..., None], warp_color, weft_color)
    shade = np.where(on_thread, (0.55 + 0.45 * prof) * (1.0 + 0.08 * fibre), 0.3)
    rough = _unit("roughness", roughness) + 0.03 * fibre
    strength = np.where(on_thread, _unit("anisotropy", anisotropy), 0.0)
    rotation = np.where(on_warp, 0.0, np.pi / 2)
    return _build(height, color * shade[..., None], _unit("specular", specular), rough, strength, rotation)


@_family
def brushed_metal(shape, *, rng=None, feature_px=48.0, brushing_deg=0.0, f0=(0.91, 0.92, 0.92),
                  diffuse=0.01, roughness=0.3, roughness_variation=0.04, anisotropy=0.85,
                  groove_depth=0.12, streak_px=160.0, scratch_density=1e-3, scratch_depth=0.05,
                  scratch_width_px=1.0):
    """Brushed metal: fine grooves along the brushing direction plus random scratches.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Mean scratch length (pixels); lengths spread over 0.5..1.5 times it.
    brushing_deg : float
        Brushing direction (degrees from image right, counter-clockwise).
    f0 : (3,) float
        Specular colour (aluminium by default; gold ~ (1.0, 0.71, 0.29),
        copper ~ (0.95, 0.64, 0.54), steel ~ (0.56, 0.57, 0.58)).
    diffuse : float
        Residual diffuse albedo, times ``f0`` (metals have ~none).
    roughness, roughness_variation : float
        Base perceptual roughness (along the grooves) and its streaky variation.
    anisotropy : float in [0, 1]
        Anisotropy strength; the tangent (rougher direction) is across the grooves.
    groove_depth : float
        Relief of the brushing grooves (pixels).
    streak_px : float
        Length over which a groove stays correlated (pixels).
    scratch_density : float
        Expected scratches per pixel (1e-3 is ~37 per 192 x 192 tile).
    scratch_depth : float
        Mean depth of a scratch (pixels); depths are exponentially distributed.
    scratch_width_px : float
        Half-width of a scratch's V profile (pixels).

    Returns
    -------
    SVBRDF
    """
    length = _positive("feature_px", feature_px)
    theta = np.radians(brushing_deg)
    f0 = _rgb("f0", f0)
    streak = _positive("streak_px", streak_px)
    grooves = (gaussian_noise(shape, streak / 4.0, rng, sigma_across_px=0.6, angle=theta)
               + 0.5 * gaussian_noise(shape, streak / 2.0, rng, sigma_across_px=2.5, angle=theta))
    bins = 12
    width = _positive("scratch_width_px", scratch_width_px)
    density = _non_negative("scratch_density", scratch_density) / bins
    scratches = np.zeros(shape)
    for k, angle in enumerate(rng.uniform(0.0, np.pi, bins)):
        seeds = impulses(shape, density, rng) * rng.exponential(1.0, shape)   # many faint, few deep
        scratches += periodic_convolve(seeds, line_kernel(length * (0.5 + k / bins), width, angle))
    scratches = np.clip(scratches, 0.0, 3.0)
    height = (_non_negative("groove_depth", groove_depth) * grooves
              - _non_negative("scratch_depth", scratch_depth) * scratches)
    rough = (_unit("roughness", roughness)
             + roughness_variation * gaussian_noise(shape, streak / 4.0, rng, sigma_across_px=1.5, angle=theta)
             + 0.04 * np.minimum(scratches, 1.0))
    strength = _unit("anisotropy", anisotropy) * (1.0 - 0.25 * np.minimum(scratches, 1.0))
    diffuse_map = np.broadcast_to(_unit("diffuse", diffuse) * f0, shape + (3,))
    return _build(height, diffuse_map, f0, rough, strength, theta + np.pi / 2)


@_family
def ceramic_tiles(shape, *, rng=None, feature_px=64.0, grout_px=4.0, bond="grid",
                  color=(0.70, 0.66, 0.58), color_variation=0.06, grout_color=(0.30, 0.29, 0.27),
                  step_height=2.0, bevel_px=3.0, waviness=0.3, tilt=0.01, roughness=0.12,
                  grout_roughness=0.85, specular=0.04):
    """Glazed ceramic tiles in a grout grid: glossy slightly uneven tiles, rough recessed grout.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Tile pitch, tile plus one grout line (pixels).
    grout_px : float
        Grout line width (pixels).
    bond : {"grid", "running"}
        Aligned grid or running bond (rows offset by half a tile).
    color : (3,) float
        Mean linear albedo of the glaze.
    color_variation : float
        Relative standard deviation of the per-tile albedo (batch variation).
    grout_color : (3,) float
        Linear albedo of the grout.
    step_height : float
        Height of the tile surface above the grout (pixels).
    bevel_px : float
        Width of the rounded tile edge (pixels).
    waviness : float
        Standard deviation of the glaze undulation (pixels).
    tilt : float
        Standard deviation of each tile's planar slope (height per pixel).
    roughness, grout_roughness : float
        Perceptual roughness of glaze and grout.
    specular : float
        F0 of the glaze and grout (grey).

    Returns
    -------
    SVBRDF
    """
    pitch = _positive("feature_px", feature_px)
    grout = _non_negative("grout_px", grout_px)
    if grout >= pitch:
        raise ValueError(f"grout_px must be smaller than feature_px, got {grout_px!r} >= {feature_px!r}")
    _choice("bond", bond, ("grid", "running"))
    color, grout_color = _rgb("color", color), _rgb("grout_color", grout_color)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    tr = np.floor(rows / pitch)
    shift = (np.mod(tr, 2) * 0.5 * pitch) if bond == "running" else 0.0
    tc = np.floor((cols + shift) / pitch)
    local_r = rows - tr * pitch - (pitch - 1) / 2.0
    local_c = cols + shift - tc * pitch - (pitch - 1) / 2.0
    inset = (pitch - grout) / 2.0 - np.maximum(np.abs(local_r), np.abs(local_c))
    plateau = smoothstep(0.0, max(_non_negative("bevel_px", bevel_px), 1e-6), inset)
    n_r, n_c = int(tr.max()) + 1, int(tc.max()) + 1
    tile_id = (tr.astype(int), tc.astype(int))
    shade = 1.0 + color_variation * rng.standard_normal((n_r, n_c))
    hue = 1.0 + 0.3 * color_variation * rng.standard_normal((n_r, n_c, 3))
    slopes = tilt * rng.standard_normal((2, n_r, n_c))
    tile_color = color * (shade[..., None] * hue)[tile_id]
    glaze = _non_negative("waviness", waviness) * gaussian_noise(shape, pitch / 3.0, rng)
    plane = slopes[0][tile_id] * local_c - slopes[1][tile_id] * local_r
    sand = gaussian_noise(shape, 0.8, rng)
    height = plateau * (_non_negative("step_height", step_height) + glaze + plane) + 0.15 * sand * (1.0 - plateau)
    grout_albedo = grout_color * (1.0 + 0.15 * sand)[..., None]
    diffuse = tile_color * plateau[..., None] + grout_albedo * (1.0 - plateau[..., None])
    rough = (_unit("roughness", roughness) * plateau
             + _unit("grout_roughness", grout_roughness) * (1.0 - plateau))
    return _build(height, diffuse, _unit("specular", specular), rough)


@_family
def wood_grain(shape, *, rng=None, feature_px=24.0, grain_deg=0.0, ring_warp=0.5,
               earlywood=(0.60, 0.38, 0.20), latewood=(0.33, 0.17, 0.07), fibre_contrast=0.12,
               pore_density=2e-3, relief=0.1, fibre_depth=0.06, roughness=0.2,
               roughness_variation=0.03, specular=0.045):
    """Varnished flat-sawn wood: warped growth rings, fibres and pores along the grain.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Mean spacing of the growth rings across the grain (pixels).
    grain_deg : float
        Grain direction (degrees from image right, counter-clockwise).
    ring_warp : float
        Standard deviation of the ring displacement, in ring spacings
        (0 gives straight, evenly spaced rings).
    earlywood, latewood : (3,) float
        Linear albedo of the light and dark parts of a ring.
    fibre_contrast : float
        Relative albedo variation of the fibre streaks.
    pore_density : float
        Expected pores (short dark grooves along the grain) per pixel.
    relief : float
        Height of the latewood bands above the earlywood (pixels).
    fibre_depth : float
        Relief of the fibre streaks (pixels).
    roughness, roughness_variation : float
        Perceptual roughness of the varnish and its variation.
    specular : float
        F0 of the varnish (grey).

    Returns
    -------
    SVBRDF
    """
    spacing = _positive("feature_px", feature_px)
    theta = np.radians(grain_deg)
    early, late = _rgb("earlywood", earlywood), _rgb("latewood", latewood)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    across = -cols * np.sin(theta) - rows * np.cos(theta)   # world (x, y) = (col, -row)
    warp = _non_negative("ring_warp", ring_warp) * spacing * gaussian_noise(
        shape, 6.0 * spacing, rng, sigma_across_px=spacing, angle=theta)
    phase = (across + warp) / spacing
    v = phase - np.floor(phase)
    ring = smoothstep(0.62, 0.82, v) * (1.0 - smoothstep(0.9, 1.0, v))
    fibres = gaussian_noise(shape, 2.0 * spacing, rng, sigma_across_px=0.6, angle=theta)
    seeds = impulses(shape, _non_negative("pore_density", pore_density), rng)
    pores = np.clip(periodic_convolve(seeds, line_kernel(spacing / 2.0, 1.5, theta)), 0.0, 1.0)
    albedo = early + (late - early) * ring[..., None]
    diffuse = albedo * ((1.0 + fibre_contrast * fibres) * (1.0 - 0.35 * pores))[..., None]
    height = _non_negative("relief", relief) * ring + _non_negative("fibre_depth", fibre_depth) * fibres - 0.1 * pores
    rough = (_unit("roughness", roughness) + roughness_variation * gaussian_noise(shape, spacing, rng)
             + 0.15 * pores)
    return _build(height, diffuse, _unit("specular", specular), rough)


@_family
def paint(shape, *, rng=None, feature_px=24.0, stroke_deg=30.0, wander_px=10.0,
          color=(0.10, 0.28, 0.55), color_variation=0.06, ridge_height=0.5, bristle_depth=0.12,
          speckle_density=1.5e-3, speckle_px=1.5, speckle_color=(0.85, 0.83, 0.78),
          roughness=0.35, roughness_variation=0.05, specular=0.04):
    """Brushed semi-gloss paint: oriented stroke ridges, bristle marks and speckles.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Width of a brush stroke ridge (pixels).
    stroke_deg : float
        Mean stroke direction (degrees from image right, counter-clockwise).
    wander_px : float
        Standard deviation of the smooth sideways displacement that bends the
        strokes (pixels); 0 gives straight strokes.
    color : (3,) float
        Linear albedo of the paint.
    color_variation : float
        Relative albedo variation along the strokes (pigment thickness).
    ridge_height : float
        Standard deviation of the stroke ridges (pixels).
    bristle_depth : float
        Standard deviation of the fine bristle grooves (pixels).
    speckle_density : float
        Expected speckles per pixel.
    speckle_px : float
        Speckle radius (pixels).
    speckle_color : (3,) float
        Linear albedo of the speckles.
    roughness, roughness_variation : float
        Perceptual roughness (semi-gloss ~0.3) and its variation.
    specular : float
        F0 (grey).

    Returns
    -------
    SVBRDF
    """
    width = _positive("feature_px", feature_px)
    color, speck_color = _rgb("color", color), _rgb("speckle_color", speckle_color)
    theta = np.radians(stroke_deg)
    ridges = gaussian_noise(shape, 3.0 * width, rng, sigma_across_px=width / 4.0, angle=theta)
    bristles = gaussian_noise(shape, 2.0 * width, rng, sigma_across_px=0.7, angle=theta)
    bend = _non_negative("wander_px", wander_px) * gaussian_noise(shape, 4.0 * width, rng,
                                                                  sigma_across_px=2.0 * width, angle=theta)
    d_row, d_col = -np.cos(theta) * bend, -np.sin(theta) * bend      # across the strokes, world (-sin, cos)
    ridges, bristles = periodic_warp(ridges, d_row, d_col), periodic_warp(bristles, d_row, d_col)
    seeds = impulses(shape, _non_negative("speckle_density", speckle_density), rng)
    speckles = np.clip(periodic_convolve(seeds, disk_kernel(_positive("speckle_px", speckle_px))), 0.0, 1.0)
    height = (_non_negative("ridge_height", ridge_height) * ridges
              + _non_negative("bristle_depth", bristle_depth) * bristles + 0.5 * speckles)
    paint_albedo = color * (1.0 + color_variation * (0.7 * ridges + 0.3 * bristles))[..., None]
    diffuse = paint_albedo * (1.0 - speckles[..., None]) + speck_color * speckles[..., None]
    rough = (_unit("roughness", roughness) + roughness_variation * gaussian_noise(shape, width / 2.0, rng)
             + 0.1 * speckles)
    return _build(height, diffuse, _unit("specular", specular), rough)


def _per_material_list(name, values, count):
    """``values`` as a list of ``count`` entries: a sequence of them, or one scalar for all."""
    if isinstance(values, (int, float, np.number)):
        return [values] * count
    entries = list(values)
    if len(entries) != count:
        raise ValueError(f"{name} must have one entry per material ({count}), got {len(entries)}")
    return entries


def _per_material(name, values, count, check):
    """One checked value per material (:func:`_per_material_list`)."""
    return np.array([check(f"{name}[{k}]", v) for k, v in enumerate(_per_material_list(name, values, count))])


def _layout_sub_period(layout, pattern):
    """A translation shorter than the period that maps ``layout`` onto itself, or None.

    ``layout`` indexes tesserae: squares ``[i, j]`` on a (k, k) grid; scales
    ``[r, c]``, scale c of row r, rows staggered by half a scale, on a
    (2m, m) grid. Translations are in (rows, half-scale columns) for scales.
    """
    rows, cols = layout.shape
    if pattern == "squares":
        for di in range(rows):
            for dj in range(cols):
                if (di or dj) and np.array_equal(np.roll(layout, (-di, -dj), axis=(0, 1)), layout):
                    return di, dj
        return None
    r, c = np.mgrid[0:rows, 0:cols]
    u = 2 * c + r % 2                      # centre column in half scales
    for dv in range(rows):
        for du in range(2 * cols):
            if (du - dv) % 2 or not (du or dv):
                continue
            r2 = (r + dv) % rows
            c2 = ((u + du) % (2 * cols) - r2 % 2) // 2
            if np.array_equal(layout[r2, c2], layout):
                return dv, du
    return None


def _mosaic_layout(layout, pattern, count):
    """The checked layout table (module docstring of :func:`periodic_mosaic`), or the default one."""
    if layout is None:
        for k in range(2, 9):               # the smallest reading-order table with no shorter period
            shape = (k, k) if pattern == "squares" else (2 * k, k)
            if shape[0] * shape[1] < count:
                continue
            table = np.arange(shape[0] * shape[1]).reshape(shape) % count
            if _layout_sub_period(table, pattern) is None:
                return table
        raise ValueError(f"no default layout for {count} materials with pattern {pattern!r}; pass layout")
    try:
        table = np.array(layout)
    except ValueError:
        raise ValueError(f"layout must be a rectangular table of material indices, got {layout!r}") from None
    if table.ndim != 2 or table.size == 0 or not np.issubdtype(table.dtype, np.integer):
        raise ValueError(f"layout must be a 2-d table of integer material indices, got {layout!r}")
    rows, cols = table.shape
    if (pattern == "squares" and rows != cols) or (pattern == "scales" and rows != 2 * cols):
        want = "(k, k)" if pattern == "squares" else "(2m, m)"
        raise ValueError(f"layout must have shape {want} for pattern {pattern!r}, got {table.shape}")
    if table.min() < 0 or table.max() >= count or len(np.unique(table)) != count:
        raise ValueError(f"layout must use every material index 0..{count - 1} and no other, got {layout!r}")
    shift = _layout_sub_period(table, pattern)
    if shift is not None:
        raise ValueError(f"layout repeats within the period (shift {shift}), got {layout!r}")
    return table


_SCALE_RADIUS = 0.55
"""Fish-scale radius in scale widths (above 1/2, the covering radius of the staggered rows)."""


def _scale_cells(shape, width):
    """Fish-scale geometry: which scale each texel shows, and where it lies in it.

    Scales are discs of radius :data:`_SCALE_RADIUS` ``width``, ``width`` apart along a row,
    rows ``width / 2`` apart and staggered by half a scale; a row lies on the
    one below it (smaller row index on top), so each scale shows its lower,
    rounded part.

    Returns
    -------
    row, col : (rows, cols) int ndarray
        The shown scale's row and index in its row.
    local_r, local_c : (rows, cols) ndarray
        Texel position relative to the scale's centre (pixels).
    inset : (rows, cols) ndarray
        Distance from the texel to the edge of the shown part (pixels, >= 0).
    """
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    step, radius = width / 2.0, _SCALE_RADIUS * width
    base = np.floor(rows / step).astype(int)
    best = np.full(shape, np.iinfo(int).max)
    own = [np.zeros(shape, int), np.zeros(shape, int), np.zeros(shape), np.zeros(shape)]
    candidates = []
    for dr in range(-2, 3):
        r = base + dr
        offset = np.mod(r, 2) * 0.5
        c = np.floor(cols / width - offset + 0.5).astype(int)   # ties alike in every period
        lr, lc = rows - r * step, cols - (c + offset) * width
        candidates.append((r, c, lr, lc, np.hypot(lr, lc)))
    for r, c, lr, lc, d in candidates:           # smallest row containing the texel wins
        take = (d < radius) & (r < best)
        best = np.where(take, r, best)
        for arr, value in zip(own, (r, c, lr, lc)):
            arr[take] = value[take]
    own_d = np.hypot(own[2], own[3])
    inset = np.minimum(radius - own_d, width / 2.0 - np.abs(own[3]))   # own rim; seam with a row neighbour
    for r, c, lr, lc, d in candidates:           # rims of the scales lying on the shown one
        inset = np.where(r < best, np.minimum(inset, d - radius), inset)
    return own[0], own[1], own[2], own[3], np.maximum(inset, 0.0)


@_family
def periodic_mosaic(shape, *, rng=None, pattern="scales", period_px=48.0, layout=None,
                    diffuse=((0.05, 0.30, 0.28), (0.010, 0.0071, 0.0029), (0.60, 0.60, 0.58)),
                    specular=(0.04, (1.0, 0.71, 0.29), 0.04), roughness=(0.5, 0.2, 0.55), anisotropy=0.0,
                    anisotropy_deg=0.0, grout_px=3.0, grout_color=(0.30, 0.29, 0.27), grout_roughness=0.85,
                    relief=1.0, bevel_px=2.0, tilt=0.01, color_variation=0.05, roughness_variation=0.03):
    """A periodic mosaic of three or more materials: fish scales or square tesserae on grout.

    The pattern repeats every ``period_px`` along rows and columns (the
    layout table is checked to have no shorter period); within a period,
    tesserae are assigned their material by ``layout``. The default materials
    are a teal card, a gold foil (coloured metal, no diffuse) and a pale grey
    card.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
        Seeds the per-tessera variation only; the layout is fixed.
    pattern : {"scales", "squares"}
        Overlapping discs in staggered rows (each scale shows its rounded
        lower part; bevelled where a scale ends or another lies on it), or
        square tesserae in a grid on a recessed grout.
    period_px : float
        The pattern's period along rows and columns (pixels).
    layout : 2-d sequence of int, optional
        Material index of each tessera of one period: (k, k) for squares
        (tessera pitch ``period_px / k``), (2m, m) for scales (m scales per
        row, ``period_px / m`` wide, 2m staggered rows). Default: the material
        indices in reading order, wrapping, on the smallest table without a
        shorter period ((2, 2) and (4, 2) for three materials).
    diffuse : sequence of (3,) float
        Linear diffuse albedo of each material (their number is the count).
    specular : sequence of float or (3,) float
        F0 of each material, grey or RGB (coloured for a metal).
    roughness : sequence of float
        Perceptual roughness of each material.
    anisotropy : float or sequence of float
        Anisotropy strength of each material (0: isotropic; e.g. a brushed foil).
    anisotropy_deg : float
        Tangent direction of the anisotropic materials (degrees from image right).
    grout_px : float
        Grout width between squares (pixels; squares only).
    grout_color : (3,) float
        Linear albedo of the grout (squares only).
    grout_roughness : float
        Perceptual roughness of the grout (F0 0.04; squares only).
    relief : float
        Height of a tessera's plateau above its bevelled rim (pixels).
    bevel_px : float
        Width of the bevel at each tessera's edge (pixels).
    tilt : float
        Standard deviation of each tessera's planar slope (height per pixel).
    color_variation, roughness_variation : float
        Per-tessera relative albedo and absolute roughness variation (standard deviations).

    Returns
    -------
    SVBRDF
        ``metadata["material_fractions"]``: the fraction of texels showing
        each material (the rest, for squares, is grout).
    """
    _choice("pattern", pattern, ("scales", "squares"))
    period = _positive("period_px", period_px)
    count = len(diffuse) if isinstance(diffuse, (list, tuple)) else 0
    if count < 3:
        raise ValueError(f"diffuse must list three or more materials, got {diffuse!r}")
    albedo = np.array([_rgb(f"diffuse[{k}]", v) for k, v in enumerate(diffuse)])
    spec = _per_material("specular", specular, count, _rgb)
    rough = _per_material("roughness", roughness, count, _unit)
    aniso = _per_material("anisotropy", anisotropy, count, _unit)
    table = _mosaic_layout(layout, pattern, count)
    bevel = max(_non_negative("bevel_px", bevel_px), 1e-6)
    grout = _non_negative("grout_px", grout_px)
    grout_color = _rgb("grout_color", grout_color)
    height_step = _non_negative("relief", relief)
    if pattern == "squares":
        pitch = period / table.shape[0]
        if grout >= pitch:
            raise ValueError(f"grout_px must be smaller than the tessera pitch {pitch:g}, got {grout_px!r}")
        rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
        ti, tj = np.floor(rows / pitch).astype(int), np.floor(cols / pitch).astype(int)
        local_r, local_c = rows - (ti + 0.5) * pitch, cols - (tj + 0.5) * pitch
        inset = (pitch - grout) / 2.0 - np.maximum(np.abs(local_r), np.abs(local_c))
        index = table[ti % table.shape[0], tj % table.shape[1]]
        cell_r, cell_c = ti, tj
    else:
        width = period / table.shape[1]
        cell_r, cell_c, local_r, local_c, inset = _scale_cells(shape, width)
        index = table[cell_r % table.shape[0], cell_c % table.shape[1]]
    plateau = smoothstep(0.0, bevel, inset)
    # Per-tessera variation: one draw per tessera, looked up by its (row, col) in the map.
    r0, c0 = cell_r.min(), cell_c.min()
    n_r, n_c = cell_r.max() - r0 + 1, cell_c.max() - c0 + 1
    cell = (cell_r - r0, cell_c - c0)
    shade = (1.0 + _non_negative("color_variation", color_variation) * rng.standard_normal((n_r, n_c)))[cell]
    rough_shift = _non_negative("roughness_variation", roughness_variation) * rng.standard_normal((n_r, n_c))[cell]
    slopes = _non_negative("tilt", tilt) * rng.standard_normal((2, n_r, n_c))
    plane = slopes[0][cell] * local_c - slopes[1][cell] * local_r
    fine = gaussian_noise(shape, 0.8, rng)
    diffuse_map = albedo[index] * shade[..., None]
    spec_map = spec[index]
    rough_map = rough[index] + rough_shift
    aniso_map = aniso[index]
    height = plateau * (height_step + plane)
    if pattern == "squares":
        on_grout = plateau <= 0.0
        mix = plateau[..., None]
        grout_albedo = grout_color * (1.0 + 0.15 * fine)[..., None]
        diffuse_map = diffuse_map * mix + grout_albedo * (1.0 - mix)
        spec_map = spec_map * mix + 0.04 * (1.0 - mix)
        rough_map = rough_map * plateau + _unit("grout_roughness", grout_roughness) * (1.0 - plateau)
        aniso_map = aniso_map * plateau
        height = height + 0.15 * fine * (1.0 - plateau)
        index = np.where(on_grout, -1, index)
    anisotropic = bool(np.any(aniso > 0))
    material = _build(height, diffuse_map, spec_map, rough_map, aniso_map if anisotropic else None,
                      np.full(shape, np.radians(anisotropy_deg)) if anisotropic else None)
    material.metadata["material_fractions"] = [float(np.mean(index == k)) for k in range(count)]
    return material



MATERIALS = {
    "bumpy_plastic": bumpy_plastic,
    "leather": leather,
    "woven_fabric": woven_fabric,
    "brushed_metal": brushed_metal,
    "ceramic_tiles": ceramic_tiles,
    "wood_grain": wood_grain,
    "paint": paint,
    "periodic_mosaic": periodic_mosaic,
}
"""The procedural families, by name."""

_LENGTHS = {
    "bumpy_plastic": ("feature_px", "bump_height"),
    "leather": ("feature_px", "crease_depth", "crease_width_px", "pore_depth"),
    "woven_fabric": ("feature_px", "thread_height", "twist_depth", "fibre_depth"),
    "brushed_metal": ("feature_px", "groove_depth", "streak_px", "scratch_depth", "scratch_width_px"),
    "ceramic_tiles": ("feature_px", "grout_px", "step_height", "bevel_px", "waviness"),
    "wood_grain": ("feature_px", "relief", "fibre_depth"),
    "paint": ("feature_px", "ridge_height", "bristle_depth", "speckle_px"),
    "periodic_mosaic": ("period_px", "grout_px", "relief", "bevel_px"),
}
_DENSITIES = {"brushed_metal": ("scratch_density",), "wood_grain": ("pore_density",),
              "paint": ("speckle_density",)}


def scale_params(name, params, factor):
    """Parameters of family ``name`` for the same material imaged ``factor`` times larger.

    Lengths and heights (pixels) are multiplied by ``factor`` and densities
    (per pixel) divided by ``factor**2``; defaults are filled in for the
    scaled ones. Slopes, colours and roughness are unchanged, so the maps of
    ``fn(shape, **scale_params(name, p, 0.5))`` look like those of
    ``fn(2 * shape, **p)`` downsampled (up to the fixed sub-pixel detail).

    Parameters
    ----------
    name : str
        A key of :data:`MATERIALS`.
    params : dict
        Keyword parameters of that family.
    factor : float
        Positive scale.

    Returns
    -------
    dict
    """
    if name not in MATERIALS:
        raise ValueError(f"name must be one of {tuple(MATERIALS)}, got {name!r}")
    factor = _positive("factor", factor)
    defaults = {k: p.default for k, p in inspect.signature(MATERIALS[name]).parameters.items()}
    out = dict(params)
    for key in _LENGTHS[name]:
        out[key] = float(params.get(key, defaults[key])) * factor
    for key in _DENSITIES.get(name, ()):
        out[key] = float(params.get(key, defaults[key])) / factor**2
    return out
