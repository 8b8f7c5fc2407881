"""Texture synthesis (Gatys et al. 2015) on the neural texture descriptor.

:func:`synthesize` turns an exemplar photo into a seamlessly tileable texture
of any size with the same Gram statistics (VGG relu1_1, pool1..pool4, see
:mod:`server.descriptor`), by L-BFGS-B with periodic boundaries.  It is
useful on its own (tileable textures for artists) and exercises the
descriptor's loss and hand-written gradient end to end.

Conventions: images are float32 (H, W, 3) linear RGB in [0, 1] (the
project's); the optimisation itself runs on sRGB-encoded values, the
encoding the network was trained on.  Sizes are multiples of 16.

The command line (``svbrdf texture-synth EXEMPLAR -o OUT.png --size 256``)
is :func:`add_arguments` + :func:`run`; :func:`main` runs it standalone.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
