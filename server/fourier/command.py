"""``svbrdf rig ...``: simulate, solve and benchmark monitor-rig datasets from the command line.

- ``svbrdf rig simulate OUT.npz --sample mix --size 64``: a simulated dataset (and its rig.json beside it);
  with ``--session``, OUT is a session folder of simulated part photos instead
- ``svbrdf rig solve DATA.npz|SESSION/ -o RESULT/ [--rig rig.json]``: solve and export (with ``confidence.png``)
- ``svbrdf rig bench -o REPORT/ --size 256``: the round trip of :mod:`server.fourier.bench`

The desktop front (``tools/rig``, installed as ``svbrdf_rig``) adds its verbs through the
``svbrdf.rig_commands`` entry points (:data:`RIG_COMMAND_GROUP`):

- ``svbrdf rig app -o SESSION/ [--camera simulated|opencv|gphoto2|manual] ...``: the desktop app
- ``svbrdf rig upload SESSION/ --server URL [--token T] [-o OUT.zip]``: solve a session on a server
"""

from __future__ import annotations

import json
import pathlib

from server.command_line import (add_reconstruction_arguments, check_output_file, check_output_folder,
                                 run_reconstruction)

RIG_COMMAND_GROUP = "svbrdf.rig_commands"
"""Entry-point group of the ``svbrdf rig`` verbs defined outside this module (the desktop front's ``app``
and ``upload``), added by :func:`server.command_line.register_commands`."""


def register(subparsers):
    rig = subparsers.add_parser("rig", help="the monitor rig (Publication I): simulate, solve, benchmark")
    sub = rig.add_subparsers(dest="rig_command", required=True)

    p = sub.add_parser("simulate", help="simulate the measurements of a non-stationary sample on the default rig")
    p.add_argument("output", help="measurement file to write (.npz); rig.json is written beside it")
    p.add_argument("--sample", default="mix", help="printed_label, tape_on_paper, embossed_foil or mix")
    p.add_argument("--size", type=int, default=64, help="texels per side (default 64)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--truth", help="also export the true maps into this folder")
    p.add_argument("--session", action="store_true",
                   help="write OUTPUT as a session folder (session.json + photos/, what the rig app records)")
    p.add_argument("--read-noise", type=float, help="photo read noise, std in units of white (default: the "
                                                    "benchmark's, server.fourier.bench.NOISE)")
    p.add_argument("--shot-noise", type=float, help="photon noise: variance per unit photo value (default: the "
                                                    "benchmark's)")
    p.add_argument("--ambient", type=float, help="ambient radiance in every photo (default: the benchmark's)")
    p.add_argument("--frames", type=int, default=0,
                   help="show each part as this many dithered black/white frames (the app shows 120); "
                        "default 0: ideal grey levels")
    p.add_argument("--pixel-hold", type=float, nargs=2, default=(0.0, 0.0), metavar=("RISE", "FALL"),
                   help="panel pixel response time constants in frames (with --frames)")
    p.add_argument("--off-axis", action="store_true",
                   help="with --session: photos from a perspective camera at the rig's eye (a texel -> photo "
                        "homography that 'rig solve' rectifies), not rectified photos")
    p.set_defaults(run=_simulate)

    p = sub.add_parser("solve", help="solve a measurement file or a session folder and export the maps")
    p.add_argument("measurements", help="a .npz written by 'svbrdf rig simulate', or a rig session folder")
    p.add_argument("-o", "--output", required=True, help="result folder")
    p.add_argument("--rig", help="rig.json (default: the one beside the measurements, else the default rig)")
    add_reconstruction_arguments(p, "fourier")
    p.set_defaults(run=_solve)

    p = sub.add_parser("bench", help="round trip on the simulator: errors, relighting, timings, error maps")
    p.add_argument("-o", "--output", required=True, help="report folder")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--sample", default="mix")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--simulate-size", type=int, help="simulate at this size and upsample to --size (timing runs)")
    p.set_defaults(run=_bench)

    from server.command_line import register_commands

    register_commands(sub, RIG_COMMAND_GROUP)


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
    from .session import write_session
    from .simulate import display_error, expose, off_axis_view, part_photos, photograph, simulate, simulate_measurements

    noise = {key: NOISE[key] if getattr(args, key) is None else getattr(args, key) for key in NOISE}
    if args.sample not in SAMPLES:
        raise ValueError(f"unknown sample {args.sample!r}; choose one of: {', '.join(SAMPLES)}")
    if args.size < 8:
        raise ValueError(f"--size must be at least 8, got {args.size}")
    if args.off_axis and not args.session:
        raise ValueError("--off-axis needs --session (a measurement file is rectified by definition)")
    if args.frames < 0 or (any(args.pixel_hold) and not args.frames):
        raise ValueError("--frames must be >= 0, and --pixel-hold needs --frames")
    if min(*noise.values(), *args.pixel_hold) < 0:
        raise ValueError("--read-noise, --shot-noise, --ambient and --pixel-hold must be >= 0")
    if args.session:
        out = check_output_folder(args.output, name="session folder", exist_ok=False)
    else:
        out = check_output_file(args.output, (".npz",))
        check_output_file(out.with_name("rig.json"), (".json",), name="rig file")
    if args.truth:
        check_output_folder(args.truth, name="--truth")
    rig = default_rig(radiance_calibrated=True)           # the simulator's radiance is exact
    truth = SAMPLES[args.sample]((args.size, args.size), rng=args.seed)
    points = sample_points(truth.shape, 0.05)
    display = {"n_frames": args.frames, "pixel_hold": args.pixel_hold}
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.session:
        z, dc = simulate(truth, rig, points)
        error = display_error(truth, rig, points, **display) if args.frames else None
        photos = part_photos(z, dc, ambient=noise["ambient"], photo_error=error)
        homography = None
        if args.off_axis:
            homography, size = off_axis_view(rig, truth.shape, 0.05)
            photos = photograph(photos, homography, size)
        photos, _ = expose(photos, rng=args.seed, read_noise=noise["read_noise"], shot_noise=noise["shot_noise"],
                           white_level=1.0)
        write_session(out, photos, rig, shape=truth.shape, size_m=0.05, homography=homography, white_level=1.0,
                      read_noise=noise["read_noise"], shot_noise=noise["shot_noise"], extra={"camera": {"backend": "simulated", "sample": args.sample,
                                                                       "off_axis": args.off_axis, **display}})
        written = f"the session folder {out}"
    else:
        meas = simulate_measurements(truth, rig, points, rng=args.seed, **noise, **(display if args.frames else {}))
        meas.save(out)
        (out.with_name("rig.json")).write_text(json.dumps(rig.to_dict(), indent=2))
        written = f"{out} and {out.with_name('rig.json')}"
    if args.truth:
        export_result(truth, args.truth, formats=("png16",), zip=False)
    print(f"wrote {args.sample} {args.size}x{args.size}: {written}")


def _solve(args):
    from .data import Measurements
    from .method import Session

    source = pathlib.Path(args.measurements)
    if source.is_dir():
        if args.rig:
            raise ValueError("--rig does not apply to a session folder: its session.json holds the rig")
        session = source
    else:
        if not source.is_file():
            raise FileNotFoundError(f"the measurement file {source} does not exist")
        session = Session(Measurements.load(source), _rig_for(source, args.rig), source.name)

    def summary(result, written, output):
        return (f"{result.info['message']}; solved in {result.info['time_s']:.1f} s; wrote {args.output} "
                f"({len(written)} files); mean confidence {result.info['confidence']['mean']:.2f}")

    run_reconstruction("fourier", args, inputs=session, stage_text=lambda stage, details: details.get("message", stage),
                       summary=summary)


def _bench(args):
    from ._samples import SAMPLES
    from .bench import round_trip

    if args.sample not in SAMPLES:
        raise ValueError(f"unknown sample {args.sample!r}; choose one of: {', '.join(SAMPLES)}")
    if args.size < 8:
        raise ValueError(f"--size must be at least 8, got {args.size}")
    check_output_folder(args.output, name="-o/--output")
    report = round_trip(size=args.size, sample=args.sample, seed=args.seed, simulate_size=args.simulate_size,
                        out=args.output)
    f = report["figures"]
    print(f"normal {f['normal_angle_mean_deg']:.2f} deg, diffuse RMSE {f['diffuse_rmse']:.4f}, "
          f"roughness MAE (specular visible) {f.get('roughness_mae_specular_visible', float('nan')):.4f}, "
          f"relighting RMSE {f['relighting_rmse']:.4f}; solve {report['solve_s']:.0f} s wall, "
          f"{report['solve_cpu_s']:.0f} s CPU (load {report['load_average'][0]:.1f}); {report['message']}; "
          f"report in {args.output}")
    for name, seconds in report["stages"]:
        print(f"  {name}: {seconds:.1f} s")
