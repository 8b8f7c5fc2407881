"""One-shot capture: a single flash photo to a stationary SVBRDF tile by neural textural fitting.

Publication III (Aittala, Aila, Lehtinen 2016; the thesis, 6.3): find the
SVBRDF tile u whose renderings, lit as each of about 15 photo tiles around
the flash highlight was lit, have the same texture statistics as those tiles,

.. math::

    \\hat u = \\arg\\min_{\\tilde u} \\sum_k \\lVert T(R(P(\\tilde u); l_k)) - T(y_k) \\rVert
              + \\lambda\\, Q(P(\\tilde u))

with T the Gram matrices of VGG activations (:mod:`server.descriptor`), R the
renderer (:mod:`server.material`, GGX by default, anisotropic where the
highlight is elongated, the paper's Blinn-Phong selectable) under tile k's
near-field flash lighting l_k, Q the stationarity priors and P the
Fourier-domain preconditioner, solved by L-BFGS coarse to fine. Because P is periodic the tile tiles seamlessly.

The method's skeleton: ``options`` (what it accepts, the presets),
``method`` (:func:`fit`, the one entry point), ``command`` (``svbrdf
oneshot``), and its steps, in the order of the pipeline:

- ``_working``: the working photo and its pixel <-> plane-offset conversions;
- ``_homogeneous``: the homogeneous fit and the flash lighting over its mirror point;
- ``_specular_colour``: grey or RGB specular, from the highlight's colour;
- ``_anisotropy``: isotropic or anisotropic lobe, from the highlight's elongation;
- ``_texture_scale``, ``_tiles``: the texture's lattice and scale in the photo, the tile size (whole lattice
  cells for a periodic texture) and its placement;
- ``_start_tile``: the photo's materials (colour clusters, metalness per material) and the start tile cut
  from the photo;
- ``_checks``: the input checks (:class:`NoHighlight`, clipped highlight, too small; not stationary is
  :func:`server.capture.stationarity_map`);
- ``_problem``: all of the above as one problem (:func:`build_problem`);
- ``_maps``: channels (log albedos, roughness variable, height, anisotropy vector) to maps;
- ``_precondition``: the ``fourier`` preconditioner and the ``none`` and
  ``pyramid`` ablations;
- ``_data``: the fixed tile transform and the ``gram`` / ``spectrum``
  descriptors;
- ``_priors``: the stationarity priors;
- ``_fit``: the objective (descriptor gradient chained through
  :func:`server.material.render_with_vjp`: one shading pass per evaluation) and L-BFGS with early stop;
- ``method``: the levels coarse to fine and the result.

Public API (loaded on first use): :func:`fit` (a :mod:`server.reconstruct`
method), :data:`DEFAULTS`, :data:`PRESETS`, :data:`STEP_SCALES`,
:class:`NoHighlight`.

Examples
--------
>>> from server.reconstruct import reconstruct
>>> result, files = reconstruct("oneshot", "flash.jpg", "out/")   # doctest: +SKIP
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__, submod_attrs={"method": ["DEFAULTS", "fit"], "options": ["PRESETS", "STEP_SCALES"],
                            "_checks": ["NoHighlight"]})
