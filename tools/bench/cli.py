"""The command line: ``python -m tools.bench`` (run from the repository root; ``--help`` lists the options)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from server.command_line import parse_size
from server.synth import standard_benchmark_set

from tools.bench.downloads import DOWNLOADS_SIZE, download_sizes, markdown_line, write_downloads_report
from tools.bench.inputs import DEFAULT_REAL
from tools.bench.registry import add_ablation, describe, names
from tools.bench.runner import DEFAULT_OUT, DEFAULT_SIZE, run_bench

QUICK_SIZE = (384, 512)
"""(rows, cols) of ``--quick``: the smallest pair the product's checks accept (384 px on the short side)."""
QUICK_MATERIALS = ("plastic_red", "fabric_red_plain")
"""Synthetic cases of ``--quick``."""
QUICK_REAL_MAX_SIDE = 512
"""Long side in pixels of the real photos of ``--quick`` (4:3 photos then have the 384 px short side the checks ask of a pair)."""


def _names(text):
    return [n.strip() for n in text.split(",") if n.strip()]


def _seeds(text):
    try:
        seeds = int(text)
    except ValueError:
        seeds = 0
    if seeds < 1:
        raise argparse.ArgumentTypeError(f"expected a positive whole number (got {text!r})")
    return seeds


def _ablation(text):
    """``NAME=METHOD:JSON`` -> (name, method, options)."""
    name, _, rest = text.partition("=")
    method, _, options = rest.partition(":")
    try:
        options = json.loads(options) if options.strip() else {}
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"expected NAME=METHOD:JSON ({error}; got {text!r})") from None
    if not name or not method or not isinstance(options, dict):
        raise argparse.ArgumentTypeError(f"expected NAME=METHOD:JSON with a JSON object (got {text!r})")
    return name.strip(), method.strip(), options


def build_parser():
    """The argument parser of :func:`main`."""
    parser = argparse.ArgumentParser(
        prog="python -m tools.bench",
        description="Run every registered SVBRDF method on the seeded synthetic benchmark captures "
                    "(server.synth.standard_benchmark_set) and on the real photos in tests/data/real/, "
                    "and write bench.json, bench.md and error-map images.",
        epilog=f"Methods: {', '.join(names())}. Example: python -m tools.bench --quick")
    parser.add_argument("--quick", action="store_true",
                        help=f"tiny smoke run: {QUICK_SIZE[1]}x{QUICK_SIZE[0]} captures of {', '.join(QUICK_MATERIALS)}, "
                             f"the first real photo of each folder at <= {QUICK_REAL_MAX_SIDE} px "
                             "(explicit --size/--materials win)")
    parser.add_argument("--methods", type=_names, default=None, metavar="M[,M...]",
                        help="methods to run (default: all registered; see --list)")
    parser.add_argument("--ablation", type=_ablation, action="append", default=[], metavar="NAME=METHOD:JSON",
                        help="also run METHOD with the options of the JSON object under NAME (repeatable), e.g. "
                             "oneshot-short=oneshot:'{\"iterations\": 40}'; NAME joins --methods")
    parser.add_argument("--materials", type=_names, default=None, metavar="NAME[,NAME...]",
                        help="synthetic cases to use (default: all; see --list); 'none' for real inputs only")
    parser.add_argument("--size", type=parse_size, default=None, metavar="WIDTHxHEIGHT",
                        help=f"size of the synthetic captures (default {DEFAULT_SIZE[1]}x{DEFAULT_SIZE[0]})")
    parser.add_argument("--seeds", type=_seeds, default=1, metavar="N",
                        help="capture every synthetic case with N capture seeds (sensor noise and misalignment "
                             "drawn anew, the material the case's; seed 0 is the standard set's), reporting the "
                             "per-seed figures and their means (default 1)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT}/)")
    parser.add_argument("--real", type=Path, default=DEFAULT_REAL,
                        help="folder of the real inputs (default tests/data/real of the repository)")
    parser.add_argument("--no-real", action="store_true", help="skip the real inputs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--list", action="store_true", help="list the methods and synthetic cases, and exit")
    parser.add_argument("--downloads", action="store_true",
                        help="only the download-size case (tools.bench.downloads): result.zip, material.glb and "
                             "disk use of one two-shot job on a 12 MP synthetic pair at default settings; writes "
                             "downloads.json and downloads.md")
    return parser


def main(argv=None):
    """Command-line entry; returns the exit status (1 if any run failed)."""
    args = build_parser().parse_args(argv)
    size = args.size[::-1] if args.size else (QUICK_SIZE if args.quick else DEFAULT_SIZE)   # (rows, cols)
    for name, method, options in args.ablation:
        add_ablation(name, method, options)
    if args.list:
        for name in names():
            meta = describe(name)
            print(f"method   {name:22s} {meta['kind']:5s} {meta['description']}")
        for case in standard_benchmark_set(size if args.size else DEFAULT_SIZE):
            print(f"material {case.name:20s} {case.material_fn.__name__} seed {case.seed}")
        return 0
    if args.downloads:
        report = download_sizes(args.out, size=args.size[::-1] if args.size else DOWNLOADS_SIZE)
        json_path, md_path = write_downloads_report(args.out, report)
        print(markdown_line(report), end="")
        print(f"wrote {json_path} and {md_path}")
        return 0 if report["state"] == "succeeded" else 1
    materials = args.materials or (list(QUICK_MATERIALS) if args.quick else None)
    if materials == ["none"]:
        materials = []
    methods = args.methods
    if methods is not None:
        methods += [name for name, _, _ in args.ablation if name not in methods]
    report = run_bench(args.out, methods=methods, materials=materials, size=size, seeds=args.seeds,
                       real_dir=None if args.no_real else args.real,
                       real_limit=1 if args.quick else None,
                       real_max_side=QUICK_REAL_MAX_SIDE if args.quick else None,
                       progress=not args.no_progress, settings={"argv": sys.argv[1:] if argv is None else list(argv)})
    failed = [r for r in report["runs"] if r["status"] != "ok"]
    print(f"{len(report['runs'])} runs, {len(failed)} failed; wrote {args.out / 'bench.json'} and {args.out / 'bench.md'}")
    return 1 if failed else 0
