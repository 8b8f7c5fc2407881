__all__ = ["DEFAULT_ITERATIONS", "add_arguments", "main", "run", "synthesize", "tile_preview"]

from ._cli import add_arguments, main, run
from ._synth import DEFAULT_ITERATIONS, synthesize, tile_preview
