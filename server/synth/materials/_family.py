"""The machinery every family shares: the ``@_family`` wrapper, parameter checks and map assembly.

:func:`_family` validates ``shape`` and ``rng``, turns ``rng`` into a Generator and
records the provenance (``family``, ``params``, ``seed``) in the metadata. The
checks raise a ``ValueError`` naming the parameter and its allowed values.
:func:`_build` clips the maps to their valid ranges and makes a float32
:class:`~server.material.svbrdf.SVBRDF` whose normals come from the height field.
"""

from __future__ import annotations

import functools
import inspect

import numpy as np

from server.material.microfacet import MIN_ROUGHNESS
from server.material.svbrdf import SVBRDF
from server.synth._noise import as_generator, height_to_normal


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
