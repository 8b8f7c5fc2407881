"""VGG architectures, layer names and the weights container.

Layer names follow Gatys et al. and the thesis (3.5.1): block ``b`` (1..5)
has convolutions ``conv{b}_{i}``, each followed by ``relu{b}_{i}``, and ends
with ``pool{b}`` (2 x 2, stride 2).  Kernels are stored as ONNX/PyTorch
``(out, in, 3, 3)`` float32 cross-correlation kernels.  The input
normalisation maps an RGB image in [0, 1] to the network's input,
``(x - mean) / std`` per channel, so that every weight source (torchvision,
Keras/Caffe) is described in the same [0, 1] RGB frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np

ARCHITECTURES = {
    "vgg16": ((64, 64), (128, 128), (256, 256, 256), (512, 512, 512), (512, 512, 512)),
    "vgg19": ((64, 64), (128, 128), (256, 256, 256, 256), (512, 512, 512, 512), (512, 512, 512, 512)),
}
"""Output channels of each 3 x 3 convolution, per block."""

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
"""torchvision's input normalisation, RGB in [0, 1]."""

CAFFE_MEAN_RGB = (123.68 / 255.0, 116.779 / 255.0, 103.939 / 255.0)
CAFFE_STD = (1.0 / 255.0,) * 3
"""Caffe/Keras VGG normalisation (0..255 BGR minus the mean pixel) in the [0, 1] RGB frame."""

DEFAULT_LAYERS = ("relu1_1", "pool1", "pool2", "pool3", "pool4")
"""Gram layers of Gatys et al. (2015)."""

LPIPS_LAYERS = ("relu1_2", "relu2_2", "relu3_3", "relu4_3", "relu5_3")
"""Feature layers of LPIPS-VGG (Zhang et al. 2018), each with a learnt 1 x 1 linear layer."""


def layer_sequence(arch):
    """Every layer of a VGG feature extractor, in order.

    Parameters
    ----------
    arch : {'vgg16', 'vgg19'}

    Returns
    -------
    layers : list of tuple
        ``(name, kind, conv_index)`` with kind in ``{'conv', 'relu', 'pool'}``;
        ``conv_index`` counts convolutions from 0 (None for other kinds).
    """
    if arch not in ARCHITECTURES:
        raise ValueError(f"arch must be one of {sorted(ARCHITECTURES)} (got {arch!r})")
    layers = []
    index = 0
    for block, widths in enumerate(ARCHITECTURES[arch], start=1):
        for i in range(1, len(widths) + 1):
            layers.append((f"conv{block}_{i}", "conv", index))
            layers.append((f"relu{block}_{i}", "relu", index))
            index += 1
        layers.append((f"pool{block}", "pool", None))
    return layers


def check_layers(arch, layers):
    """Validate a layer list and return it ordered by depth (a tuple of names)."""
    order = {name: k for k, (name, _, _) in enumerate(layer_sequence(arch))}
    layers = tuple(layers)
    if not layers:
        raise ValueError("layers must name at least one layer")
    unknown = [name for name in layers if name not in order]
    if unknown:
        raise ValueError(f"unknown {arch} layers {unknown}; choose from {list(order)}")
    if len(set(layers)) != len(layers):
        raise ValueError(f"layers must not repeat (got {list(layers)})")
    return tuple(sorted(layers, key=order.__getitem__))


@dataclasses.dataclass(frozen=True)
class VGGWeights:
    """Pretrained VGG convolution weights and how to feed them.

    Parameters
    ----------
    arch : {'vgg16', 'vgg19'}
    kernels : tuple of (out, in, 3, 3) float32 ndarray
        One per convolution, in network order (13 for VGG-16, 16 for VGG-19);
        input channels of the first kernel are R, G, B.
    biases : tuple of (out,) float32 ndarray
    mean, std : tuple of 3 float
        Input normalisation ``(x - mean) / std`` for RGB ``x`` in [0, 1].
    lin : tuple of (C,) float32 ndarray, optional
        LPIPS linear-layer weights for :data:`LPIPS_LAYERS` (VGG-16 only).
    source : dict
        Provenance recorded in the manifest (name, version, file, sha256,
        licence, original weights).
    """

    arch: str
    kernels: tuple
    biases: tuple
    mean: tuple
    std: tuple
    lin: tuple | None = None
    source: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.arch not in ARCHITECTURES:
            raise ValueError(f"arch must be one of {sorted(ARCHITECTURES)} (got {self.arch!r})")
        blocks = ARCHITECTURES[self.arch]
        n_conv = sum(len(block) for block in blocks)
        if len(self.kernels) != n_conv or len(self.biases) != n_conv:
            raise ValueError(f"{self.arch} has {n_conv} convolutions; got {len(self.kernels)} kernels "
                             f"and {len(self.biases)} biases")
        fan_in = 3
        for k, (kernel, bias) in enumerate(zip(self.kernels, self.biases)):
            width = kernel.shape[0] if kernel.ndim == 4 else -1
            if kernel.shape != (width, fan_in, 3, 3) or bias.shape != (width,):
                raise ValueError(f"{self.arch} convolution {k}: expected a ({width}, {fan_in}, 3, 3) kernel and a "
                                 f"({width},) bias, got {kernel.shape} and {bias.shape}")
            if kernel.dtype != np.float32 or bias.dtype != np.float32:
                raise ValueError(f"{self.arch} convolution {k}: weights must be float32")
            if not (np.isfinite(kernel).all() and np.isfinite(bias).all()):
                raise ValueError(f"{self.arch} convolution {k}: weights contain NaN or infinity")
            fan_in = width
        if self.lin is not None:
            expected = [(self.channels(name),) for name in LPIPS_LAYERS]
            if [w.shape for w in self.lin] != expected:
                raise ValueError(f"LPIPS linear weights must have shapes {expected}, got {[w.shape for w in self.lin]}")

    @property
    def widths(self):
        """Output channels of every convolution, in order (a tuple of int)."""
        return tuple(kernel.shape[0] for kernel in self.kernels)

    @property
    def is_standard(self):
        """True when the widths are those of the published architecture."""
        return self.widths == tuple(w for block in ARCHITECTURES[self.arch] for w in block)

    def channels(self, name):
        """Number of channels of the named layer's output."""
        for layer, kind, index in layer_sequence(self.arch):
            if layer == name:
                if kind == "pool":
                    block = int(name[4:])
                    index = sum(len(b) for b in ARCHITECTURES[self.arch][:block]) - 1
                return self.widths[index]
        raise ValueError(f"unknown {self.arch} layer {name!r}; layers are conv{{b}}_{{i}}, relu{{b}}_{{i}}, "
                         "pool{b}")

    @classmethod
    def random(cls, arch="vgg16", *, widths=None, rng=None):
        """Random weights (He initialisation) for tests.

        Parameters
        ----------
        arch : {'vgg16', 'vgg19'}
            Layer structure (block and convolution counts).
        widths : sequence of int, optional
            Channels of each block (e.g. ``(4, 6, 8, 8, 8)`` for a tiny
            network); defaults to the real widths.
        rng : numpy.random.Generator or int, optional
        """
        rng = np.random.default_rng(rng)
        blocks = ARCHITECTURES[arch]
        widths = [b[0] for b in blocks] if widths is None else list(widths)
        if len(widths) != len(blocks):
            raise ValueError(f"widths must give {len(blocks)} block widths (got {widths})")
        kernels, biases = [], []
        fan_in = 3
        for width, block in zip(widths, blocks):
            for _ in block:
                scale = np.sqrt(2.0 / (9 * fan_in))
                kernels.append((rng.standard_normal((width, fan_in, 3, 3)) * scale).astype(np.float32))
                biases.append((0.1 * rng.standard_normal(width)).astype(np.float32))
                fan_in = width
        return cls(arch=arch, kernels=tuple(kernels), biases=tuple(biases), mean=IMAGENET_MEAN, std=IMAGENET_STD,
                   source={"name": "random (He initialisation)", "widths": list(widths)})
