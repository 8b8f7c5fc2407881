"""``python -m tools.bench.multiflash``: the multi-flash benchmark from the command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tools.bench.multiflash.cases import FAMILIES
from tools.bench.multiflash.runner import (DEFAULT_KS, DEFAULT_OUT, DEFAULT_PHOTO_SIZE, DEFAULT_SEEDS, METHOD, TRIVIAL,
                                           run_multiflash)

QUICK_FAMILIES = ("bumpy_plastic", "woven_fabric")
"""Families of ``--quick``."""
QUICK_KS = (2, 5)
QUICK_SEEDS = (0,)
QUICK_PHOTO_SIZE = (512, 384)
"""(width, height) of the photos of ``--quick``."""


def _size(text):
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if width < 16 or height < 16:
        raise argparse.ArgumentTypeError(f"photos must be at least 16x16, got {text!r}")
    return width, height


def build_parser():
    """The argument parser of :func:`main`."""
    parser = argparse.ArgumentParser(
        prog="python -m tools.bench.multiflash",
        description="Hand-held multi-flash captures of every material family (server.synth.synth_handheld), "
                    "reconstructed by the product's pipeline and by the trivial answers, mapped onto the truth "
                    "and scored under held-out lights; writes multiflash.json, multiflash.md and contact_sheet.png.")
    parser.add_argument("--quick", action="store_true",
                        help=f"smoke run: families {', '.join(QUICK_FAMILIES)}, K {list(QUICK_KS)}, seeds "
                             f"{list(QUICK_SEEDS)}, {QUICK_PHOTO_SIZE[0]}x{QUICK_PHOTO_SIZE[1]} photos "
                             "(explicit options win)")
    parser.add_argument("--families", nargs="+", choices=FAMILIES, default=None, help="families (default: all)")
    parser.add_argument("--k", nargs="+", type=int, default=None, dest="ks",
                        help=f"numbers of flash photos (default {' '.join(map(str, DEFAULT_KS))})")
    parser.add_argument("--seeds", nargs="+", type=int, default=None,
                        help=f"seeds (default {' '.join(map(str, DEFAULT_SEEDS))})")
    parser.add_argument("--size", type=_size, default=None, metavar="WIDTHxHEIGHT",
                        help=f"photo size (default {DEFAULT_PHOTO_SIZE[0]}x{DEFAULT_PHOTO_SIZE[1]})")
    parser.add_argument("--method", default=METHOD, help=f"the photo method under test (default {METHOD})")
    parser.add_argument("--no-method", action="store_true", help="only the trivial answers (and --oracle)")
    parser.add_argument("--trivial", nargs="*", choices=TRIVIAL, default=list(TRIVIAL),
                        help="trivial answers (default all)")
    parser.add_argument("--oracle", action="store_true",
                        help="also score the oracle: the truth on another grid, the scoring's own floor")
    parser.add_argument("--geometry", action="store_true",
                        help="give the method the capture.json (true camera and flash positions, metres)")
    parser.add_argument("--no-lpips", action="store_true", help="skip the LPIPS figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("-o", "--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    return parser


def main(argv=None):
    """Command-line entry; returns the exit status (1 if any run failed, 2 for a method that is not registered)."""
    args = build_parser().parse_args(argv)
    quick = args.quick
    try:
        report = run_multiflash(
            args.out, families=args.families or (list(QUICK_FAMILIES) if quick else None),
            ks=args.ks or (QUICK_KS if quick else DEFAULT_KS),
            seeds=args.seeds or (QUICK_SEEDS if quick else DEFAULT_SEEDS),
            photo_size=args.size or (QUICK_PHOTO_SIZE if quick else DEFAULT_PHOTO_SIZE),
            method=None if args.no_method else args.method, trivial=args.trivial, oracle=args.oracle,
            lpips=not args.no_lpips, geometry=args.geometry, progress=not args.no_progress,
            settings={"argv": sys.argv[1:] if argv is None else list(argv)})
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    failed = [r for r in report["runs"] if r["status"] != "ok"]
    print(f"{len(report['runs'])} runs, {len(failed)} failed; wrote {args.out / 'multiflash.json'}, "
          f"{args.out / 'multiflash.md'} and {args.out / 'contact_sheet.png'}")
    return 1 if failed else 0
