"""Gatys et al. (2015) texture synthesis on the ONNX descriptor.

The synthesised image :math:`x` minimises the Gram loss of
:mod:`server.descriptor` against the exemplar :math:`y` (the thesis, eq. 6.2):

.. math::

    x^* = \\arg\\min_{x \\in [0, 1]^{H \\times W \\times 3}}
          \\sum_l \\frac{w_l}{C_l^2} \\lVert G^l(x) - G^l(y) \\rVert_F^2

by L-BFGS-B (``scipy.optimize``), with the bounds keeping pixels displayable.

Choices:

- The variable is the sRGB-encoded image, the encoding VGG was trained on;
  exemplar and result are linear RGB at the API (the project's convention)
  and converted with :mod:`server.capture`'s sRGB curve.
- Periodic boundaries: the network runs with circular padding on the result
  (``gram_loss_grad_circular``), so the texture tiles seamlessly; the
  exemplar's Gram matrices use circular padding too, so both sides see the
  same kind of boundary (its wrap-around seam is a thin band of a large
  image).
- Start: Gaussian noise with the exemplar's per-channel sRGB mean and
  standard deviation (Gatys et al. start from white noise; matching the first
  two moments at the start saves iterations, the result does not depend on it
  otherwise).
"""

from __future__ import annotations

import numpy as np

DEFAULT_ITERATIONS = 300
"""L-BFGS iterations (Gatys et al. show usable textures after about 100)."""


def _check_size(size):
    if np.isscalar(size):
        size = (size, size)
    try:
        rows, cols = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be an int or (rows, cols) (got {size!r})") from None
    if rows < 32 or cols < 32 or rows % 16 or cols % 16:
        raise ValueError(f"size must be multiples of 16, at least 32 (got {rows} x {cols})")
    return rows, cols


def _check_exemplar(exemplar):
    exemplar = np.asarray(exemplar)
    if exemplar.ndim != 3 or exemplar.shape[2] != 3:
        raise ValueError(f"exemplar must be an (H, W, 3) linear RGB image (got shape {exemplar.shape})")
    if exemplar.dtype.kind != "f":
        raise ValueError(f"exemplar must be float in [0, 1] (got dtype {exemplar.dtype})")
    if min(exemplar.shape[:2]) < 32:
        raise ValueError(f"exemplar must be at least 32 x 32 pixels (got {exemplar.shape[1]} x {exemplar.shape[0]})")
    if not np.isfinite(exemplar).all():
        raise ValueError("exemplar contains NaN or infinity")
    rows, cols = (n - n % 16 for n in exemplar.shape[:2])
    top, left = (exemplar.shape[0] - rows) // 2, (exemplar.shape[1] - cols) // 2
    return np.clip(exemplar[top:top + rows, left:left + cols], 0.0, 1.0).astype(np.float32)


def synthesize(exemplar, *, size=(256, 256), iterations=DEFAULT_ITERATIONS, rng=None, progress=None,
               layer_weights=None, model_dir=None, threads=None):
    """Synthesise a seamlessly tileable texture that looks like ``exemplar``.

    Parameters
    ----------
    exemplar : (H, W, 3) ndarray of float
        Linear RGB in [0, 1], at least 32 x 32 (centre-cropped to multiples
        of 16).  Its scale is the result's scale: features keep their size
        in pixels.
    size : int or (rows, cols)
        Result size, multiples of 16 (default 256 x 256).
    iterations : int
        L-BFGS-B iterations (each takes one or a few evaluations of the loss
        and gradient).
    rng : numpy.random.Generator or int, optional
        Seeds the starting noise.
    progress : callable, optional
        ``progress(iteration, loss)`` after every iteration.
    layer_weights : dict of str -> float, optional
        Per-layer Gram weights (default 1 each, see :mod:`server.descriptor`).
    model_dir : path, optional
        Exported models (default the repository's ``onnx_models/``).
    threads : int, optional
        onnxruntime intra-op threads.

    Returns
    -------
    image : (rows, cols, 3) ndarray of float32
        Linear RGB in [0, 1]; periodic (it tiles without seams).
    loss_curve : (K,) ndarray of float64
        Loss after each iteration (K <= ``iterations``), the start first
        (K counts it).

    Raises
    ------
    FileNotFoundError
        The descriptor models have not been exported.

    References
    ----------
    L. A. Gatys, A. S. Ecker, M. Bethge: Texture synthesis using
    convolutional neural networks. NeurIPS 2015.
    """
    from scipy.optimize import Bounds, minimize

    from server.capture import linear_to_srgb, srgb_to_linear
    from server.descriptor import gram_loss_grad, gram_matrices

    rows, cols = _check_size(size)
    if int(iterations) != iterations or iterations < 1:
        raise ValueError(f"iterations must be a positive integer (got {iterations!r})")
    exemplar = _check_exemplar(exemplar)
    rng = np.random.default_rng(rng)
    target_srgb = linear_to_srgb(exemplar)
    targets = gram_matrices(target_srgb, padding="circular", model_dir=model_dir, threads=threads)
    mean = target_srgb.reshape(-1, 3).mean(axis=0)
    std = target_srgb.reshape(-1, 3).std(axis=0)
    start = np.clip(mean + std * rng.standard_normal((rows, cols, 3)), 0.0, 1.0)

    curve = []

    def loss_and_grad(flat):
        image = flat.reshape(rows, cols, 3).astype(np.float32)
        loss, grad = gram_loss_grad(image, targets, layer_weights=layer_weights, padding="circular",
                                    model_dir=model_dir, threads=threads)
        if not curve:
            curve.append(float(loss[0]))
        return float(loss[0]), grad.astype(np.float64).ravel()

    def callback(intermediate_result):
        curve.append(float(intermediate_result.fun))
        if progress is not None:
            progress(len(curve) - 1, curve[-1])

    result = minimize(loss_and_grad, start.ravel(), jac=True, method="L-BFGS-B", bounds=Bounds(0.0, 1.0),
                      callback=callback, options={"maxiter": int(iterations), "maxfun": 2 * int(iterations),
                                                  "maxcor": 20, "ftol": 0.0, "gtol": 0.0})
    image = srgb_to_linear(result.x.reshape(rows, cols, 3).astype(np.float32))
    return image, np.asarray(curve)


def tile_preview(image, *, repeat=2):
    """The image repeated ``repeat x repeat`` times, to show that it tiles (same dtype)."""
    return np.tile(np.asarray(image), (repeat, repeat, 1))
