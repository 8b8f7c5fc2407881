"""The fit's start: a tile cut from the photo, every material kept, metalness decided per material.

Beyond the paper, which starts from the homogeneous fit plus noise. A Gram
descriptor matches statistics; from noise, a mosaic's minority material (a
gold foil among teal and grey cards) can vanish from the fit, and a regular
motif be replaced by another with the same statistics. The start here is the
photo itself (the tile-from-the-photo answer the fit must beat), its
materials decided one by one:

1. **albedo**: the working photo over the homogeneous fit's rendering, times
   its diffuse albedo (a flash-as-albedo image in the fit's units);
2. **materials**: the colour clusters of that albedo where the fit's lobe is
   under :data:`FAR_LOBE` of its diffuse
   (:func:`server.capture.colour_clusters`);
3. **metals** (:func:`photo_materials`, :func:`coloured_highlight`): in the highlight, a pixel that no
   cluster explains as its albedo (up to :data:`DIELECTRIC_BRIGHTENING` times)
   times the diffuse shading plus a white lobe of at most :data:`DIELECTRIC_F0`
   (relative residual over :data:`DIELECTRIC_RESIDUAL`), and is coloured
   (:data:`METAL_SATURATION`), shows a metal's highlight; its
   colour over the unit lobe is the metal's F0. The metal's texels are the far
   pixels of that hue (a metal far from the highlight shows its own lobe's
   tail), within :data:`METAL_HUE_DEG`, :data:`METAL_CONTRAST` times darker than the F0 and no
   brighter than :data:`METAL_TAIL` times that F0's lobe there;
4. **window**: the tile-sized window of the photo with the least lobe share
   (and no clipped pixel, where one exists), ties to the nearest the highlight;
   for a periodic texture the tile holds whole cells, so the window is one of
   its repeats;
5. **seamless**: unless the tile holds whole lattice cells (periodic as cut),
   the window's periodic component (Moisan's periodic plus smooth
   decomposition), so the tile's wrap-around carries no seam;
6. **maps**: dielectric texels keep their albedo and the grey homogeneous F0;
   metal texels get their cluster's F0 and :data:`METAL_DIFFUSE` of their albedo;
   roughness (and anisotropy) is the homogeneous fit's, the surface flat.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.capture import CLIP_LEVEL, MIN_CLUSTER_SHARE, ColourClusters, clipped_mask, colour_clusters, is_metal, luminance
from server.material import SVBRDF, render

FAR_LOBE = 0.1
"""The materials are clustered where the homogeneous fit's lobe is under this share of its diffuse rendering."""
HIGHLIGHT_LOBE = 0.3
"""The highlight, for the metal test: where the unit lobe is at least this share of its peak (its shoulders, down to
0.1, also find a glossy gold whose core is clipped, but read the brightened slopes of carved, varnished wood as a
metal on real photos)."""
DIELECTRIC_RESIDUAL = 0.15
"""A highlight pixel is a dielectric's when some cluster's albedo plus a white lobe explains it to this (relative) ..."""
DIELECTRIC_BRIGHTENING = 2.5
"""... with the albedo at most this many times the cluster's (the shading of a bump; a metal's highlight is its
own hue many times over its lobe's tail) ..."""
DIELECTRIC_F0 = 0.12
"""... and a white lobe of at most this F0 (the fit's units, in which the brightest albedo is about
:data:`~server.oneshot._homogeneous.ALBEDO_TARGET`: a dielectric's is 0.02-0.08, more at a glossier peak than
the homogeneous roughness makes)."""
METAL_SATURATION = 0.3
"""A highlight pixel no dielectric explains is a metal's when its colour is this saturated (``1 - min / max``):
a grey metal is not told by its colour, and is left to the homogeneous fit ..."""
METAL_F0_SATURATION = 0.4
"""... and a group of such pixels when its median F0 is this saturated (copper 0.43, brass 0.54, gold 0.71)."""
METAL_HUE_DEG = 10.0
"""A metal's F0 and its texels' albedo point within this angle in RGB ..."""
METAL_CONTRAST = 3.0
"""... and its F0 is this many times their albedo (channel means): far from the highlight a metal shows only its
lobe's tail, a coloured dielectric its whole albedo."""
METAL_TAIL = 3.0
"""... and its texels far from the highlight are at most this many times as bright as that F0's lobe makes them
(median): a metal shows only its lobe's tail there, a dielectric with a coloured sheen its diffuse."""
MIN_METAL_PIXELS = 12
"""Least highlight pixels a metal is seen in (and 1 % of the highlight)."""
METAL_DIFFUSE = 0.1
"""A metal texel's starting diffuse, as a share of its albedo (a metal has almost none)."""


@dataclasses.dataclass(frozen=True)
class MaterialChoice:
    """The photo's materials and the start tile cut from it (:func:`start_tile`).

    Attributes
    ----------
    clusters : ColourClusters
        The colour clusters of the photo's albedo (the fit's units).
    metal_f0 : dict
        Cluster index -> RGB F0 of each metal cluster.
    window : (int, int)
        (row, col) of the window of the working photo the start was cut from.
    metal_texels : (S, S) ndarray of bool
        The start tile's texels of a metal cluster.
    """

    clusters: ColourClusters
    metal_f0: dict
    window: tuple
    metal_texels: np.ndarray

    @property
    def has_metal(self):
        return bool(self.metal_f0)

    def as_dict(self, tile_shares=None):
        """JSON-ready: per cluster its colour, photo share, metalness (and F0), and the tile's share if given."""
        rows = []
        for k, entry in enumerate(self.clusters.as_dict()):
            entry = {"rgb": entry["rgb"], "photo_share": entry["share"], "metal": k in self.metal_f0}
            if k in self.metal_f0:
                entry["f0_rgb"] = [round(float(v), 5) for v in self.metal_f0[k]]
            if tile_shares is not None:
                entry["tile_share"] = round(float(tile_shares[k]), 4)
            rows.append(entry)
        return {"clusters": rows, "window": list(self.window)}

    def tile_shares(self, tile):
        """(K,) share of a tile's texels in each cluster: a metal texel (:func:`server.capture.is_metal`, with an
        F0 coloured like a metal's, :data:`METAL_SATURATION`) in the metal cluster of the nearest F0 hue, any other
        in the dielectric cluster of the nearest colour."""
        count = len(self.clusters.shares)
        dielectric = np.array([k for k in range(count) if k not in self.metal_f0], int)
        diffuse, specular = np.asarray(tile.diffuse, np.float64), np.asarray(tile.specular, np.float64)
        labels = np.zeros(diffuse.shape[:2], int)
        if len(dielectric):
            own = ColourClusters(self.clusters.centres[dielectric], self.clusters.shares[dielectric],
                                 self.clusters.floor)
            labels = dielectric[own.assign(diffuse)]
        if self.metal_f0:
            metals = np.array(list(self.metal_f0))
            f0 = np.stack([self.metal_f0[k] for k in metals])
            nearest = metals[np.argmax(_unit(specular) @ _unit(f0).T, axis=-1)]
            coloured = 1.0 - specular.min(axis=-1) / np.maximum(specular.max(axis=-1), 1e-12) >= METAL_SATURATION
            metal = (is_metal(diffuse, specular) & coloured) | (len(dielectric) == 0)
            labels = np.where(metal, nearest, labels)
        return np.bincount(labels.ravel(), minlength=count) / labels.size


def _unit(rgb):
    rgb = np.asarray(rgb, np.float64)
    return rgb / np.maximum(np.linalg.norm(rgb, axis=-1, keepdims=True), 1e-12)


def _lobe_shape(material):
    """The anisotropy of a 1 x 1 ``material`` as keywords of :meth:`SVBRDF.constant` (none when isotropic)."""
    if not material.is_anisotropic:
        return {}
    rotation = 0.0 if material.anisotropy_rotation is None else float(material.anisotropy_rotation[0, 0])
    return {"anisotropy": float(material.anisotropy[0, 0]), "anisotropy_rotation": rotation}


def unit_shading(material, camera, eye, light, shape):
    """(lobe, diffuse) per unit F0 and unit albedo: the homogeneous fit's renderings with F0 = 1, albedo = 1 (H, W)."""
    full = SVBRDF.constant(shape, diffuse=0.0, specular=1.0, roughness=float(material.roughness[0, 0]),
                           model=material.model, **_lobe_shape(material))
    points = camera.surface_points()
    lobe = render(full, points, eye, light, dtype=np.float64).mean(axis=-1)
    flat = full.replace(diffuse=np.ones(shape + (3,), np.float32), specular=np.zeros(shape + (3,), np.float32))
    diffuse = render(flat, points, eye, light, dtype=np.float64).mean(axis=-1)
    return lobe, diffuse


def coloured_highlight(image, clusters, lobe, diffuse, usable):
    """The F0 seen in the highlight pixels that no dielectric explains (step 3 of the module docstring).

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Working photo.
    clusters : ColourClusters
        The photo's colours (albedo in the fit's units).
    lobe, diffuse : (H, W) ndarray
        :func:`unit_shading`.
    usable : (H, W) ndarray of bool
        Unclipped pixels.

    Returns
    -------
    (M, 3) ndarray
        Per coloured pixel, its colour over the unit lobe (a metal's F0 in the fit's units); none when
        fewer than :data:`MIN_METAL_PIXELS` (or 1 % of the highlight) are coloured.
    """
    core = usable & (lobe >= HIGHLIGHT_LOBE * lobe.max())
    if core.sum() < MIN_METAL_PIXELS:
        return np.zeros((0, 3))
    seen, unit_lobe, unit_diffuse = image[core].astype(np.float64), lobe[core, None], diffuse[core, None]
    explained = np.zeros(len(seen), bool)
    for centre in np.asarray(clusters.centres, np.float64):
        # seen ~ x0 * albedo * diffuse shading + x1 * white lobe, both >= 0 (a 2 x 2 non-negative least squares)
        basis = np.stack([centre[None] * unit_diffuse, np.broadcast_to(unit_lobe, seen.shape)], axis=-1)
        x = _nonnegative_pair(basis, seen)
        residual = np.linalg.norm(seen - np.einsum("nck,nk->nc", basis, x), axis=-1)
        explained |= ((residual <= DIELECTRIC_RESIDUAL * np.linalg.norm(seen, axis=-1))
                      & (x[:, 0] <= DIELECTRIC_BRIGHTENING) & (x[:, 1] <= DIELECTRIC_F0))
    f0 = seen / unit_lobe
    coloured = ~explained & (1.0 - f0.min(axis=1) / np.maximum(f0.max(axis=1), 1e-12) >= METAL_SATURATION)
    if coloured.sum() < max(MIN_METAL_PIXELS, 0.01 * core.sum()):
        return np.zeros((0, 3))
    return f0[coloured]


def photo_materials(albedo, far, image, lobe, diffuse, usable):
    """The photo's materials: colour clusters, the metals among them carved out by their highlight's colour.

    Parameters
    ----------
    albedo : (H, W, 3) ndarray
        The photo's albedo in the fit's units.
    far : (H, W) ndarray of bool
        Where the homogeneous fit's lobe is small (the materials are clustered there).
    image, lobe, diffuse, usable :
        As :func:`coloured_highlight`.

    Returns
    -------
    clusters : ColourClusters
        Dielectrics first, then the metals.
    metal_f0 : dict
        Cluster index -> (3,) F0 of each metal.

    Notes
    -----
    The coloured highlight's F0s are grouped by colour
    (:func:`server.capture.colour_clusters`); a group is a metal when the far
    pixels of its hue (within :data:`METAL_HUE_DEG`) are :data:`METAL_CONTRAST`
    times darker than its F0 (:func:`server.capture.is_metal`), are :data:`MIN_METAL_PIXELS` and
    :data:`server.capture.MIN_CLUSTER_SHARE` of the far pixels or more, and are no brighter than
    :data:`METAL_TAIL` times the F0's lobe makes them (median): those pixels are the metal's cluster, whatever dark dielectric
    k-means would have merged them with. The other far pixels are clustered
    as dielectrics.
    """
    first = colour_clusters(albedo, far)
    f0 = coloured_highlight(image, first, lobe, diffuse, usable)
    metal_f0, members = [], np.zeros(albedo.shape[:2], bool)
    if len(f0) >= MIN_METAL_PIXELS:
        groups = colour_clusters(f0[:, None, :])
        for centre in groups.centres[1.0 - groups.centres.min(axis=1) / np.maximum(groups.centres.max(axis=1), 1e-12)
                                     >= METAL_F0_SATURATION]:
            angle = np.degrees(np.arccos(np.clip(_unit(albedo) @ _unit(centre), -1.0, 1.0)))
            mine = (far & ~members & (angle <= METAL_HUE_DEG)
                    & is_metal(METAL_CONTRAST * albedo, centre[None, None]))
            if mine.sum() < max(MIN_METAL_PIXELS, MIN_CLUSTER_SHARE * far.sum()):
                continue
            tail = np.median(luminance(image[mine][None])[0] / np.maximum(
                luminance(centre[None, None])[0, 0] * lobe[mine], 1e-12))
            if tail <= METAL_TAIL:
                metal_f0.append((centre, mine))
                members |= mine
    if not metal_f0:
        return first, {}
    rest = far & ~members
    dielectric = (colour_clusters(albedo, rest) if rest.sum() >= 16
                  else ColourClusters(np.zeros((0, 3)), np.zeros(0), first.floor))
    total = float(far.sum())
    centres = [*dielectric.centres] + [np.median(albedo[mine], axis=0) for _, mine in metal_f0]
    shares = [*(dielectric.shares * rest.sum() / total)] + [mine.sum() / total for _, mine in metal_f0]
    clusters = ColourClusters(np.asarray(centres), np.asarray(shares), first.floor)
    return clusters, {len(dielectric.shares) + i: centre for i, (centre, _) in enumerate(metal_f0)}


def _nonnegative_pair(basis, target):
    """(N, 2) least-squares coefficients >= 0 of ``target`` (N, 3) on the two columns of ``basis`` (N, 3, 2)."""
    gram = np.einsum("nck,ncl->nkl", basis, basis)
    rhs = np.einsum("nck,nc->nk", basis, target)
    det = gram[:, 0, 0] * gram[:, 1, 1] - gram[:, 0, 1] ** 2
    both = np.stack([gram[:, 1, 1] * rhs[:, 0] - gram[:, 0, 1] * rhs[:, 1],
                     gram[:, 0, 0] * rhs[:, 1] - gram[:, 0, 1] * rhs[:, 0]], axis=-1) / np.maximum(det, 1e-30)[:, None]
    only = [np.maximum(rhs[:, k] / np.maximum(gram[:, k, k], 1e-30), 0.0) for k in (0, 1)]
    first = np.stack([only[0], np.zeros_like(only[0])], axis=-1)
    second = np.stack([np.zeros_like(only[1]), only[1]], axis=-1)

    def cost(x):
        return np.linalg.norm(target - np.einsum("nck,nk->nc", basis, x), axis=-1)

    best = np.where((cost(first) <= cost(second))[:, None], first, second)
    feasible = np.all(both >= 0, axis=-1) & (det > 1e-30)
    return np.where(feasible[:, None], both, best)


def _periodic_component(image):
    """Moisan's periodic component of (S, S, C) ``image``: the same content, no jump across its wrap-around."""
    rows, cols = image.shape[:2]
    jump = np.zeros_like(image, dtype=np.float64)
    jump[0] += image[-1] - image[0]
    jump[-1] -= image[-1] - image[0]
    jump[:, 0] += image[:, -1] - image[:, 0]
    jump[:, -1] -= image[:, -1] - image[:, 0]
    q = np.cos(2 * np.pi * np.arange(rows) / rows)[:, None]
    r = np.cos(2 * np.pi * np.arange(cols) / cols)[None, :]
    denominator = 2 * q + 2 * r - 4
    denominator[0, 0] = 1.0
    smooth_hat = np.fft.fft2(jump, axes=(0, 1)) / denominator[..., None]
    smooth_hat[0, 0] = 0.0
    return image - np.real(np.fft.ifft2(smooth_hat, axes=(0, 1)))


def _window(share, bad, tile, centre):
    """(row, col) of the tile-sized window with the least mean lobe ``share`` (no ``bad`` pixel where possible)."""
    from scipy.ndimage import uniform_filter

    rows, cols = share.shape
    mean_share = uniform_filter(share, tile, mode="nearest")
    mean_bad = uniform_filter(bad.astype(np.float64), tile, mode="nearest")
    half = tile // 2
    valid = np.zeros(share.shape, bool)
    valid[half:rows - tile + half + 1, half:cols - tile + half + 1] = True
    score = mean_share + 10.0 * mean_bad
    score = np.where(valid, score, np.inf)
    tied = score <= score.min() + 0.02
    r, c = np.mgrid[0:rows, 0:cols]
    pick = np.argmin(np.where(tied, np.hypot(r - centre[0], c - centre[1]), np.inf))
    return int(pick // cols) - half, int(pick % cols) - half


def start_tile(image, camera, material, grey_f0, eye, light, tile, centre, *, whole_cells=False):
    """The start tile cut from the photo and the materials decided on it (the steps of the module docstring).

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Working flash photo, linear.
    camera : Camera
        Its camera.
    material : SVBRDF
        The 1 x 1 homogeneous fit, in the fit's units (after :func:`~server.oneshot._homogeneous.flash_lighting`).
    grey_f0 : float
        The dielectric texels' F0 (the grey homogeneous fit's, in the same units).
    eye, light :
        The fit's viewer and flash.
    tile : int
        Tile side (px).
    centre : (float, float)
        (row, col) of the highlight.
    whole_cells : bool
        The tile holds whole cells of the texture's lattice: the window is
        periodic already and is kept as cut.

    Returns
    -------
    start : SVBRDF
        The tile x tile start.
    choice : MaterialChoice
    """
    shape = image.shape[:2]
    lobe, diffuse = unit_shading(material, camera, eye, light, shape)
    kd = np.asarray(material.diffuse, np.float64).reshape(3)
    f0 = np.asarray(material.specular, np.float64).reshape(3)
    shading = kd[None, None] * diffuse[..., None] + f0[None, None] * lobe[..., None]
    albedo = image / np.maximum(shading, 1e-9) * kd
    usable = ~clipped_mask(image, CLIP_LEVEL, axis=-1)
    lobe_share = f0.mean() * lobe / np.maximum(f0.mean() * lobe + luminance(kd[None, None])[0, 0] * diffuse, 1e-12)
    far = usable & (lobe_share < FAR_LOBE / (1.0 + FAR_LOBE))
    if far.sum() < 0.1 * far.size:                            # a highlight over most of the frame
        far = usable & (lobe_share <= np.quantile(lobe_share[usable], 0.25)) if usable.any() else usable
    far = far if far.sum() >= 16 else np.ones(far.shape, bool)
    clusters, metals = photo_materials(albedo, far, image, lobe, diffuse, usable)
    top, left = _window(lobe_share, ~usable, tile, centre)
    crop = np.log(np.maximum(albedo[top:top + tile, left:left + tile], 1e-4))
    crop = np.exp(crop if whole_cells else _periodic_component(crop))
    labels = clusters.assign(crop)
    metal = np.isin(labels, list(metals))
    specular = np.full(crop.shape, float(grey_f0))
    for k, value in metals.items():
        specular[labels == k] = value
    diffuse_map = np.where(metal[..., None], METAL_DIFFUSE * crop, crop)
    lobe_shape = SVBRDF.constant((tile, tile), roughness=float(material.roughness[0, 0]), model=material.model,
                                 **_lobe_shape(material))
    start = lobe_shape.replace(diffuse=diffuse_map.astype(np.float32), specular=specular.astype(np.float32),
                               metadata=dict(material.metadata))
    return start, MaterialChoice(clusters, metals, (top, left), metal)
