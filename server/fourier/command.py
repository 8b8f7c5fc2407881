"""``svbrdf rig ...``: simulate, solve and benchmark monitor-rig datasets from the command line.

- ``svbrdf rig simulate OUT.npz --sample mix --size 64``: a simulated dataset (and its rig.json beside it)
- ``svbrdf rig solve DATA.npz -o RESULT/ [--rig rig.json]``: solve and export (with ``confidence.png``)
- ``svbrdf rig bench -o REPORT/ --size 256``: the round trip of :mod:`server.fourier.bench`
- ``svbrdf rig app -o SESSION/ [--camera simulated|opencv|gphoto2|manual] ...``: the desktop app
  (``tools/rig``, imported only when it runs)
"""

from __future__ import annotations

import json
import pathlib


def register(subparsers):
    rig = subparsers.add_parser("rig", help="the monitor rig (Publication I): simulate, solve, benchmark")
    sub = rig.add_subparsers(dest="rig_command", required=True)

    p = sub.add_parser("simulate", help="simulate the measurements of a non-stationary sample on the default rig")
    p.add_argument("output", help="measurement file to write (.npz); rig.json is written beside it")
    p.add_argument("--sample", default="mix", help="printed_label, tape_on_paper, embossed_foil or mix")
    p.add_argument("--size", type=int, default=64, help="texels per side (default 64)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--truth", help="also export the true maps into this folder")
    p.set_defaults(run=_simulate)

    p = sub.add_parser("solve", help="solve a measurement file and export the maps")
    p.add_argument("measurements", help="a .npz written by 'svbrdf rig simulate' or a rig session")
    p.add_argument("-o", "--output", required=True, help="result folder")
    p.add_argument("--rig", help="rig.json (default: the one beside the measurements, else the default rig)")
    p.add_argument("--fit-kurtosis", action="store_true", help="fit the lobe kurtosis per texel")
    p.set_defaults(run=_solve)

    p = sub.add_parser("bench", help="round trip on the simulator: errors, relighting, timings, error maps")
    p.add_argument("-o", "--output", required=True, help="report folder")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--sample", default="mix")
    p.add_argument("--seed", type=int, default=1)
    p.set_defaults(run=_bench)

    p = sub.add_parser("app", help="the desktop rig app (pygame): calibrate, capture, solve, export")
    add_app_arguments(p)
    p.set_defaults(run=_app)


def add_app_arguments(parser):
    """Options of the desktop app (``tools/rig/app.py``), defined once here."""
    parser.add_argument("-o", "--output", required=True, help="folder for the session and the result")
    parser.add_argument("--camera", default="simulated", choices=("simulated", "opencv", "gphoto2", "manual"))
    parser.add_argument("--camera-index", type=int, default=0, help="OpenCV camera index")
    parser.add_argument("--import-folder", help="manual camera: folder the photos arrive in")
    parser.add_argument("--display", type=int, default=0, help="index of the rig's monitor")
    parser.add_argument("--windowed", action="store_true", help="a window instead of full screen")
    parser.add_argument("--size", type=int, default=64, help="texels per side")
    parser.add_argument("--sample", default="mix", help="simulated camera: the sample (server.fourier.SAMPLES)")
    parser.add_argument("--frames", type=int, default=120, help="black/white frames per exposure")
    parser.add_argument("--exposure", type=float, default=2.0, help="exposure per part photo (s)")
    parser.add_argument("--monitor", default="1920x1080", help="monitor resolution COLSxROWS")
    parser.add_argument("--pitch-mm", type=float, default=0.2766, help="monitor pixel pitch (mm)")
    parser.add_argument("--screenshots", help="save each screen as a PNG here")
    parser.add_argument("--auto", action="store_true", help="advance without key presses")


def _rig_for(measurements, rig_path):
    from .rig import Rig, default_rig

    path = pathlib.Path(rig_path) if rig_path else pathlib.Path(measurements).with_name("rig.json")
    if rig_path and not path.is_file():
        raise ValueError(f"rig file {path} does not exist")
    if not path.is_file():
        return default_rig()
    try:
        return Rig.from_dict(json.loads(path.read_text()))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from None


def _simulate(args):
    from server.export import export_result

    from ._samples import SAMPLES
    from .bench import NOISE
    from .rig import default_rig, sample_points
    from .simulate import simulate_measurements

    if args.sample not in SAMPLES:
        raise ValueError(f"unknown sample {args.sample!r}; choose one of: {', '.join(SAMPLES)}")
    if args.size < 8:
        raise ValueError(f"--size must be at least 8, got {args.size}")
    rig = default_rig()
    truth = SAMPLES[args.sample]((args.size, args.size), rng=args.seed)
    meas = simulate_measurements(truth, rig, sample_points(truth.shape, 0.05), rng=args.seed, **NOISE)
    out = pathlib.Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    meas.save(out)
    (out.with_name("rig.json")).write_text(json.dumps(rig.to_dict(), indent=2))
    if args.truth:
        export_result(truth, args.truth, formats=("png16",), zip=False)
    print(f"wrote {args.sample} {args.size}x{args.size}: {out} and {out.with_name('rig.json')}")


def _solve(args):
    from .data import Measurements
    from .session import export

    meas = Measurements.load(args.measurements)
    rig = _rig_for(args.measurements, args.rig)
    from .solve import solve

    result = solve(meas, rig, fit_kurtosis=args.fit_kurtosis,
                   progress=lambda frac, text: print(f"[{100 * frac:5.1f}%] {text}", flush=True))
    export(result, args.output, rig=rig)
    print(f"{result.message}; solved in {result.info['time_s']:.1f} s; wrote {args.output}")


def _bench(args):
    from .bench import round_trip

    report = round_trip(size=args.size, sample=args.sample, seed=args.seed, out=args.output)
    f = report["figures"]
    print(f"normal {f['normal_angle_mean_deg']:.2f} deg, diffuse RMSE {f['diffuse_rmse']:.4f}, "
          f"roughness MAE (specular visible) {f.get('roughness_mae_specular_visible', float('nan')):.4f}, "
          f"relighting RMSE {f['relighting_rmse']:.4f}; solve {report['solve_s']:.0f} s; report in {args.output}")


def _app(args):
    import importlib
    import sys

    try:
        app = importlib.import_module("tools.rig.app")
    except ImportError:
        root = pathlib.Path(__file__).resolve().parents[2]
        if not (root / "tools" / "rig" / "app.py").is_file():
            raise ValueError("the desktop app lives in tools/rig of the source tree, which is not here") from None
        sys.path.insert(0, str(root))
        app = importlib.import_module("tools.rig.app")
    status = app.main_args(args)
    if status:
        raise SystemExit(status)
