"""onnxruntime sessions over the exported graphs, and the numpy front.

Sessions are created on first use and cached per (file, threads, provider);
onnxruntime is imported only then.  The CUDA provider is used when
onnxruntime-gpu is installed (``CUDAExecutionProvider`` is available), the
CPU provider otherwise.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from server.descriptor._export import default_model_dir, read_manifest

PROVIDERS = ("auto", "cpu", "cuda")
"""Execution provider choices: ``auto`` = CUDA when available, else CPU."""


def _missing(model_dir, what):
    return FileNotFoundError(f"{what} not found in {model_dir}: export the descriptor models first "
                             "(`svbrdf export-models`, or `python tools/export_onnx.py`)")


def model_info(*, model_dir=None):
    """The manifest of the exported models (see :func:`export_models`), cached until the file changes.

    Raises
    ------
    FileNotFoundError
        When the models have not been exported.
    """
    model_dir = Path(model_dir or default_model_dir())
    path = model_dir / "manifest.json"
    try:
        stamp = path.stat().st_mtime_ns
    except OSError:
        raise _missing(model_dir, "manifest.json") from None
    manifest = _cached_manifest(str(model_dir), stamp)
    if manifest is None:
        raise _missing(model_dir, "a readable manifest.json")
    return manifest


@functools.lru_cache(maxsize=8)
def _cached_manifest(model_dir, stamp):
    del stamp  # part of the cache key only
    return read_manifest(model_dir)


def _providers(provider):
    import onnxruntime

    if provider not in PROVIDERS:
        raise ValueError(f"provider must be one of {PROVIDERS} (got {provider!r})")
    available = onnxruntime.get_available_providers()
    if provider == "cuda" and "CUDAExecutionProvider" not in available:
        raise ValueError("provider='cuda' needs onnxruntime-gpu with a working CUDA setup")
    if provider != "cpu" and "CUDAExecutionProvider" in available:
        return ["CUDAExecutionProvider", "CPUExecutionProvider"]
    return ["CPUExecutionProvider"]


@functools.lru_cache(maxsize=16)
def _cached_session(path, mtime, threads, provider):
    import onnxruntime

    del mtime  # part of the cache key only: a re-export invalidates the session
    options = onnxruntime.SessionOptions()
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.log_severity_level = 3
    if threads is not None:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    return onnxruntime.InferenceSession(path, options, providers=_providers(provider))


def get_session(name, *, model_dir=None, threads=None, provider="auto"):
    """A cached onnxruntime session of an exported graph.

    Parameters
    ----------
    name : str
        Graph name from the manifest: ``gram_zero``, ``gram_circular``,
        ``gram_loss_grad_zero``, ``gram_loss_grad_circular``, ``lpips_vgg``.
    model_dir : path, optional
        Default ``$SVBRDF_ONNX_MODELS`` or the repository's ``onnx_models/``.
    threads : int, optional
        Intra-op threads (default: onnxruntime's choice, one per core).
    provider : {'auto', 'cpu', 'cuda'}

    Returns
    -------
    session : onnxruntime.InferenceSession
    """
    model_dir = Path(model_dir or default_model_dir())
    manifest = model_info(model_dir=model_dir)
    if name not in manifest["models"]:
        raise ValueError(f"name must be one of {sorted(manifest['models'])} (got {name!r})")
    if threads is not None and (int(threads) != threads or threads < 1):
        raise ValueError(f"threads must be a positive integer (got {threads!r})")
    path = model_dir / manifest["models"][name]["file"]
    if not path.is_file():
        raise _missing(model_dir, path.name)
    return _cached_session(str(path), path.stat().st_mtime_ns, threads, provider)


def _check_tiles(tiles, name, multiple):
    tiles = np.asarray(tiles)
    if tiles.ndim == 3:
        tiles = tiles[None]
    if tiles.ndim != 4 or tiles.shape[-1] != 3 or tiles.shape[0] < 1:
        raise ValueError(f"{name} must be (N, H, W, 3) or (H, W, 3) RGB images (got shape {tiles.shape})")
    if tiles.shape[1] % multiple or tiles.shape[2] % multiple or min(tiles.shape[1:3]) < multiple:
        raise ValueError(f"{name}: height and width must be positive multiples of {multiple} for these layers "
                         f"(got {tiles.shape[1]} x {tiles.shape[2]})")
    if not np.issubdtype(tiles.dtype, np.number):
        raise ValueError(f"{name} must be numeric (got dtype {tiles.dtype})")
    return np.ascontiguousarray(tiles.transpose(0, 3, 1, 2), dtype=np.float32)


def _multiple(layers):
    pools = max(int(name[4:]) if name.startswith("pool") else int(name[4]) - 1 for name in layers)
    return 2 ** pools


def _check_padding(padding):
    if padding not in ("zero", "circular"):
        raise ValueError(f"padding must be 'zero' or 'circular' (got {padding!r})")


def gram_layers(*, model_dir=None):
    """Names of the Gram layers of the exported graphs, shallow to deep."""
    return list(model_info(model_dir=model_dir)["recipe"]["layers"])


def gram_matrices(tiles, *, padding="zero", model_dir=None, threads=None, provider="auto"):
    """Gram matrices of the descriptor layers.

    Parameters
    ----------
    tiles : (N, H, W, 3) or (H, W, 3) array_like
        RGB in [0, 1], in the colour encoding the network expects (see the
        package docstring); H and W multiples of 16 for the default layers.
    padding : {'zero', 'circular'}
        Zero padding (VGG's), or periodic boundaries (tileable images).

    Returns
    -------
    grams : dict of str -> (N, C, C) float32 ndarray
        :math:`G_{ij} = \\mathrm{mean}_p F_{ip} F_{jp}`, keyed by layer name.
    """
    _check_padding(padding)
    layers = gram_layers(model_dir=model_dir)
    x = _check_tiles(tiles, "tiles", _multiple(layers))
    session = get_session(f"gram_{padding}", model_dir=model_dir, threads=threads, provider=provider)
    values = session.run([f"gram_{name}" for name in layers], {"tiles": x})
    return dict(zip(layers, values))


def gram_loss_grad(tiles, targets, *, layer_weights=None, padding="zero", model_dir=None, threads=None,
                   provider="auto"):
    """Per-tile Gram loss and its gradient, in one onnxruntime run.

    Parameters
    ----------
    tiles : (N, H, W, 3) or (H, W, 3) array_like
        As in :func:`gram_matrices`.
    targets : dict of str -> (N, C, C) or (1, C, C) array_like
        Target Gram matrices per layer (one per tile, or one for all), e.g.
        from :func:`gram_matrices` of the photo tiles.
    layer_weights : dict of str -> float or sequence of float, optional
        :math:`w_l`, default 1 for every layer.
    padding : {'zero', 'circular'}

    Returns
    -------
    loss : (N,) float32 ndarray
        :math:`\\sum_l w_l C_l^{-2} \\lVert G^l - T^l \\rVert_F^2` per tile.
    grad : (N, H, W, 3) float32 ndarray
        d loss[n] / d tiles[n] (same shape as ``tiles``).
    """
    _check_padding(padding)
    layers = gram_layers(model_dir=model_dir)
    tiles_arr = np.asarray(tiles)
    x = _check_tiles(tiles_arr, "tiles", _multiple(layers))
    if set(targets) != set(layers):
        raise ValueError(f"targets must have exactly the layers {layers} (got {sorted(targets)})")
    feeds = {"tiles": x}
    outputs = model_info(model_dir=model_dir)["models"][f"gram_{padding}"]["outputs"]
    for name in layers:
        target = np.ascontiguousarray(targets[name], dtype=np.float32)
        channels = outputs[f"gram_{name}"][-1]
        if target.ndim == 2:
            target = target[None]
        if target.shape[1:] != (channels, channels) or target.shape[0] not in (1, x.shape[0]):
            raise ValueError(f"targets[{name!r}] must be (N, {channels}, {channels}) or (1, {channels}, "
                             f"{channels}) (got {target.shape})")
        feeds[f"target_{name}"] = target
    if layer_weights is None:
        weights = np.ones(len(layers), np.float32)
    elif isinstance(layer_weights, dict):
        unknown = set(layer_weights) - set(layers)
        if unknown:
            raise ValueError(f"layer_weights has unknown layers {sorted(unknown)}; layers are {layers}")
        weights = np.array([layer_weights.get(name, 1.0) for name in layers], np.float32)
    else:
        weights = np.asarray(layer_weights, np.float32)
        if weights.shape != (len(layers),):
            raise ValueError(f"layer_weights must give {len(layers)} weights (got shape {weights.shape})")
    feeds["layer_weights"] = weights
    session = get_session(f"gram_loss_grad_{padding}", model_dir=model_dir, threads=threads, provider=provider)
    loss, grad = session.run(["loss", "grad"], feeds)
    grad = grad.transpose(0, 2, 3, 1)
    return loss, (grad[0] if tiles_arr.ndim == 3 else grad)


def lpips_distance(image0, image1, *, model_dir=None, threads=None, provider="auto"):
    """LPIPS-VGG perceptual distance (Zhang et al. 2018).

    Parameters
    ----------
    image0, image1 : (N, H, W, 3) or (H, W, 3) array_like
        sRGB-encoded RGB in [0, 1] (LPIPS was trained on such photos); the
        same shape, H and W multiples of 16.

    Returns
    -------
    distance : (N,) float32 ndarray, or float for single images
        0 for identical images; about 0.1-0.7 for visibly different ones.
    """
    a, b = np.asarray(image0), np.asarray(image1)
    if a.shape != b.shape:
        raise ValueError(f"image0 and image1 must have the same shape (got {a.shape} and {b.shape})")
    x0, x1 = _check_tiles(a, "image0", 16), _check_tiles(b, "image1", 16)
    session = get_session("lpips_vgg", model_dir=model_dir, threads=threads, provider=provider)
    distance = session.run(["distance"], {"image0": x0, "image1": x1})[0]
    return float(distance[0]) if a.ndim == 3 else distance
