__all__ = ["DEFAULT_ITERATIONS", "synthesize", "tile_preview"]

from ._synth import DEFAULT_ITERATIONS, synthesize, tile_preview
