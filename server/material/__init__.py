"""SVBRDF maps, BRDF models and the one renderer (numpy only).

Public API
----------
- :class:`SVBRDF`, :data:`MAP_NAMES` -- the maps container, and
  :func:`plausible_albedo`, albedo estimates brought to a plausible scale (``svbrdf.py``)
- :class:`Camera`, :class:`PointLight`, :func:`flash_light`,
  :data:`DEFAULT_FOCAL_35MM` -- capture geometry (``geometry.py``)
- :func:`render`, :func:`render_jacobian`, :func:`render_vjp`, :func:`render_with_vjp`,
  :func:`render_flash`, :func:`brdf` -- the renderer (``render.py``)
- :data:`BRDF_MODELS` -- the model registry, name -> module (``registry.py``; one
  file per model: ``ggx.py``, ``blinn_phong.py``, ``model_a.py``); shared maths in
  ``microfacet.py``, which also states the frame convention (f_r excludes the
  cosine; the renderer multiplies by max(0, n.wi))
- :func:`to_ggx` -- convert a paper-model SVBRDF to GGX maps (``convert.py``)

Shared by the photometric fits (import the modules by name):
``parameters.py`` (the unconstrained per-texel parameters, their ranges and
the chain rule of the renderer's Jacobian), ``heights.py``
(``integrable_slopes``: normals of a height field), ``ambient.py`` (the room
light of a no-flash guide), ``uncertainty.py`` (the noise model and the
Laplace confidence summary).
"""

from .convert import to_ggx
from .geometry import DEFAULT_FOCAL_35MM, Camera, PointLight, flash_light
from .registry import BRDF_MODELS
from .resample import resample_tile
from .render import brdf, render, render_flash, render_jacobian, render_vjp, render_with_vjp
from .svbrdf import MAP_NAMES, SVBRDF, plausible_albedo

__all__ = [
    "BRDF_MODELS", "DEFAULT_FOCAL_35MM", "MAP_NAMES", "SVBRDF", "Camera", "PointLight", "resample_tile",
    "brdf", "flash_light", "plausible_albedo", "render", "render_flash", "render_jacobian", "render_vjp",
    "render_with_vjp", "to_ggx",
]
