"""Two-shot SVBRDF capture (Publication II): a flash photo and a no-flash guide in, full-size maps out.

The method assumes a *stationary* material: every tile of the photo shows the
same kind of texture, under a different flash light direction. It summarises
all tiles in one master tile and copies the answer back (the thesis, 6.2;
docs/twoshot.md). Five steps, one module each:

1. :mod:`~server.twoshot.tiling` (working resolution and tile grid; the
   tile size in ``_tile_size``, the master tile in ``_master``, the input
   checks in ``_checks``, the vignetting in ``_vignetting``) and
   :mod:`~server.twoshot.transport` -- BRIEF descriptors of the
   blurred guide, PatchMatch matching of every master-tile pixel into every
   tile, and the flash tiles permuted into the master's structure (an
   observation stack with one light and view direction per observation);
2. :mod:`~server.twoshot.initial_fit` -- one Levenberg-Marquardt fit of the
   whole tile with pointwise, smoothness and curl priors and sparse
   Jacobians (:mod:`~server.twoshot._lm`);
3. :mod:`~server.twoshot.refine` -- the fit relit under each tile's light and
   sharpened by seeded Heeger-Bergen synthesis on a steerable pyramid, with
   the flash tile as the exemplar;
4. :mod:`~server.twoshot.final_fit` -- the fit again on the refined stack,
   plus a Laplace-approximation confidence map (the thesis, 7.1);
5. :mod:`~server.twoshot.reverse` -- reverse matches from every pixel into the
   master tile, a mode-filtered transport map, and values and gradients fused
   by a screened Poisson solve.

Conventions: images and maps are float32 linear RGB; pixel coordinates are
(row, col) of the working image (the flash photo scaled to at most
``working_side`` pixels on the long side); world geometry is that of
:mod:`server.material.geometry` (camera at (0, 0, 1), flash at the camera).
Albedos are relative (the flash power and the exposure are unknown): the
flash is given intensity 1.

The method's skeleton: :mod:`~server.twoshot.options` (what it accepts),
:mod:`~server.twoshot.method` (:func:`fit`, the one entry point),
:mod:`~server.twoshot.command` (``svbrdf twoshot``), and one module per step.

Public API (loaded on first use)
--------------------------------
- :func:`fit` -- the method's entry point for :func:`server.reconstruct.reconstruct`
  (``"twoshot"``), also usable directly on a :class:`server.capture.Capture`;
- :data:`DEFAULTS` -- its options' defaults;
- :class:`NoHighlight`, :class:`TooFewTiles` -- its own capture errors.

Examples
--------
>>> from server.reconstruct import reconstruct
>>> result, files = reconstruct("twoshot", "flash.jpg", "out/", guide="noflash.jpg")   # doctest: +SKIP
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__, submod_attrs={"method": ["DEFAULTS", "fit"], "_checks": ["NoHighlight"], "tiling": ["TooFewTiles"]})
