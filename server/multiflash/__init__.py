"""Multi-flash capture: a few hand-held flash photos of a flat sample in, per-pixel maps out.

Beyond the thesis. 2 to 12 flash photos from different places (no marker,
any order), an optional no-flash guide and optional known geometry
(``capture.json``). Three steps, one module each:

1. :mod:`~server.multiflash._register` -- marker-free registration: masked
   feature matches to the reference photo, robust homographies, the plane's
   pose from them and the focal length, refined jointly, then dense
   sub-pixel refinement; :mod:`~server.multiflash._rectify` resamples every
   photo onto one fronto-parallel texel grid (:mod:`~server.multiflash._observations`);
2. :mod:`~server.multiflash._fit` -- the per-pixel photometric fit over all
   observations of each texel (near point lights, exposures, the flash
   offset, clipped values as lower bounds, per-cluster priors);
3. :mod:`~server.multiflash._coverage` -- how many photos saw each texel and
   which half-vectors the highlights covered.

The method's skeleton: :mod:`~server.multiflash.options`,
:mod:`~server.multiflash.method` (:func:`fit`), :mod:`~server.multiflash.command`
(``svbrdf multiflash``).

Public API (loaded on first use)
--------------------------------
- :func:`fit` -- the method's entry point for :func:`server.reconstruct.reconstruct`
  (``"multiflash"``);
- :data:`DEFAULTS` -- its options' defaults.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(__name__, submod_attrs={"method": ["DEFAULTS", "fit"]})
