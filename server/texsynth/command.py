"""``svbrdf texture-synth``: a seamlessly tileable texture from an exemplar photo."""

from server.texsynth._cli import add_arguments, run


def register(subparsers):
    """Add the ``texture-synth`` subcommand."""
    parser = subparsers.add_parser(
        "texture-synth", help="synthesise a seamlessly tileable texture from an exemplar photo",
        description="Gatys et al. texture synthesis (L-BFGS) on the ONNX texture descriptor; periodic output.")
    add_arguments(parser)
    parser.set_defaults(run=run)
