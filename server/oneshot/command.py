"""``svbrdf oneshot FLASH -o OUT``: the one-shot method from the command line.

A thin front over :func:`server.reconstruct.reconstruct` (decoding, checks,
camera from EXIF, export), with a tqdm progress bar on stderr.
"""

from __future__ import annotations

import functools
from pathlib import Path

from server.cli import add_reconstruction_arguments, parse_size, run_reconstruction

from ._fit import DEFAULTS, PRESETS


def _pixel(text):
    import argparse

    try:
        row, col = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ROW,COL pixel coordinates like 120,160 (got {text!r})") from None
    return row, col


def register(subparsers):
    """Add the ``oneshot`` subcommand to the ``svbrdf`` parser."""
    quick = PRESETS["quick"]
    p = subparsers.add_parser(
        "oneshot", help="reconstruct a tileable SVBRDF from one flash photo",
        description="One-shot capture (Aittala et al. 2016): one flash photo of a flat, stationary material (the same "
                    "kind of texture everywhere), taken head-on, in; a seamlessly tileable SVBRDF tile (diffuse, "
                    "specular, roughness, normals) as PNG, EXR and glTF, maps tiled to a larger size, and the photo "
                    "with the re-rendered tiles overlaid, out.")
    p.add_argument("flash", type=Path, help="the flash photo (JPEG, PNG or HEIC)")
    p.add_argument("-o", "--output", required=True, type=Path, help="result folder to write")
    p.add_argument("--quick", action="store_true",
                   help=f"quick preset: {quick['n_tiles']} tiles, {quick['iterations'][0]} + {quick['iterations'][1]} "
                        "iterations (about a minute on 2 cores)")
    p.add_argument("--tiles", type=int, default=None, metavar="N",
                   help=f"number of photo tiles around the highlight (default {DEFAULTS['n_tiles']})")
    p.add_argument("--tile", type=int, default=None, metavar="PX",
                   help="tile side at the working resolution, a multiple of 32 with 2 levels (default "
                        f"{DEFAULTS['tile']}); it should hold a few repetitions of the texture")
    p.add_argument("--working-side", type=int, default=None, metavar="PX",
                   help=f"long side the photo is reduced to (default {DEFAULTS['working_side']})")
    p.add_argument("--levels", type=int, default=None, help=f"coarse-to-fine scales (default {DEFAULTS['levels']})")
    p.add_argument("--iterations", type=int, nargs="+", default=None, metavar="N",
                   help="L-BFGS iterations per level, coarse to fine (default "
                        f"{' '.join(map(str, DEFAULTS['iterations']))})")
    p.add_argument("--max-seconds", type=float, default=None, help="time limit of the optimisation")
    p.add_argument("--model", choices=("ggx", "blinn_phong"), default=None,
                   help="BRDF model of the fit: isotropic GGX (default) or the paper's Blinn-Phong "
                        "(converted to GGX on export)")
    p.add_argument("--specular", choices=("grey", "rgb"), default=None,
                   help="specular albedo: grey (default; dielectrics) or RGB (coloured metals)")
    p.add_argument("--highlight", type=_pixel, default=None, metavar="ROW,COL",
                   help="pixel of the flash highlight in the photo (default: found by a homogeneous fit)")
    p.add_argument("--preconditioner", choices=("fourier", "none", "pyramid"), default=None,
                   help="variables of the optimiser (default fourier; the others are ablations)")
    p.add_argument("--descriptor", choices=("gram", "spectrum"), default=None,
                   help="texture descriptor (default gram: VGG Gram matrices; spectrum is an ablation)")
    p.add_argument("--prior", type=float, default=None, metavar="WEIGHT",
                   help=f"weight of the stationarity prior (default {DEFAULTS['prior_weight']})")
    p.add_argument("--no-prior", action="store_true", help="no stationarity prior (ablation)")
    p.add_argument("--expand", type=functools.partial(parse_size, minimum=1), default=None, metavar="WxH",
                   help="size of the tiled maps written to expanded/ (default: the working photo's size)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the starting noise (default 0)")
    add_reconstruction_arguments(p)
    p.set_defaults(run=run)


def options_from_args(args):
    """The :func:`server.oneshot.fit` options of parsed ``args`` (unset flags keep the preset's values)."""
    options = {"preset": "quick" if args.quick else "default", "rng": args.seed}
    for flag, name in (("tiles", "n_tiles"), ("tile", "tile"), ("working_side", "working_side"), ("levels", "levels"),
                       ("max_seconds", "max_seconds"), ("model", "model"), ("specular", "specular"),
                       ("highlight", "highlight"), ("preconditioner", "preconditioner"),
                       ("descriptor", "descriptor"), ("prior", "prior_weight")):
        value = getattr(args, flag)
        if value is not None:
            options[name] = value
    if args.expand is not None:
        width, height = args.expand
        options["expand"] = (height, width)
    if args.iterations is not None:
        options["iterations"] = args.iterations[0] if len(args.iterations) == 1 else tuple(args.iterations)
    if args.no_prior:
        if args.prior not in (None, 0):
            raise ValueError("--no-prior and --prior WEIGHT contradict each other; give one")
        options["prior_weight"] = 0.0
    return options


def run(args):
    """Run the reconstruction for parsed ``args`` and print a summary."""
    if not args.flash.is_file():
        raise FileNotFoundError(f"the flash photo {args.flash} does not exist")

    def summary(result, written):
        info = result.info
        rows, cols = result.svbrdf.shape
        return (f"{cols} x {rows} tile from {len(info['tiles'])} photo tiles, {info['iterations']} iterations, "
                f"written to {args.output} ({len(written)} files) in {info['timings']['total_s']:.1f} s; "
                f"final loss {info['loss_curve'][-1]:.4f}")

    run_reconstruction("oneshot", args, options=options_from_args(args), stage_text=_stage_text, summary=summary)


def _stage_text(stage, details):
    if "iteration" in details:
        return f"level {details['level'] + 1} iteration {details['iteration']} loss {details['loss']:.4f}"
    return stage
