"""The neural texture descriptor: VGG Gram matrices, their loss and gradient, LPIPS.

Gatys et al. (2015) describe a texture by the Gram matrices of a pretrained
VGG's activations (the thesis, 6.3.1); Publication III compares renderings
with photo tiles through them.  onnxruntime runs graphs forward only, so the
gradient is a graph of its own, written by hand (docs/descriptor.md).  The
graphs are built by :func:`export_models` (``svbrdf export-models``) into
``onnx_models/``; this package runs them on numpy arrays.

Conventions, stated once:

- Images are float32 ``(N, H, W, 3)`` (or one ``(H, W, 3)``) RGB in
  [0, 1], H and W multiples of 16 (four 2 x 2 poolings).  The graphs
  themselves take NCHW.
- Colour: the network was trained on sRGB-encoded photos, so pass
  sRGB-encoded values (``server.texsynth`` does); a caller working in linear
  radiance applies its own fixed transform to photos and renderings alike
  (Publication III: per-tile mean subtraction and contrast normalisation).
- The input normalisation ``(x - mean) / std`` of the weights (ImageNet's
  for torchvision, the Caffe mean pixel for Keras files) is inside the
  graphs and recorded in the manifest.
- Layers: ``relu1_1, pool1, pool2, pool3, pool4`` by default, VGG with
  **average** pooling (cleaner gradients than max pooling, Gatys et al.).
- Gram matrix of layer l with activations :math:`F` (C, M = h w):
  :math:`G_{ij} = \\frac{1}{M} \\sum_p F_{ip} F_{jp}` (the mean, eq. 6.1).
- Loss per tile: :math:`L = \\sum_l \\frac{w_l}{C_l^2} \\lVert G^l - T^l
  \\rVert_F^2` (Gatys et al.'s :math:`E_l` times 4, with
  :math:`w_l = 1`).
- Padding: ``zero`` (VGG's, for photo tiles) or ``circular`` (periodic
  boundaries, for tileable textures: Gram matrices are then invariant to
  circular shifts by multiples of :math:`2^k` at a layer after k poolings,
  and ``relu1_1`` to any shift).  The gradient is exact for both.
- LPIPS-VGG (:func:`lpips_distance`): VGG-16 with max pooling, as trained.

Examples
--------
>>> from server.descriptor import gram_matrices, gram_loss_grad  # doctest: +SKIP
>>> photo_grams = gram_matrices(photo_tiles)                     # doctest: +SKIP
>>> loss, grad = gram_loss_grad(render_tiles, photo_grams)       # doctest: +SKIP
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
