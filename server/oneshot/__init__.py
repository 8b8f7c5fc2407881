"""One-shot capture: a single flash photo to a stationary SVBRDF tile by neural textural fitting.

Publication III (Aittala, Aila, Lehtinen 2016; the thesis, 6.3): find the
SVBRDF tile u whose renderings, lit as each of about 15 photo tiles around
the flash highlight was lit, have the same texture statistics as those tiles,

.. math::

    \\hat u = \\arg\\min_{\\tilde u} \\sum_k \\lVert T(R(P(\\tilde u); l_k)) - T(y_k) \\rVert
              + \\lambda\\, Q(P(\\tilde u))

with T the Gram matrices of VGG activations (:mod:`server.descriptor`), R the
renderer (:mod:`server.material`, isotropic GGX by default, the paper's
Blinn-Phong selectable) under tile k's near-field flash lighting l_k, Q the
stationarity priors and P the Fourier-domain preconditioner, solved by L-BFGS
coarse to fine. Because P is periodic the tile tiles seamlessly.

Modules, in the order of the pipeline:

- ``_setup``: working photo, homogeneous fit, highlight, tile placement and
  the input checks (:class:`NoHighlight`, clipped highlight, too small, not
  stationary);
- ``_maps``: channels (log albedos, roughness variable, height) to maps;
- ``_precondition``: the ``fourier`` preconditioner and the ``none`` and
  ``pyramid`` ablations;
- ``_data``: the fixed tile transform and the ``gram`` / ``spectrum``
  descriptors;
- ``_priors``: the stationarity priors;
- ``_fit``: the objective (descriptor gradient chained through
  :func:`server.material.render_with_vjp`: one shading pass per evaluation), L-BFGS with early stop, the result.

Public API: :func:`fit` (a :mod:`server.reconstruct` method), :func:`bench_run`
(the ``tools.bench`` adapter), :data:`DEFAULTS`, :data:`PRESETS`,
:class:`NoHighlight`.

Examples
--------
>>> from server.reconstruct import reconstruct
>>> result, files = reconstruct("oneshot", "flash.jpg", output="out/")   # doctest: +SKIP
"""

from ._fit import DEFAULTS, PRESETS, STEP_SCALES, bench_run, fit
from ._checks import NoHighlight

__all__ = ["DEFAULTS", "PRESETS", "STEP_SCALES", "NoHighlight", "bench_run", "fit"]
