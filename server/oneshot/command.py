"""``svbrdf oneshot FLASH -o OUT``: the one-shot method from the command line.

A thin front over :func:`server.reconstruct.reconstruct` (decoding, checks,
camera from EXIF, export), with a tqdm progress bar on stderr; the options
are generated from the method's schema (:data:`server.methods.ONESHOT_OPTIONS`).
"""

from __future__ import annotations

from pathlib import Path

from server.cli import add_reconstruction_arguments, run_reconstruction

from ._fit import PRESETS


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
    p.add_argument("--quick", action="store_const", dest="option_preset", const="quick",
                   help=f"the quick preset, same as --preset quick: {quick['n_tiles']} tiles and a "
                        f"{quick['max_seconds']:.0f} s optimisation budget (under a minute on 2 cores)")
    add_reconstruction_arguments(p, "oneshot")
    p.set_defaults(run=run)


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

    run_reconstruction("oneshot", args, capture=args.flash, stage_text=_stage_text, summary=summary)


def _stage_text(stage, details):
    if "iteration" in details:
        return f"level {details['level'] + 1} iteration {details['iteration']} loss {details['loss']:.4f}"
    return stage
