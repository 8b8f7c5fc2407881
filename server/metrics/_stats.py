"""Alignment-free comparisons: texture statistics of maps and relit images.

A one-shot result is a small stationary tile that summarises the material; it
is not aligned with the photo, so it is compared with the ground truth through
statistics that do not depend on where things are.

:func:`texture_statistics` of an image (H, W, C) (or (H, W), C = 1):

- ``mean``, ``std`` (C,): per-channel mean and standard deviation;
- ``quantiles`` (C, Q) at ``quantile_levels`` (Q,), default
  0.05, 0.25, 0.5, 0.75, 0.95: the shape of the histogram;
- ``spectrum`` (C, B) at ``frequencies`` (B,): the radially averaged power
  spectral density of the mean-removed channel,
  :math:`|\\mathrm{DFT}(x - \\bar x)|^2 / (H W)` (units: value squared; white
  noise of variance :math:`\\sigma^2` has density :math:`\\sigma^2` at every
  frequency whatever the image size), averaged over the radial frequencies in
  each of B log-spaced bands from ``1 / min_period`` to 0.5 cycles per pixel;
  ``frequencies`` are the bands' geometric centres. Band edges depend only on
  ``n_bands`` and ``min_period``, so images of different sizes are comparable.

All of these are exactly invariant to circular shifts of the image (the
spectrum through the shift theorem) and, apart from the spectrum's boundary
effects, approximately invariant to translations.

:func:`compare_statistics` reduces two such dicts to four numbers:
``mean_error``, ``std_error`` and ``quantile_error`` (mean absolute
differences over channels and levels, divided by the truth's mean level
:math:`\\operatorname{mean}_c |\\bar x_{t,c}|` when ``relative=True``), and
``spectrum_log_rmse``, the RMS over channels and bands of
:math:`\\log_{10}` of the ratio of the densities (decades; densities are floored
at 1e-6 of the truth's mean band density).

Examples
--------
>>> import numpy as np
>>> image = np.random.default_rng(0).random((64, 64, 3)).astype(np.float32)
>>> stats = texture_statistics(image)
>>> shifted = texture_statistics(np.roll(image, (5, 17), axis=(0, 1)))
>>> compare_statistics(shifted, stats)["spectrum_log_rmse"] < 1e-9
True
"""

from __future__ import annotations

import numpy as np

from server.material import SVBRDF, render
from server.metrics._common import check_geometries, check_points, check_svbrdf, least_squares_scale

DEFAULT_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
"""Quantile levels of :func:`texture_statistics`."""

_STAT_KEYS = ("mean", "std", "quantile_levels", "quantiles", "frequencies", "spectrum")
_SPECTRUM_FLOOR = 1e-6


def texture_statistics(image, *, n_bands=8, min_period=64, quantiles=DEFAULT_QUANTILES) -> dict:
    """Alignment-free statistics of an image.

    Parameters
    ----------
    image : (H, W) or (H, W, C) ndarray
        Finite values (a radiance image or a parameter map).
    n_bands : int
        Number of log-spaced radial frequency bands of the spectrum (>= 1).
    min_period : float
        Longest period, in pixels, that the spectrum resolves; the lowest band
        starts at ``1 / min_period`` cycles per pixel. Must be >= 2 and at
        most ``min(H, W)``.
    quantiles : sequence of float
        Quantile levels in [0, 1].

    Returns
    -------
    stats : dict of str to float64 ndarray
        ``mean`` (C,), ``std`` (C,), ``quantile_levels`` (Q,), ``quantiles``
        (C, Q), ``frequencies`` (B,) in cycles per pixel and ``spectrum`` (C, B);
        see the module docstring.
    """
    image = np.asarray(image, np.float64)
    if image.ndim == 2:
        image = image[..., None]
    if image.ndim != 3 or image.shape[2] < 1:
        raise ValueError(f"image must be (H, W) or (H, W, C), got shape {image.shape}")
    if not np.all(np.isfinite(image)):
        raise ValueError("image contains NaN or infinite values")
    if not (isinstance(n_bands, (int, np.integer)) and n_bands >= 1):
        raise ValueError(f"n_bands must be a positive integer, got {n_bands!r}")
    rows, cols, channels = image.shape
    if not 2 <= min_period <= min(rows, cols):
        raise ValueError(f"min_period must be in [2, min(H, W) = {min(rows, cols)}], got {min_period!r}")
    levels = np.asarray(quantiles, np.float64).reshape(-1)
    if levels.size == 0 or np.any((levels < 0) | (levels > 1)):
        raise ValueError(f"quantiles must be levels in [0, 1], got {quantiles!r}")

    flat = image.reshape(-1, channels)
    mean = flat.mean(axis=0)
    edges = np.geomspace(1.0 / min_period, 0.5, n_bands + 1)
    radius = np.hypot(np.fft.fftfreq(rows)[:, None], np.fft.fftfreq(cols)[None, :]).ravel()
    band = np.searchsorted(edges, radius, side="right") - 1
    band[radius == edges[-1]] = n_bands - 1          # the Nyquist radius closes the last band
    inside = (band >= 0) & (band < n_bands)
    counts = np.bincount(band[inside], minlength=n_bands)
    if np.any(counts == 0):
        raise ValueError(f"n_bands={n_bands} leaves empty frequency bands for a {rows} x {cols} image; "
                         "use fewer bands")
    density = np.abs(np.fft.fft2(image - mean, axes=(0, 1))) ** 2 / (rows * cols)
    density = density.reshape(-1, channels)[inside]
    spectrum = np.stack([np.bincount(band[inside], weights=density[:, c], minlength=n_bands)
                         for c in range(channels)]) / counts
    return {
        "mean": mean,
        "std": flat.std(axis=0),
        "quantile_levels": levels,
        "quantiles": np.quantile(flat, levels, axis=0).T,
        "frequencies": np.sqrt(edges[:-1] * edges[1:]),
        "spectrum": spectrum,
    }


def compare_statistics(estimate: dict, truth: dict, *, relative=False) -> dict:
    """Distances between two :func:`texture_statistics` results.

    Parameters
    ----------
    estimate, truth : dict
        Statistics with the same channels, quantile levels and bands.
    relative : bool
        Divide ``mean_error``, ``std_error`` and ``quantile_error`` by the
        truth's mean level (for radiance images, whose scale is arbitrary).

    Returns
    -------
    errors : dict of str to float
        ``mean_error``, ``std_error``, ``quantile_error`` and
        ``spectrum_log_rmse`` (decades); see the module docstring.
    """
    for name, stats in (("estimate", estimate), ("truth", truth)):
        if not isinstance(stats, dict) or any(key not in stats for key in _STAT_KEYS):
            raise ValueError(f"{name} must be a texture_statistics result")
    if np.shape(estimate["spectrum"]) != np.shape(truth["spectrum"]):
        raise ValueError(f"estimate spectrum is {np.shape(estimate['spectrum'])}, "
                         f"truth spectrum is {np.shape(truth['spectrum'])}")
    for key in ("quantile_levels", "frequencies"):
        if np.shape(estimate[key]) != np.shape(truth[key]) or not np.allclose(estimate[key], truth[key]):
            raise ValueError(f"estimate and truth statistics were computed with different {key}")
    level = float(np.mean(np.abs(truth["mean"]))) if relative else 1.0
    if level == 0.0:
        level = float("nan")
    floor = _SPECTRUM_FLOOR * max(float(np.mean(truth["spectrum"])), np.finfo(np.float64).tiny)
    log_ratio = (np.log10(np.maximum(estimate["spectrum"], floor))
                 - np.log10(np.maximum(truth["spectrum"], floor)))
    return {
        "mean_error": float(np.mean(np.abs(estimate["mean"] - truth["mean"]))) / level,
        "std_error": float(np.mean(np.abs(estimate["std"] - truth["std"]))) / level,
        "quantile_error": float(np.mean(np.abs(estimate["quantiles"] - truth["quantiles"]))) / level,
        "spectrum_log_rmse": float(np.sqrt(np.mean(log_ratio ** 2))),
    }


def image_statistics_errors(estimate, reference, *, n_bands=8, min_period=64) -> dict:
    """Texture-statistics errors of one image against another, raw and scaled.

    For a rendering of a tile result against a photo it cannot be aligned
    with (e.g. the input flash photo of a one-shot capture).

    Parameters
    ----------
    estimate, reference : (H, W) or (H, W, C) ndarray
        The two images, any sizes of at least ``min_period`` (same channels).
    n_bands, min_period
        Spectrum settings of :func:`texture_statistics`.

    Returns
    -------
    errors : dict of str to float
        :func:`compare_statistics` with ``relative=True`` (``mean_error``,
        ``std_error``, ``quantile_error``, ``spectrum_log_rmse``), the same
        with a ``_scaled`` suffix after multiplying ``estimate`` by
        ``radiance_scale``, the least-squares scale of its per-channel means
        onto the reference's (clamped at 0).
    """
    options = {"n_bands": n_bands, "min_period": min_period}
    est, ref = texture_statistics(estimate, **options), texture_statistics(reference, **options)
    scale = max(least_squares_scale(est["mean"], ref["mean"]), 0.0)
    raw = compare_statistics(est, ref, relative=True)
    scaled = compare_statistics(scale_statistics(est, scale), ref, relative=True)
    return {**raw, **{key + "_scaled": value for key, value in scaled.items()}, "radiance_scale": scale}


def scale_statistics(stats: dict, scale: float) -> dict:
    """The :func:`texture_statistics` of the image multiplied by ``scale`` (>= 0)."""
    if not scale >= 0:
        raise ValueError(f"scale must be non-negative, got {scale!r}")
    return {**stats, "mean": stats["mean"] * scale, "std": stats["std"] * scale,
            "quantiles": stats["quantiles"] * scale, "spectrum": stats["spectrum"] * scale ** 2}


def tile_to_shape(tile: SVBRDF, shape) -> SVBRDF:
    """Repeat a (tileable) SVBRDF periodically to cover ``shape`` (H, W), from the top-left."""
    check_svbrdf("tile", tile)
    rows, cols = (int(v) for v in shape)
    if rows < 1 or cols < 1:
        raise ValueError(f"shape must be positive, got {tuple(shape)}")
    reps = (-(-rows // tile.shape[0]), -(-cols // tile.shape[1]))
    tiled = {name: np.tile(value, reps + (1,) * (value.ndim - 2))[:rows, :cols]
             for name, value in tile.maps().items()}
    return tile.replace(**tiled, metadata=dict(tile.metadata))


def tile_phase(tile: SVBRDF, truth: SVBRDF):
    """The circular shift (rows, cols) of ``tile`` whose repetition best lines up with ``truth``.

    A tile's phase, where its pattern starts, is arbitrary. Each of the
    truth's albedo luminance (diffuse plus specular, Rec. 709 weights),
    roughness and the normal's x and y is folded onto the tile's lattice (the
    mean of the texels at the same position modulo the tile's size) and
    circularly cross-correlated with the tile's own, both standardised, by
    FFT; the shift of the peak of their sum is returned, so that
    ``tile_to_shape(np.roll(tile, shift), truth.shape)`` lies over the truth
    as well as the tile can.

    Parameters
    ----------
    tile : SVBRDF
        (S_r, S_c) tileable maps at the truth's texel size.
    truth : SVBRDF
        (H, W) maps, H >= S_r and W >= S_c.

    Returns
    -------
    (int, int)
    """
    check_svbrdf("tile", tile)
    check_svbrdf("truth", truth)
    rows, cols = tile.shape
    height, width = truth.shape
    if rows > height or cols > width:
        raise ValueError(f"the tile ({rows} x {cols}) must fit in the truth ({height} x {width})")
    weights = np.array([0.2126, 0.7152, 0.0722])

    def features(svbrdf):
        normal = np.asarray(svbrdf.normal, np.float64)
        return [(np.asarray(svbrdf.diffuse, np.float64) + np.asarray(svbrdf.specular, np.float64)) @ weights,
                np.asarray(svbrdf.roughness, np.float64), normal[..., 0], normal[..., 1]]

    flat = ((np.arange(height) % rows)[:, None] * cols + (np.arange(width) % cols)[None, :]).ravel()
    counts = np.maximum(np.bincount(flat, minlength=rows * cols), 1)

    def standard(a):
        a = a - a.mean()
        spread = a.std()
        return a / spread if spread > 1e-9 else np.zeros_like(a)

    correlation = np.zeros((rows, cols))
    for own, true in zip(features(tile), features(truth)):
        folded = (np.bincount(flat, true.ravel(), rows * cols) / counts).reshape(rows, cols)
        correlation += np.real(np.fft.ifft2(np.fft.fft2(standard(folded)) * np.conj(np.fft.fft2(standard(own)))))
    shift = np.unravel_index(int(np.argmax(correlation)), correlation.shape)
    return int(shift[0]), int(shift[1])


def tile_over(tile: SVBRDF, truth: SVBRDF):
    """``tile`` shifted to its best phase (:func:`tile_phase`) and repeated over the truth's extent.

    Parameters
    ----------
    tile : SVBRDF
        (S_r, S_c) tileable maps at the truth's texel size.
    truth : SVBRDF
        (H, W) maps, H >= S_r and W >= S_c.

    Returns
    -------
    maps : SVBRDF
        (H, W) maps, ``tile_to_shape(np.roll(tile, shift), truth.shape)``.
    shift : (int, int)
        The circular shift (rows, cols) applied to the tile.
    """
    shift = tile_phase(tile, truth)
    rolled = tile.replace(**{k: np.roll(v, shift, axis=(0, 1)) for k, v in tile.maps().items()})
    return tile_to_shape(rolled, truth.shape), shift


def statistics_errors(estimate_tile: SVBRDF, truth: SVBRDF, points, geometries, *,
                      n_bands=8, min_period=64) -> dict:
    """Statistics-based errors of a tile result against ground-truth maps.

    Parameters
    ----------
    estimate_tile : SVBRDF
        The estimate, any size (a stationary tile, or full maps).
    truth : SVBRDF
        Ground-truth maps (H, W) of the same ``model``.
    points : (H, W, 3) ndarray
        Surface points of the truth maps, ``camera.surface_points()``.
    geometries : sequence of (eye, PointLight)
        Held-out views and lights, e.g. ``server.synth.heldout_geometry(4)``.
    n_bands, min_period
        Spectrum settings of :func:`texture_statistics` for the relit images.

    Returns
    -------
    errors : dict
        Map statistics, over all pixels of each map: ``<map>_mean_abs`` and
        ``<map>_std_abs`` (mean over channels of the absolute difference of the
        per-channel mean and standard deviation) for diffuse, specular,
        roughness and normal (unit vector components), and anisotropy when
        both are anisotropic. ``albedo_scale``: the least-squares scale of the
        estimate's six diffuse and specular channel means onto the truth's,
        with ``diffuse_*_scaled`` and ``specular_*_scaled``.

        Relit statistics: the tile is repeated over the truth's area
        (:func:`tile_to_shape`), both are rendered under each geometry, and
        their :func:`texture_statistics` are compared with
        :func:`compare_statistics` (``relative=True``): ``relit_mean_rel``,
        ``relit_std_rel``, ``relit_quantile_rel``, ``relit_spectrum_log_rmse``
        (means over geometries), their ``*_scaled`` versions after scaling the
        estimate's renderings by ``radiance_scale`` (least squares over all
        per-channel relit means), and ``per_light``: the four figures, raw, per
        geometry.
    """
    check_svbrdf("estimate_tile", estimate_tile)
    check_svbrdf("truth", truth)
    if estimate_tile.model != truth.model:
        raise ValueError(f"estimate_tile model {estimate_tile.model!r} differs from truth model {truth.model!r}")
    points = check_points(points, truth.shape)
    pairs = check_geometries(geometries)

    names = ["diffuse", "specular", "roughness", "normal"]
    if estimate_tile.is_anisotropic and truth.is_anisotropic:
        names.append("anisotropy")
    moments = {name: (_moments(getattr(estimate_tile, name)), _moments(getattr(truth, name)))
               for name in names}
    errors = {}
    for name, ((mean_e, std_e), (mean_t, std_t)) in moments.items():
        errors[f"{name}_mean_abs"] = float(np.mean(np.abs(mean_e - mean_t)))
        errors[f"{name}_std_abs"] = float(np.mean(np.abs(std_e - std_t)))
    scale = least_squares_scale(
        np.concatenate([moments["diffuse"][0][0], moments["specular"][0][0]]),
        np.concatenate([moments["diffuse"][1][0], moments["specular"][1][0]]))
    errors["albedo_scale"] = scale
    for name in ("diffuse", "specular"):
        (mean_e, std_e), (mean_t, std_t) = moments[name]
        errors[f"{name}_mean_abs_scaled"] = float(np.mean(np.abs(scale * mean_e - mean_t)))
        errors[f"{name}_std_abs_scaled"] = float(np.mean(np.abs(abs(scale) * std_e - std_t)))

    tiled = tile_to_shape(estimate_tile, truth.shape)
    options = {"n_bands": n_bands, "min_period": min_period}
    relit = [(texture_statistics(render(tiled, points, eye, light), **options),
              texture_statistics(render(truth, points, eye, light), **options)) for eye, light in pairs]
    radiance_scale = max(least_squares_scale(np.concatenate([e["mean"] for e, _ in relit]),
                                             np.concatenate([t["mean"] for _, t in relit])), 0.0)
    per_light = [compare_statistics(e, t, relative=True) for e, t in relit]
    per_light_scaled = [compare_statistics(scale_statistics(e, radiance_scale), t, relative=True)
                        for e, t in relit]
    keys = {"mean_error": "relit_mean_rel", "std_error": "relit_std_rel",
            "quantile_error": "relit_quantile_rel", "spectrum_log_rmse": "relit_spectrum_log_rmse"}
    for key, out in keys.items():
        errors[out] = float(np.mean([row[key] for row in per_light]))
        errors[out + "_scaled"] = float(np.mean([row[key] for row in per_light_scaled]))
    errors["radiance_scale"] = radiance_scale
    errors["per_light"] = [{keys[k]: v for k, v in row.items()} for row in per_light]
    return errors


def _moments(array):
    """Per-channel mean and standard deviation of an (H, W) or (H, W, C) map."""
    flat = np.asarray(array, np.float64).reshape(array.shape[0] * array.shape[1], -1)
    return flat.mean(axis=0), flat.std(axis=0)
