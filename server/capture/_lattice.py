"""The 2-D lattice of a periodic texture: two basis vectors from the autocorrelation, and the tiles it allows.

Used by the tile methods (``server.oneshot``, ``server.twoshot``) to cut tiles
that hold whole repeats of a periodic texture at any angle: square grids,
rectangular and staggered ones (running bond, fish scale), hexagonal ones.

Conventions: vectors are ``(x, y)`` in pixels of the image measured, x along
the columns (to the right), y along the rows (**down** the image, the
direction of increasing row index; this is the array's convention, not the
world's y-up of docs/conventions.md). A lattice is the set of integer
combinations ``i * v1 + j * v2`` of its basis; a basis is reported reduced
(Lagrange--Gauss: ``v1`` the shortest lattice vector, ``v2`` the shortest
not parallel to it, ``|v1| <= |v2|``, ``v1 . v2 >= 0``, ``v1`` pointing to
``y > 0`` or along ``+x``), so two measurements of one lattice give
comparable bases.

A flash photo's clipped highlight, and the bright unclipped ring round it,
are not texture: leave both out through ``valid``. Typical use::

    lattice = measure_lattice(scale_structure(image), valid)   # None: no 2-D lattice
    cell = supercell(lattice, max_side=side)                    # W x H, both lattice vectors
    tile = square_tile(cell, min_side, max_side)                # S ~ m W ~ n H, with its mismatch
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from ._scale import _autocorrelation, _checked_input, _correlation_length

__all__ = ["Lattice", "Supercell", "SquareTile", "measure_lattice", "reduce_basis", "supercell", "square_tile"]

_BETWEEN = np.array([[0.5, 0.0], [0.0, 0.5], [0.5, 0.5], [0.5, -0.5]])
"""Offsets (in basis coefficients) of the points half-way between lattice points, where a lattice shows no peak."""


@dataclasses.dataclass(frozen=True)
class Lattice:
    """A periodic texture's lattice (see :func:`measure_lattice`).

    Attributes
    ----------
    basis_px : ((float, float), (float, float))
        The reduced basis ``((x1, y1), (x2, y2))``, pixels of the image
        measured; x along the columns, y down the rows.
    strength : float
        How clearly periodic, in [0, 1]: the mean normalised autocorrelation
        at the lattice points checked.
    noise_floor : float
        Robust spread of the autocorrelation's departure from periodicity
        (the same units as ``strength``); the peaks were judged against it.
    """

    basis_px: tuple
    strength: float
    noise_floor: float

    @property
    def cell_area_px(self):
        """Area of one cell, square pixels."""
        (x1, y1), (x2, y2) = self.basis_px
        return abs(x1 * y2 - x2 * y1)

    def as_dict(self):
        """JSON-ready description: ``{"basis_px": [[x1, y1], [x2, y2]], "strength": s}``."""
        return {"basis_px": [[float(v) for v in vector] for vector in self.basis_px],
                "strength": float(self.strength)}

    def scaled(self, factor):
        """The same lattice in pixels of a copy resized by ``factor`` (lengths measured on it times ``factor``)."""
        basis = np.asarray(self.basis_px, np.float64) * float(factor)
        return dataclasses.replace(self, basis_px=_as_tuple(basis))


@dataclasses.dataclass(frozen=True)
class Supercell:
    """The smallest axis-aligned rectangle whose sides are lattice vectors (see :func:`supercell`).

    Attributes
    ----------
    width_px, height_px : float
        Sides W (along the columns) and H (along the rows), pixels.
    width_coefficients, height_coefficients : (int, int)
        Integers ``(i, j)`` with ``i * v1 + j * v2`` close to ``(W, 0)``,
        resp. ``(0, H)``.
    mismatch : float
        The larger of the two relative departures ``|i v1 + j v2 - side| / side``.
    """

    width_px: float
    height_px: float
    width_coefficients: tuple
    height_coefficients: tuple
    mismatch: float


@dataclasses.dataclass(frozen=True)
class SquareTile:
    """A square side holding whole supercells (see :func:`square_tile`).

    Attributes
    ----------
    side_px : float
        The side S, pixels.
    counts : (int, int)
        ``(m, n)``: S is about ``m`` supercell widths and ``n`` heights.
    mismatch : float
        ``|m W - n H| / S``: relative error of the worse of the two.
    """

    side_px: float
    counts: tuple
    mismatch: float


def _as_tuple(basis):
    return tuple(tuple(float(v) for v in vector) for vector in basis)


def reduce_basis(basis):
    """Lagrange--Gauss reduction of a 2-D lattice basis to its shortest pair.

    Parameters
    ----------
    basis : (2, 2) array_like
        Two independent vectors ``((x1, y1), (x2, y2))``, any units.

    Returns
    -------
    (2, 2) ndarray of float64
        The reduced basis of the same lattice, in the module's orientation
        (``|v1| <= |v2|``, ``v1 . v2 >= 0``, ``v1`` with ``y > 0`` or along ``+x``,
        and so ``v2`` too when the two are within a degree of perpendicular).

    Raises
    ------
    ValueError
        For a basis that is not (2, 2) or whose vectors are parallel.

    Examples
    --------
    >>> reduce_basis([[10, 0], [23, 1]]).tolist()
    [[3.0, 1.0], [-1.0, 3.0]]
    """
    basis = np.array(basis, np.float64)
    if basis.shape != (2, 2):
        raise ValueError(f"basis must be two 2-D vectors, shape (2, 2), got {basis.shape}")
    scale = float(np.abs(basis).max())
    if scale == 0 or abs(np.linalg.det(basis)) < 1e-9 * scale ** 2:
        raise ValueError(f"basis vectors must not be parallel, got {basis.tolist()}")
    u, v = basis
    if u @ u > v @ v:
        u, v = v, u
    while True:
        v = v - np.round((u @ v) / (u @ u)) * u
        if v @ v >= u @ u:
            break
        u, v = v, u
    if abs(u @ u - v @ v) <= 1e-9 * (u @ u) and np.arctan2(v[1], v[0]) % np.pi < np.arctan2(u[1], u[0]) % np.pi:
        u, v = v, u                                   # a tie: v1 the one nearer +x, turning toward +y
    u = u if _upper(u) else -u
    along = u @ v
    if abs(along) <= 0.02 * np.sqrt((u @ u) * (v @ v)):          # within about a degree of perpendicular
        v = v if _upper(v) else -v
    elif along < 0:
        v = -v
    return np.array([u, v])


def _upper(vector):
    """Whether ``vector`` points down the rows (y > 0), or within a degree of ``+x``."""
    x, y = vector
    return y > 0.02 * abs(x) or (abs(y) <= 0.02 * abs(x) and x > 0)


def _lag_block(array, ly, lx):
    """Lags ``-ly..ly`` (rows) by ``-lx..lx`` (cols) of a wrapped-lag array; lag (0, 0) at ``[ly, lx]``."""
    return array[np.ix_(np.r_[-ly:ly + 1] % array.shape[0], np.r_[-lx:lx + 1] % array.shape[1])]


def _peak_near(block, origin, point, radius):
    """Highest value of ``block`` within ``radius`` of lag ``point`` (x, y), sub-pixel: (position, height).

    None when the search disc leaves the block.
    """
    cy, cx = origin[0] + point[1], origin[1] + point[0]
    r = int(np.ceil(radius))
    y0, x0 = int(round(cy)) - r, int(round(cx)) - r
    if y0 < 1 or x0 < 1 or y0 + 2 * r + 2 > block.shape[0] or x0 + 2 * r + 2 > block.shape[1]:
        return None
    window = block[y0:y0 + 2 * r + 1, x0:x0 + 2 * r + 1]
    yy, xx = np.mgrid[y0:y0 + 2 * r + 1, x0:x0 + 2 * r + 1]
    window = np.where((yy - cy) ** 2 + (xx - cx) ** 2 <= radius ** 2, window, -np.inf)
    k = np.unravel_index(int(np.argmax(window)), window.shape)
    py, px = y0 + k[0], x0 + k[1]
    offsets = []
    for neighbours in (block[py - 1:py + 2, px], block[py, px - 1:px + 2]):
        left, mid, right = neighbours
        curvature = left - 2.0 * mid + right
        offsets.append(np.clip(0.5 * (left - right) / curvature, -0.5, 0.5) if curvature < 0 else 0.0)
    position = np.array([px + offsets[1] - origin[1], py + offsets[0] - origin[0]])
    return position, float(block[py, px])


def _first_bases(block, usable, origin, min_radius, min_strength, fraction, count=6):
    """Distinct reduced bases from non-parallel pairs of the ``count`` shortest autocorrelation peaks (x, y).

    Of the local maxima of at least ``min_strength`` and ``fraction`` of the highest.
    """
    ly, lx = origin
    dy, dx = np.mgrid[-ly:ly + 1, -lx:lx + 1]
    peaks = ((block == ndimage.maximum_filter(block, size=5, mode="nearest")) & usable
             & (np.hypot(dx, dy) >= min_radius) & ((dy > 0) | ((dy == 0) & (dx > 0))) & (block >= min_strength))
    if not peaks.any():
        return []
    vectors = np.stack([dx[peaks], dy[peaks]], axis=1).astype(np.float64)
    heights = block[peaks]
    vectors = vectors[heights >= fraction * heights.max()]
    vectors = vectors[np.argsort(np.hypot(*vectors.T), kind="stable")][:count]
    bases = []
    for a in range(len(vectors)):
        for b in range(a + 1, len(vectors)):
            u, v = vectors[a], vectors[b]
            if abs(u[0] * v[1] - u[1] * v[0]) > 0.25 * np.hypot(*u) * np.hypot(*v):
                bases.append(reduce_basis([u, v]))
    return list({tuple(np.round(basis).ravel()): basis for basis in bases}.values())   # one per lattice


def _lattice_points(basis, reach, inside):
    """Coefficients (k, 2) of the lattice points ``i v1 + j v2``, ``|i|, |j| <= reach``, in the half plane, inside."""
    i, j = np.mgrid[-reach:reach + 1, -reach:reach + 1]
    coefficients = np.stack([i.ravel(), j.ravel()], axis=1).astype(np.float64)
    points = coefficients @ basis
    keep = ((points[:, 1] > 0) | ((points[:, 1] == 0) & (points[:, 0] > 0))) & inside(points)
    return coefficients[keep]


def _refine(block, origin, basis, inside, radius_fraction=0.12, reach=3):
    """The basis fitted (weighted least squares, twice) to the sub-pixel peaks found near its lattice points."""
    for _ in range(2):
        coefficients = _lattice_points(basis, reach, inside)
        radius = max(1.5, radius_fraction * np.hypot(*basis[0]))
        found = [(c, _peak_near(block, origin, c @ basis, radius)) for c in coefficients]
        found = [(c, peak) for c, peak in found if peak is not None and peak[1] > 0]
        k = np.array([c for c, _ in found]).reshape(-1, 2)
        if np.linalg.matrix_rank(k) < 2:
            break
        positions = np.array([peak[0] for _, peak in found])
        weights = np.sqrt(np.array([peak[1] for _, peak in found]))[:, None]
        fitted, *_ = np.linalg.lstsq(k * weights, positions * weights, rcond=None)
        basis = reduce_basis(fitted)
    return basis


def _noise_floor(block, weight, origin, basis, min_overlap, step=2):
    """Robust spread of ``rho(d) - rho(d + v)`` over the usable lags, for each basis vector v (the larger).

    Over every ``step``-th lag along each axis (plenty for a spread) resting
    on a quarter of the window's overlap, or a tenth where too few do (a
    long basis, or much masked); infinite where too few lags are left. A
    periodic texture's autocorrelation repeats on its lattice, so the
    difference is noise; for anything else it is as large as rho's own swings.
    """
    ly, lx = origin
    dy, dx = np.mgrid[-ly:ly + 1:step, -lx:lx + 1:step]
    here, here_weight = block[::step, ::step], weight[::step, ::step]
    shifted = [(ndimage.map_coordinates(block, [dy + vy + ly, dx + vx + lx], order=1, mode="constant", cval=np.nan),
                ndimage.map_coordinates(weight, [dy + vy + ly, dx + vx + lx], order=0, mode="constant"))
               for vx, vy in basis]
    for least in (max(min_overlap, 0.25), max(min_overlap, 0.1)):
        keeps = [(here_weight > least) & (overlap > least) & np.isfinite(values) for values, overlap in shifted]
        if min(keep.sum() for keep in keeps) >= 32:
            differences = [(here - values)[keep] for (values, _), keep in zip(shifted, keeps)]
            return float(max(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0) for d in differences))
    return np.inf


def _bilinear(block, origin, points):
    ly, lx = origin
    return ndimage.map_coordinates(block, [points[:, 1] + ly, points[:, 0] + lx], order=1, mode="nearest")


def measure_lattice(structure, valid=None, *, min_repeats=2.0, min_strength=0.15, significance=5.0,
                    min_overlap=0.02):
    """The two basis vectors of a periodic texture, from the 2-D autocorrelation of its structure image.

    Parameters
    ----------
    structure : (H, W) ndarray
        Grey structure image (log luminance less a wide local mean:
        :func:`scale_structure`), at least 16 x 16 pixels.
    valid : (H, W) ndarray of bool, optional
        Pixels with data (False on clipped highlights, say); the others get
        weight 0.
    min_repeats : float
        The lattice must repeat at least this many times along each image
        axis: basis peaks are looked for at lags up to ``W / min_repeats``
        (columns) and ``H / min_repeats`` (rows).
    min_strength : float
        Lowest mean autocorrelation (in [0, 1]) at the lattice points.
    significance : float
        How many noise floors the lattice peaks must stand above zero, and
        above the points half-way between them.
    min_overlap : float
        Lags whose window overlap (relative to lag 0) is below this are not
        used.

    Returns
    -------
    Lattice or None
        The reduced basis in pixels of ``structure``; None for a texture
        with no 2-D lattice (stochastic, 1-D stripes or grain, too coarse
        for ``min_repeats``).

    Raises
    ------
    ValueError
        For a ``structure`` that is not 2-D of at least 16 x 16, a ``valid`` of
        another shape, or one with fewer than 64 valid pixels.

    Notes
    -----
    The autocorrelation :math:`\\rho` is :func:`texture_scale`'s
    (Hann-windowed, ``valid``-weighted, overlap-normalised). Its local maxima
    (5 x 5) beyond the central lobe (the 1/e correlation length), of at
    least ``min_strength`` and half the highest, are candidates (a quarter
    of the highest where these give no lattice: repeats weaker in one
    direction, a glint changing across the frame); every non-parallel pair
    of the six shortest gives a first basis (Lagrange--Gauss reduced). Each
    is refined twice by a weighted least squares fit of ``i v1 + j v2`` to
    the sub-pixel peaks (parabolas through the neighbours) found near the
    lattice points with ``|i|, |j| <= 3``, and replaced (three times at
    most) by the sublattice of index 2 to 4 whose peaks beat the others'
    the most, by ``significance`` of that sublattice's own noise floors (a
    motif repeating in part at a fraction of its period: bricks half-way
    along a course, mosaic tesserae alike in shape but not in material).

    The noise floor :math:`\\sigma` is the robust spread (1.4826 MAD, per
    sample) of :math:`\\rho(\\Delta) - \\rho(\\Delta + v)` over the lags resting
    on a quarter of the window's overlap (a tenth where too few do), the
    larger for the two basis vectors: a periodic texture's autocorrelation
    is periodic, so this is noise (and the drift of a mild perspective),
    while a stochastic texture's is as large as :math:`\\rho` itself. A basis
    passes when the peaks at the lattice points with ``|i|, |j| <= 2`` (at
    least three of them) average at least ``min_strength`` and
    ``significance`` :math:`\\sigma`, none is below :math:`2 \\sigma`, and
    :math:`\\rho` drops between neighbouring lattice points (lag zero
    included): at the midpoints of the lattice edges and cell diagonals it
    is below the lower end's peak by ``significance`` :math:`\\sigma` on
    average and by :math:`2 \\sigma` everywhere. Of each first basis's chain
    of sublattices the coarsest that passes is kept (the period of the
    whole appearance); of those, the finest lattice (within 10 % of the
    smallest cell area) is reported, its strongest measurement.

    Examples
    --------
    >>> rows, cols = np.mgrid[0:192, 0:256]
    >>> dots = np.cos(2 * np.pi * cols / 32.0) + np.cos(2 * np.pi * rows / 24.0)
    >>> [[round(v) for v in vector] for vector in measure_lattice(dots).basis_px]
    [[0, 24], [32, 0]]
    >>> measure_lattice(np.random.default_rng(0).normal(size=(192, 256))) is None
    True
    """
    structure, valid = _checked_input(structure, valid)
    rho, overlap = _autocorrelation(np.where(valid, structure, 0.0), valid.astype(np.float64))
    rows, cols = structure.shape
    ly = min(int(rows / float(min_repeats)), rows - 2)
    lx = min(int(cols / float(min_repeats)), cols - 2)
    origin = (ly, lx)
    block, weight = _lag_block(rho, ly, lx), _lag_block(overlap, ly, lx)
    usable = weight > min_overlap
    block = np.where(usable, block, 0.0)
    central = max(2.0, _correlation_length(rho, min(rows, cols) // 2))

    def inside(points):
        return ((np.abs(points[:, 0]) <= lx - 2) & (np.abs(points[:, 1]) <= ly - 2)
                & (_bilinear(weight, origin, points) > min_overlap))

    tried = set()
    for fraction in (0.5, 0.25):                      # weaker peaks only when the strong ones give no lattice
        bases = _first_bases(block, usable, origin, central, min_strength, fraction)
        keys = [tuple(np.round(basis).ravel()) for basis in bases]
        found = [_verified(block, weight, origin, basis, inside, min_overlap=min_overlap, min_strength=min_strength,
                           significance=significance) for key, basis in zip(keys, bases) if key not in tried]
        found = [lattice for lattice in found if lattice is not None]
        tried.update(keys)
        if found:
            break
    else:
        return None
    smallest = min(lattice.cell_area_px for lattice in found)         # the finest lattice that passes, ...
    return max((lattice for lattice in found if lattice.cell_area_px <= 1.1 * smallest),
               key=lambda lattice: lattice.strength)                   # ... its clearest measurement


def _verified(block, weight, origin, basis, inside, *, min_overlap, min_strength, significance):
    """The coarsest lattice passing the tests of :func:`measure_lattice` on the chain from a first basis; else None.

    The chain: the refined first basis, then each sublattice :func:`_coarser`
    picks (three at most), refined.
    """
    basis = _refine(block, origin, basis, inside)
    passed = None
    for _ in range(4):
        measured = _lattice_heights(block, origin, basis, inside)
        if measured is None:
            break
        floor = _noise_floor(block, weight, origin, basis, min_overlap)
        coefficients, heights = measured
        dips = _dips(block, origin, basis, inside, coefficients, heights)
        strength = float(heights.mean())
        if (strength >= max(min_strength, significance * floor) and heights.min() >= 2.0 * floor
                and len(dips) and dips.mean() >= significance * floor and dips.min() >= 2.0 * floor):
            passed = Lattice(basis_px=_as_tuple(basis), strength=float(np.clip(strength, 0.0, 1.0)),
                             noise_floor=floor)
        coarser = _coarser(block, weight, origin, basis, coefficients, heights, significance, min_overlap)
        if coarser is None:
            break
        basis = _refine(block, origin, coarser, inside)
    return passed


def _dips(block, origin, basis, inside, coefficients, heights):
    """How far rho drops half-way between neighbouring lattice points: the lower end's peak less the midpoint's rho.

    Midpoints of ``c`` and ``c + 2 o`` for lag zero and the measured lattice
    points ``c`` and the offsets ``o`` of ``_BETWEEN`` (lattice edges and
    cell diagonals), where both ends were measured (or one end is lag zero
    and the other was).
    """
    known = {tuple(c): h for c, h in zip(coefficients.astype(int).tolist(), heights)}
    known.update({tuple(-c for c in key): h for key, h in list(known.items())})
    mids, ends = [], []
    for c in np.vstack([np.zeros((1, 2)), coefficients]):
        for offset in _BETWEEN:
            pair = [known.get(tuple(int(v) for v in end)) for end in (c, c + 2 * offset) if np.any(end != 0)]
            if pair and None not in pair:
                mids.append(c + offset)
                ends.append(min(pair))
    if not mids:
        return np.zeros(0)
    mids, ends = np.array(mids) @ basis, np.array(ends)
    keep = inside(mids)
    return ends[keep] - _bilinear(block, origin, mids[keep])


def _lattice_heights(block, origin, basis, inside):
    """Coefficients and autocorrelation peaks of the lattice points ``|i|, |j| <= 2`` (None if fewer than three)."""
    coefficients = _lattice_points(basis, 2, inside)
    radius = max(1.5, 0.06 * np.hypot(*basis[0]))
    peaks = [_peak_near(block, origin, c @ basis, radius) for c in coefficients]
    found = [k for k, peak in enumerate(peaks) if peak is not None]
    if len(found) < 3:
        return None
    return coefficients[found], np.array([peaks[k][1] for k in found])


_SUBLATTICES = tuple(np.array([[a, b], [0, n // a]]) for n in (2, 3, 4) for a in range(1, n + 1) if n % a == 0
                     for b in range(n // a))
"""The sublattices of index 2 to 4, as coefficient matrices in Hermite normal form (rows ``(a, b)``, ``(0, d)``)."""


def _coarser(block, weight, origin, basis, coefficients, heights, significance, min_overlap):
    """The sublattice (index 2 to 4) whose points' peaks beat the others' the most, by ``significance`` floors; or None.

    A first basis may be too fine when part of the motif repeats at a
    fraction of the period (bricks half-way along a course, scales alike in
    shape but not in material): its extra points are weaker. The floor is
    the sublattice's own (:func:`_noise_floor` over every fourth lag): small
    when it is the texture's period, whatever the finer lattice's. The
    sublattices are tried by decreasing gain; the first that clears its floor
    is returned.
    """
    i, j = coefficients.T.astype(np.int64)
    capped = np.minimum(heights, 1.0)                 # past 1 is the noise of a lag resting on little overlap
    gains, matrices = [], []
    for matrix in _SUBLATTICES:
        (a, b), (_, d) = matrix
        on = (i % a == 0) & ((j - (i // a) * b) % d == 0)
        if on.all() or np.linalg.matrix_rank(coefficients[on]) < 2:
            continue
        gains.append(capped[on].mean() - capped[~on].mean())
        matrices.append(matrix)
    for k in np.argsort(gains)[::-1]:
        if gains[k] <= 0:
            break
        sublattice = reduce_basis(matrices[k] @ basis)
        if gains[k] > significance * _noise_floor(block, weight, origin, sublattice, min_overlap, step=4):
            return sublattice
    return None


def supercell(lattice, max_side=None, tolerance=0.03, *, max_coefficient=64):
    """The smallest axis-aligned rectangle whose two sides are lattice vectors, to within ``tolerance``.

    Square and rectangular lattices give their cell; a staggered one (running
    bond, hexagonal) two rows; a skewed or rotated one the smallest
    rectangular super-cell that fits.

    Parameters
    ----------
    lattice : Lattice or (2, 2) array_like
        The lattice, or its basis ``((x1, y1), (x2, y2))`` in pixels.
    max_side : float, optional
        Longest side accepted (pixels); no bound when None (but see
        ``max_coefficient``).
    tolerance : float
        Largest relative departure of a side from a lattice vector
        (``|i v1 + j v2 - (W, 0)| / W``).
    max_coefficient : int
        Largest ``|i|``, ``|j|`` tried.

    Returns
    -------
    Supercell or None
        None when no such rectangle has both sides within ``max_side``.

    Examples
    --------
    >>> bond = supercell([[30, 0], [15, 10]])       # running bond: bricks 30 x 10 px
    >>> bond.width_px, bond.height_px, bond.height_coefficients
    (30.0, 20.0, (1, -1))
    """
    basis = reduce_basis(lattice.basis_px if isinstance(lattice, Lattice) else lattice)
    n = int(max_coefficient)
    i, j = np.mgrid[-n:n + 1, -n:n + 1]
    coefficients = np.stack([i.ravel(), j.ravel()], axis=1)
    points = coefficients @ basis
    length = np.hypot(*points.T)
    limit = np.inf if max_side is None else float(max_side)
    sides = []
    for axis in (0, 1):
        error = np.abs(points[:, 1 - axis]) / np.maximum(length, 1e-12)
        fits = np.flatnonzero((points[:, axis] > 0) & (error <= tolerance) & (points[:, axis] <= limit))
        if len(fits) == 0:
            return None
        best = fits[np.argmin(points[fits, axis])]
        sides.append((float(points[best, axis]), tuple(int(c) for c in coefficients[best]), float(error[best])))
    (width, width_c, width_e), (height, height_c, height_e) = sides
    return Supercell(width_px=width, height_px=height, width_coefficients=width_c, height_coefficients=height_c,
                     mismatch=max(width_e, height_e))


def square_tile(cell, min_side, max_side, tolerance=0.03):
    """The smallest square side between ``min_side`` and ``max_side`` that holds whole supercells both ways.

    Parameters
    ----------
    cell : Supercell
        From :func:`supercell`.
    min_side, max_side : float
        Range of the side, pixels.
    tolerance : float
        Largest relative mismatch ``|m W - n H| / S`` accepted.

    Returns
    -------
    SquareTile or None
        The smallest side within ``tolerance``; when W and H are
        incommensurate in the range (nothing within ``tolerance``), the side
        of least mismatch, with that mismatch: a caller may then cut the
        rectangle ``m W`` by ``n H`` (whole repeats both ways) and resample
        it to a square, a scale change of ``mismatch`` along one axis. None
        when no ``m W`` and ``n H`` both fall in ``[min_side, max_side]``
        (about).

    Raises
    ------
    ValueError
        For ``min_side > max_side`` or a non-positive ``max_side``.

    Examples
    --------
    >>> tile = square_tile(Supercell(30.0, 20.0, (1, 0), (-1, 2), 0.0), 50, 200)
    >>> tile.side_px, tile.counts
    (60.0, (2, 3))
    """
    if not 0 < max_side or min_side > max_side:
        raise ValueError(f"need 0 < min_side <= max_side, got min_side={min_side}, max_side={max_side}")
    width, height = float(cell.width_px), float(cell.height_px)
    m = np.arange(1, int(max_side // width) + 1)
    if len(m) == 0:
        return None
    n = np.maximum(np.round(m * width / height), 1)
    side = 0.5 * (m * width + n * height)
    mismatch = np.abs(m * width - n * height) / side
    keep = (n * height <= max_side) & (side >= min_side)
    if not keep.any():
        return None
    good = np.flatnonzero(keep & (mismatch <= tolerance))
    k = good[0] if len(good) else np.flatnonzero(keep)[np.argmin(mismatch[keep])]
    return SquareTile(side_px=float(side[k]), counts=(int(m[k]), int(n[k])), mismatch=float(mismatch[k]))
