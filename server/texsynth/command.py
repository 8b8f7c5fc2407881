"""Command-line front of texture synthesis (``svbrdf texture-synth``)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from server.command_line import check_input_file, check_output_file, parse_size, run_command
from server.texsynth._synth import DEFAULT_ITERATIONS, synthesize, tile_preview


def _size(text):
    width, height = parse_size(text, minimum=32, multiple=16, square=True)
    return height, width  # (rows, cols)


def add_arguments(parser):
    """Add the ``texture-synth`` arguments to an argparse parser."""
    parser.add_argument("exemplar", type=Path, help="exemplar photo (JPEG, PNG, HEIC; sRGB)")
    parser.add_argument("-o", "--output", required=True, type=Path, help="PNG file to write (sRGB, tileable)")
    parser.add_argument("--size", type=_size, default=(256, 256),
                        help="result size N or WIDTHxHEIGHT, multiples of 16 (default 256)")
    parser.add_argument("--iterations", type=int, default=DEFAULT_ITERATIONS,
                        help=f"L-BFGS iterations (default {DEFAULT_ITERATIONS})")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the starting noise (default 0)")
    parser.add_argument("--exemplar-scale", type=float, default=1.0,
                        help="resize the exemplar by this factor first; features keep their size in pixels, "
                             "so this sets the texture's scale (default 1)")
    parser.add_argument("--linear", action="store_true", help="the exemplar file is linear already (no sRGB curve)")
    parser.add_argument("--threads", type=int, default=None, help="onnxruntime threads (default: all cores)")
    parser.add_argument("--preview", action="store_true",
                        help="also write OUTPUT_tiled.png (2 x 2 copies, to check seams) and OUTPUT_loss.json")
    return parser


def _load(path, scale, linear):
    from PIL import Image

    from server.capture import load_photo, srgb_to_linear

    photo = load_photo(path, colorspace="linear" if linear else "srgb")
    image = photo.linear
    if scale != 1.0:
        encoded = np.asarray(photo.srgb, dtype=np.float32)
        encoded = encoded / 255.0 if photo.srgb.dtype == np.uint8 else encoded
        rows, cols = (max(1, round(n * scale)) for n in image.shape[:2])
        channels = [np.asarray(Image.fromarray(encoded[:, :, k]).resize((cols, rows), Image.LANCZOS))
                    for k in range(3)]
        image = srgb_to_linear(np.clip(np.stack(channels, axis=2), 0.0, 1.0))
    return image


def _check(args):
    """Check the arguments before any work (:class:`~server.command_line.CommandError`, one line)."""
    check_input_file(args.exemplar, name="exemplar")
    check_output_file(args.output, (".png",), name="-o/--output")
    if not 0.05 <= args.exemplar_scale <= 4.0:
        raise ValueError(f"--exemplar-scale must be in [0.05, 4] (got {args.exemplar_scale})")
    if args.iterations < 1:
        raise ValueError(f"--iterations must be at least 1 (got {args.iterations})")
    if args.threads is not None and args.threads < 1:
        raise ValueError(f"--threads must be at least 1 (got {args.threads})")


def run(args):
    """Run ``texture-synth`` for parsed arguments; returns the one-line summary it printed."""
    from tqdm import tqdm

    from server.capture import linear_to_srgb
    from PIL import Image

    _check(args)
    exemplar = _load(args.exemplar, args.exemplar_scale, args.linear)
    rows, cols = args.size
    bar = tqdm(total=args.iterations, desc="texture-synth", unit="it", file=sys.stderr)

    def progress(iteration, loss):
        bar.update(iteration - bar.n)
        bar.set_postfix_str(f"loss {loss:.4g}")

    start = time.perf_counter()
    try:
        image, curve = synthesize(exemplar, size=(rows, cols), iterations=args.iterations, rng=args.seed,
                                  progress=progress, threads=args.threads)
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    encoded = np.round(linear_to_srgb(image) * 255).astype(np.uint8)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(encoded).save(args.output)
    if args.preview:
        stem = args.output.with_suffix("")
        Image.fromarray(tile_preview(encoded)).save(f"{stem}_tiled.png")
        Path(f"{stem}_loss.json").write_text(json.dumps({"loss": curve.tolist(), "seconds": seconds}) + "\n")
    summary = (f"texture-synth: {cols}x{rows} tileable texture from {args.exemplar.name} in {seconds:.1f} s "
               f"({len(curve) - 1} iterations, loss {curve[0]:.4g} -> {curve[-1]:.4g}) written to {args.output}")
    print(summary)
    return summary


def register(subparsers):
    """Add the ``texture-synth`` subcommand."""
    parser = subparsers.add_parser(
        "texture-synth", help="synthesise a seamlessly tileable texture from an exemplar photo",
        description="Gatys et al. texture synthesis (L-BFGS) on the ONNX texture descriptor; periodic output.")
    add_arguments(parser)
    parser.set_defaults(run=run)


def main(argv=None):
    """Standalone entry point (``python -m server.texsynth``); returns the exit status."""
    parser = add_arguments(argparse.ArgumentParser(prog="texture-synth", description=
                                                   "Gatys et al. texture synthesis on the ONNX descriptor: a "
                                                   "seamlessly tileable texture that looks like the exemplar."))
    return run_command(run, parser.parse_args(argv), name="texture-synth", errors=(ValueError, OSError))
