"""SVBRDF capture: photographs of a flat surface in, texture maps out.

Subpackages (imports flow one way, web -> jobs -> science):

- :mod:`server.material` -- the SVBRDF container, BRDF models, the renderer
- :mod:`server.capture` -- photo decoding, EXIF, linearisation, alignment, checks
- :mod:`server.synth` -- procedural materials and synthetic captures
- :mod:`server.export` -- PNG, EXR, glTF, manifest, previews, zip
- :mod:`server.metrics` -- quality metrics against ground truth
- :mod:`server.descriptor` -- the ONNX texture descriptor (VGG Gram loss and its hand-written adjoint)
- :mod:`server.texsynth` -- tileable texture synthesis on the descriptor
- :mod:`server.reconstruct` -- the photos-to-result pipeline every front calls
"""

__version__ = "0.1.0"
