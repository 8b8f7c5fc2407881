"""The ``periodic_mosaic`` family: fish scales or square tesserae of three or more materials.

A layout table assigns each tessera of one period its material; the table is
checked to have no shorter period, so the pattern repeats exactly every
``period_px``. The fish-scale geometry (:func:`_scale_cells`) tells which
overlapping scale each texel shows and where it lies in it.
"""

from __future__ import annotations

import numpy as np

from server.synth._noise import gaussian_noise, smoothstep

from ._family import _build, _choice, _family, _non_negative, _positive, _rgb, _unit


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
    """The checked layout table (``layout`` of :func:`periodic_mosaic`), or the default one."""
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
