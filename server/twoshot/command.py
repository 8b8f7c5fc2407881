"""``svbrdf twoshot FLASH NOFLASH -o OUT``: the two-shot method from the command line.

A thin front over :func:`server.reconstruct.reconstruct` (decoding, checks,
camera from EXIF, export), with a tqdm progress bar on stderr; the options
are generated from the method's schema (:data:`server.methods.TWOSHOT_OPTIONS`).
"""

from __future__ import annotations

from pathlib import Path

from server.cli import add_reconstruction_arguments, run_reconstruction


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
    add_reconstruction_arguments(p, "twoshot")
    p.set_defaults(run=run)


def run(args):
    """Run the reconstruction for parsed ``args`` and print a summary."""
    for role, path in (("flash", args.flash), ("no-flash", args.noflash)):
        if not path.is_file():
            raise FileNotFoundError(f"the {role} photo {path} does not exist")

    def summary(result, written):
        rows, cols = result.svbrdf.shape
        return (f"{cols} x {rows} maps written to {args.output} ({len(written)} files) in "
                f"{result.info['timings']['total_s']:.1f} s; median confidence "
                f"{result.info['confidence']['median']:.2f}")

    run_reconstruction("twoshot", args, capture=args.flash, noflash=args.noflash,
                       stage_text=lambda stage, details: stage.replace("_", " "), summary=summary)
