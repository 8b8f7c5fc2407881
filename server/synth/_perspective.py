"""Perspective photos of a flat periodic sample: texture-space renders warped by the plane's homography.

Conventions, stated once here (the frame is :mod:`server.synth.handheld`'s):

- A map of (S, S) texels of size t covers the square of side ``S t`` centred
  on the origin of the plane z = 0; texel (row, col) sits at
  ``((col - (S - 1) / 2) t, ((S - 1) / 2 - row) t, 0)``. The procedural maps
  are periodic (:mod:`server.synth.materials`), and the sample is that map
  repeated over the whole plane, so a photo sees only sample however wide
  its field of view: texel coordinates outside [0, S) are the same plane's
  further texels, with the maps of ``(row mod S, col mod S)``.
- ``homography`` H (3 x 3) maps texel coordinates (col, row, 1) to photo
  pixel coordinates (x, y, 1) (x = col, y = row of the photo, pixel centres
  at integers). The texture point at texel (c, r) appears at ``H (c, r, 1)``.
- Anti-aliasing: a texel pyramid. Level L has ``n_L = round(S / 2**L)``
  texels a side, of spacing ``s_L = S / n_L`` level-0 texels, and holds the
  box averages of the maps (``cv2.resize`` with ``INTER_AREA``, which tiles
  the period exactly); the averaged normal's shortening widens the GGX lobe
  (Toksvig 2005, :math:`\\alpha'^2 = \\alpha^2 + 2 (1 - |\\bar n|) / |\\bar n|`),
  anisotropy directions are averaged as doubled-angle vectors. Level 0 is the
  truth itself. Each photo pixel takes the level whose spacing matches its
  footprint, the largest singular value of the Jacobian of texel
  coordinates by pixel (trilinear: two levels blended by the fractional
  level of :math:`\\log_2` of that footprint plus a bias of :data:`LOD_BIAS`
  octaves, clamped to the pyramid).
- Per block of :data:`BLOCK_PX` pixels and level, the texels the block's
  pixels need are rendered in texture space (:func:`server.material.render`
  or any ``shade(svbrdf, points)``) at their exact plane positions, then
  warped into the block by the exact homography (``cv2.warpPerspective``,
  bilinear). Where the photo magnifies the texels (level 0) the photo is
  exactly the texture-space render of the truth resampled.
"""

from __future__ import annotations

import cv2
import numpy as np

from server.material.microfacet import MIN_ROUGHNESS
from server.material.svbrdf import SVBRDF

BLOCK_PX = 256
"""Side in pixels of the photo blocks rendered one at a time (bounds the memory)."""
_MIN_LEVEL_TEXELS = 4
"""Smallest side (texels) of the coarsest pyramid level."""
_WINDOW_MARGIN = 2
"""Texels added around a block's footprint, for the bilinear warp."""
LOD_BIAS = 0.5
"""Default octaves by which a pixel's level is coarser than its footprint: about two texels shaded per pixel."""


class MapPyramid:
    """Box-filtered levels of a periodic square SVBRDF, with windows of the periodic plane (module notes).

    Parameters
    ----------
    material : SVBRDF
        Square (S, S) periodic maps, level 0.
    texel_size : float
        World units per level-0 texel.
    """

    def __init__(self, material, texel_size):
        size = material.shape[0]
        self.size, self.texel_size, self.model = size, float(texel_size), material.model
        self.levels, self.spacings = [material.maps()], [1.0]
        n = size
        while round(n / 2) >= _MIN_LEVEL_TEXELS:
            n = round(n / 2)
            self.levels.append(_box_level(material, n))
            self.spacings.append(size / n)
        self.spacings = np.asarray(self.spacings)

    def level_of(self, footprint, bias=LOD_BIAS):
        """Fractional pyramid level (clamped) of a pixel footprint in level-0 texels, ``bias`` octaves coarser."""
        return np.interp(np.log2(np.maximum(footprint, 1e-12)) + bias, np.log2(self.spacings),
                         np.arange(len(self.spacings), dtype=np.float64))

    def window(self, level, row0, col0, rows, cols):
        """The maps and world points of a window of level ``level`` (texel rows/cols may leave [0, n_L)).

        Returns
        -------
        svbrdf : SVBRDF
            (rows, cols) maps, periodic lookups of the level.
        points : (rows, cols, 3) float32 ndarray
            The plane positions of the window's texel centres.
        """
        maps = self.levels[level]
        n = maps["diffuse"].shape[0]
        r = np.arange(row0, row0 + rows)
        c = np.arange(col0, col0 + cols)
        index = np.ix_(r % n, c % n)
        spacing = self.spacings[level]
        half = (self.size - 1) / 2.0
        points = np.zeros((rows, cols, 3), np.float32)
        points[..., 0] = ((spacing * (c + 0.5) - 0.5 - half) * self.texel_size)[None, :]
        points[..., 1] = ((half - (spacing * (r + 0.5) - 0.5)) * self.texel_size)[:, None]
        return SVBRDF(**{k: v[index] for k, v in maps.items()}, model=self.model), points

    def level_to_texel(self, level):
        """The 3 x 3 map of level-``level`` texel coordinates to level-0 texel coordinates."""
        s = self.spacings[level]
        return np.array([[s, 0.0, 0.5 * s - 0.5], [0.0, s, 0.5 * s - 0.5], [0.0, 0.0, 1.0]])


def _box_level(material, n):
    """Box averages of the maps over (S / n)-texel squares, with the Toksvig widening (module notes)."""
    def area(a):
        out = cv2.resize(np.asarray(a, np.float32), (n, n), interpolation=cv2.INTER_AREA)
        return out.reshape((n, n) + np.shape(a)[2:])

    normal = area(material.normal)
    length = np.maximum(np.linalg.norm(normal, axis=-1), 1e-6)
    alpha2 = area(material.roughness.astype(np.float64) ** 4) + 2.0 * (1.0 - np.minimum(length, 1.0)) / length
    maps = {"diffuse": area(material.diffuse), "specular": area(material.specular),
            "roughness": np.clip(alpha2 ** 0.25, MIN_ROUGHNESS, 1.0).astype(np.float32),
            "normal": (normal / length[..., None]).astype(np.float32)}
    if material.is_anisotropic:
        s, phi = material.anisotropy, material.anisotropy_rotation
        vector = area(np.stack([s * np.cos(2 * phi), s * np.sin(2 * phi)], axis=-1))
        maps["anisotropy"] = np.clip(np.linalg.norm(vector, axis=-1), 0.0, 1.0).astype(np.float32)
        maps["anisotropy_rotation"] = np.mod(0.5 * np.arctan2(vector[..., 1], vector[..., 0]), np.pi).astype(np.float32)
    return maps


def pixel_footprint(homography, rows, cols):
    """Texel coordinates seen by the pixels of a block and their footprints.

    Parameters
    ----------
    homography : (3, 3) ndarray
        Texel (col, row, 1) -> pixel (x, y, 1).
    rows, cols : 1-D ndarray
        Pixel rows (y) and columns (x) of the block.

    Returns
    -------
    col, row : (len(rows), len(cols)) float64 ndarray
        Level-0 texel coordinates seen by the pixel centres.
    footprint : (len(rows), len(cols)) float64 ndarray
        Largest singular value of d(col, row) / d(x, y): level-0 texels per pixel along the most minified direction.
    """
    g = np.linalg.inv(homography)
    x, y = cols[None, :].astype(np.float64), rows[:, None].astype(np.float64)
    w = g[2, 0] * x + g[2, 1] * y + g[2, 2]
    u = (g[0, 0] * x + g[0, 1] * y + g[0, 2]) / w
    v = (g[1, 0] * x + g[1, 1] * y + g[1, 2]) / w
    a, b = (g[0, 0] - u * g[2, 0]) / w, (g[0, 1] - u * g[2, 1]) / w
    c, d = (g[1, 0] - v * g[2, 0]) / w, (g[1, 1] - v * g[2, 1]) / w
    total = a * a + b * b + c * c + d * d
    det = a * d - b * c
    return u, v, np.sqrt(0.5 * (total + np.sqrt(np.maximum(total * total - 4.0 * det * det, 0.0))))


def render_perspective(pyramid, homography, size, shade, *, lod_bias=LOD_BIAS):
    """Linear radiance (H, W, 3) float32 of a perspective photo of the periodic sample (module notes).

    Parameters
    ----------
    pyramid : MapPyramid
    homography : (3, 3) ndarray
        Level-0 texel (col, row, 1) -> photo pixel (x, y, 1).
    size : (int, int)
        (width, height) of the photo in pixels.
    shade : callable
        ``shade(svbrdf, points) -> (h, w, 3)`` radiance of a texture-space window toward the photo's eye,
        e.g. ``lambda m, p: render(m, p, eye, light)``.
    lod_bias : float
        Octaves by which each pixel's pyramid level is coarser than its footprint: each extra octave shades
        four times fewer texels and blurs the photo by one more factor of two.

    Returns
    -------
    (H, W, 3) float32 ndarray
    """
    width, height = size
    homography = np.asarray(homography, np.float64)
    out = np.zeros((height, width, 3), np.float32)
    for top in range(0, height, BLOCK_PX):
        for left in range(0, width, BLOCK_PX):
            rows = np.arange(top, min(top + BLOCK_PX, height))
            cols = np.arange(left, min(left + BLOCK_PX, width))
            block = _block(pyramid, homography, rows, cols, shade, lod_bias)
            out[top:top + rows.size, left:left + cols.size] = block
    return out


def _block(pyramid, homography, rows, cols, shade, lod_bias):
    """One block of :func:`render_perspective`: the needed levels' windows, rendered, warped and blended."""
    u, v, footprint = pixel_footprint(homography, rows, cols)
    level = pyramid.level_of(footprint, lod_bias)
    low = np.floor(level).astype(int)
    frac = level - low
    block = np.zeros((rows.size, cols.size, 3), np.float32)
    shift = np.array([[1.0, 0.0, -cols[0]], [0.0, 1.0, -rows[0]], [0.0, 0.0, 1.0]])
    for lev in np.unique(np.concatenate([low.ravel(), low[frac > 0] + 1])):
        weight = np.where(low == lev, 1.0 - frac, 0.0) + np.where(low + 1 == lev, frac, 0.0)
        used = weight > 0
        if not used.any():
            continue
        spacing = pyramid.spacings[lev]
        cl, rl = (u[used] + 0.5) / spacing - 0.5, (v[used] + 0.5) / spacing - 0.5
        col0, row0 = int(np.floor(cl.min())) - _WINDOW_MARGIN, int(np.floor(rl.min())) - _WINDOW_MARGIN
        ncols = int(np.ceil(cl.max())) + _WINDOW_MARGIN + 1 - col0
        nrows = int(np.ceil(rl.max())) + _WINDOW_MARGIN + 1 - row0
        maps, points = pyramid.window(lev, row0, col0, nrows, ncols)
        radiance = np.asarray(shade(maps, points), np.float32)
        origin = np.array([[1.0, 0.0, col0], [0.0, 1.0, row0], [0.0, 0.0, 1.0]])
        warp = shift @ homography @ pyramid.level_to_texel(lev) @ origin
        warped = cv2.warpPerspective(radiance, warp / warp[2, 2], (cols.size, rows.size), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REPLICATE)
        block += (weight[..., None] * warped).astype(np.float32)
    return block
