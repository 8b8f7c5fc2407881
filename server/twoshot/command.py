"""``svbrdf twoshot FLASH NOFLASH -o OUT``: the two-shot method from the command line.

A thin front over :func:`server.reconstruct.reconstruct` (decoding, checks,
camera from EXIF, export), with a tqdm progress bar on stderr.
"""

from __future__ import annotations

from pathlib import Path

from server.cli import add_reconstruction_arguments, run_reconstruction

from .tiling import MIN_TILES


def register(subparsers):
    """Add the ``twoshot`` subcommand to the ``svbrdf`` parser."""
    p = subparsers.add_parser(
        "twoshot", help="reconstruct SVBRDF maps from a flash + no-flash photo pair",
        description="Two-shot capture (Aittala et al. 2015): a flash photo and a no-flash photo of the same "
                    "spot of a flat, stationary material (the same kind of texture everywhere), taken from the "
                    "same place, in; full-size maps (diffuse, specular, roughness, anisotropy, normals) as PNG, "
                    "EXR and glTF, a confidence map and the fitted master tile out.")
    p.add_argument("flash", type=Path, help="the flash photo (JPEG, PNG or HEIC)")
    p.add_argument("noflash", type=Path, help="the no-flash photo of the same spot")
    p.add_argument("-o", "--output", required=True, type=Path, help="result folder to write")
    p.add_argument("--tile", type=int, default=192, metavar="PX",
                   help="tile side at the working resolution (default 192; it should hold a few repetitions "
                        f"of the texture, and at least {MIN_TILES} tiles must fit)")
    p.add_argument("--working-side", type=int, default=1024, metavar="PX",
                   help="long side the photos are processed at (default 1024); maps come out at the photo size")
    p.add_argument("--model", choices=("ggx", "model_a"), default="ggx",
                   help="BRDF model of the fit: anisotropic GGX (default) or the paper's Model A lobe "
                        "(converted to GGX on export)")
    p.add_argument("--isotropic", action="store_true", help="do not fit anisotropy")
    p.add_argument("--no-refine", action="store_true", help="skip the Heeger-Bergen refinement step")
    p.add_argument("--priors", type=float, default=1.0, metavar="SCALE",
                   help="scale of the smoothness, curl and pointwise prior weights (default 1; 0 = none)")
    p.add_argument("--iterations", type=int, nargs=2, default=(10, 6), metavar=("INITIAL", "FINAL"),
                   help="Levenberg-Marquardt iterations of the initial and the final fit (default 10 6)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the matching (default 0)")
    add_reconstruction_arguments(p)
    p.set_defaults(run=run)


def run(args):
    """Run the reconstruction for parsed ``args`` and print a summary."""
    for role, path in (("flash", args.flash), ("no-flash", args.noflash)):
        if not path.is_file():
            raise FileNotFoundError(f"the {role} photo {path} does not exist")
    options = {"tile_px": args.tile, "working_side": args.working_side, "model": args.model,
               "anisotropic": not args.isotropic, "refine": not args.no_refine, "priors": args.priors,
               "initial_iterations": args.iterations[0], "final_iterations": args.iterations[1], "rng": args.seed}

    def summary(result, written):
        rows, cols = result.svbrdf.shape
        return (f"{cols} x {rows} maps written to {args.output} ({len(written)} files) in "
                f"{result.info['timings']['total_s']:.1f} s; median confidence "
                f"{result.info['confidence']['median']:.2f}")

    run_reconstruction("twoshot", args, noflash=args.noflash, options=options,
                       stage_text=lambda stage, details: stage.replace("_", " "), summary=summary)
