"""The BRDF model registry: :data:`BRDF_MODELS`, one line per model file.

Registration is explicit, by name = file name. The renderer looks models up here; the package
re-exports the registry as :data:`server.material.BRDF_MODELS`.

>>> from server.material.registry import BRDF_MODELS
>>> sorted(BRDF_MODELS)
['blinn_phong', 'ggx', 'model_a']
"""

from . import blinn_phong, ggx, model_a

BRDF_MODELS = {
    "ggx": ggx,
    "blinn_phong": blinn_phong,
    "model_a": model_a,
}
"""Registered BRDF models by name (= file name). Each module provides ``NAME``,
``ANISOTROPIC``, ``parameters(metadata)`` and ``lobe(h, wi, wo, alpha_t,
alpha_b, *, params, grad=False)``."""

__all__ = ["BRDF_MODELS"]
