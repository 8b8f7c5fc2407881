"""The ``svbrdf`` command line.

Each subcommand is a thin front over the library; bad input ends with a
one-line message on stderr and exit status 2, never a traceback
(:func:`run_command`, also used by the standalone fronts). Every command
checks its arguments, output paths included (:func:`check_output_file`,
:func:`check_output_folder`, :func:`check_input_file`), before it loads or
computes anything, so bad input fails at once and writes nothing. Sizes on
the command line are ``WIDTHxHEIGHT`` everywhere (:func:`parse_size`);
inside, arrays are (rows, cols).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from server import __version__

EXIT_BAD_INPUT = 2

COMMAND_GROUP = "svbrdf.commands"
"""Entry-point group of the ``svbrdf`` subcommands beyond this module's own
(``[project.entry-points."svbrdf.commands"]`` in pyproject.toml; see
:func:`register_commands`)."""


def register_commands(subparsers, group):
    """Add the subcommands that the installed packages declare in an entry-point group.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        Where the subcommands go (``add_subparsers()``'s result).
    group : str
        Entry-point group, e.g. :data:`COMMAND_GROUP`. Each entry point names
        a ``register(subparsers)`` function, which adds its parsers with
        ``set_defaults(run=function_of_args)``; they are called in the order
        of the entry points' names.
    """
    for entry_point in sorted(importlib.metadata.entry_points(group=group), key=lambda e: e.name):
        entry_point.load()(subparsers)


class CommandError(ValueError):
    """A user-facing error of a subcommand (one line, exit status 2).

    A :class:`ValueError`, so fronts that report ``ValueError`` as bad input
    (:func:`run_command`'s ``errors``) report it too.
    """


BAD_INPUT_ERRORS = (CommandError, ValueError, FileNotFoundError, NotADirectoryError, IsADirectoryError,
                    PermissionError)
"""What a ``svbrdf`` subcommand reports as bad input (one line, exit status 2) rather than a traceback."""


def run_command(run, args, *, name, errors=BAD_INPUT_ERRORS):
    """Run a command for parsed ``args``; returns its exit status.

    Parameters
    ----------
    run : callable
        ``run(args)``, the command.
    args : argparse.Namespace
        Its parsed arguments.
    name : str
        Command name that opens the error line, e.g. ``"svbrdf info"``.
    errors : tuple of type, optional
        Exceptions that mean bad input.

    Returns
    -------
    int
        0, or :data:`EXIT_BAD_INPUT` after printing ``name: error`` on stderr
        for one of ``errors``.
    """
    try:
        run(args)
    except errors as error:
        print(f"{name}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def add_reconstruction_arguments(parser, method):
    """Add a method's options, generated from its schema, and those :func:`run_reconstruction` reads.

    Every :class:`server.methods.Option` becomes a flag (its ``flag``, else
    ``--name-with-dashes``) whose value is checked against the schema before
    anything is computed; an unset flag leaves the method's default. Photo
    methods also get ``--focal35`` and ``--linear``; every method gets
    ``--no-progress``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    method : str
        Key of :data:`server.methods.METHODS`.
    """
    from server.methods import METHODS

    spec = METHODS[method]
    group = parser.add_argument_group(f"{method} options (also the API's options)")
    for option in spec.user_options:
        group.add_argument(*_option_flags(option), dest=_option_dest(option), default=None,
                           **_option_argparse(option))
    if spec.inputs == "photos":
        parser.add_argument("--focal35", type=float, default=None, metavar="MM",
                            help="35 mm-equivalent focal length, overriding EXIF (default: EXIF, else 28)")
        parser.add_argument("--linear", action="store_true",
                            help="the photo files are already linear (no sRGB curve)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def method_options(method, args):
    """The options set on the command line (parsed by :func:`add_reconstruction_arguments`), checked.

    Returns
    -------
    dict
        Option name -> value for the flags given.

    Raises
    ------
    server.methods.OptionError
        A value the method's schema does not allow.
    """
    from server.methods import METHODS

    spec = METHODS[method]
    given = {o.name: getattr(args, _option_dest(o)) for o in spec.user_options}
    for option in spec.user_options:
        if option.syntax == "integers" and given[option.name] is not None and len(given[option.name]) == 1:
            given[option.name] = given[option.name][0]
    return spec.check_options({name: value for name, value in given.items() if value is not None})


def _option_dest(option):
    return f"option_{option.name}"


def _option_flags(option):
    if option.flag is not None:
        return (option.flag,)
    dashed = option.name.replace("_", "-")
    if option.schema.get("type") == "boolean" and option.default is True:
        return (f"--no-{dashed}",)
    return (f"--{dashed}",)


def _option_argparse(option):
    """argparse keywords of an option: action, type, nargs, choices, metavar and help."""
    schema, default = option.schema, option.default
    shown = json.dumps(list(default) if isinstance(default, tuple) else default)
    text = f"{option.help} (default {shown})"
    kind = schema.get("type")
    if kind == "boolean":
        return {"action": "store_const", "const": not default, "help": option.help}
    if option.syntax == "size":
        return {"type": _size_rows_cols, "metavar": "WxH", "help": text}
    if option.syntax == "pixel":
        return {"type": _pixel_or_name, "metavar": "ROW,COL", "help": text}
    if option.syntax == "integers":
        return {"type": int, "nargs": "+", "metavar": "N", "help": text}
    if option.syntax == "json":
        return {"type": _json_value, "metavar": "JSON", "help": text}
    if "enum" in schema:
        return {"choices": schema["enum"], "help": text}
    kinds = kind if isinstance(kind, list) else [kind]
    if "integer" in kinds:
        return {"type": int, "metavar": "N", "help": text}
    if "number" in kinds:
        return {"type": float, "metavar": "X", "help": text}
    return {"type": str, "help": text}


def _size_rows_cols(text):
    width, height = parse_size(text, minimum=1)
    return height, width


def _pixel_or_name(text):
    """``ROW,COL`` as a pair of floats; any other text (a name such as ``fit``) as it is."""
    if "," not in text:
        return text
    try:
        row, col = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ROW,COL pixel coordinates like 120,160 (got {text!r})") from None
    return row, col


def _json_value(text):
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"expected a JSON value such as [10, 6] ({error}; got {text!r})") from None


def run_reconstruction(method, args, *, capture, noflash=None, stage_text, summary):
    """Run a reconstruction method for a subcommand, with a progress bar on stderr, and print its summary.

    The options (:func:`method_options`) and the output folder
    (:func:`check_output_folder`) are checked before anything is read or
    computed.

    Parameters
    ----------
    method : str
        Key of :data:`server.methods.METHODS`; also the bar's label and
        the summary's prefix.
    args : argparse.Namespace
        Parsed arguments with ``output`` (a path) and those of
        :func:`add_reconstruction_arguments`.
    capture : Path or object
        The flash photo, or the session (folder) of a session method.
    noflash : Path, optional
        The no-flash photo, for methods that need one.
    stage_text : callable
        ``stage_text(stage, details)``: the bar's text for a progress report
        (``details`` the report's keyword arguments).
    summary : callable
        ``summary(result, written)``: the summary line after ``"METHOD: "``.
        One ``warning: ...`` line per warning of the result follows it.
    """
    from tqdm import tqdm

    from server.reconstruct import reconstruct

    options = method_options(method, args)
    check_output_folder(args.output, name="-o/--output")
    photo_arguments = ({"colorspace": "linear" if args.linear else "srgb", "focal_35mm": args.focal35}
                       if hasattr(args, "linear") else {})
    bar = tqdm(total=100, desc=method, unit="%", file=sys.stderr, disable=args.no_progress,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed} {postfix}")

    def progress(stage, fraction, **details):
        bar.n = round(100 * fraction)
        bar.set_postfix_str(stage_text(stage, details))

    try:
        result, written = reconstruct(method, capture, noflash, args.output, options=options, progress=progress,
                                      **photo_arguments)
    finally:
        bar.close()
    print(f"{method}: {summary(result, written)}")
    for warning in result.info.get("warnings", []):
        print(f"warning: {warning['message']}")


def _parse_vec3(text):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers like 0.3,0,1 (got {text!r})")
    return tuple(values)


def parse_size(text, *, minimum=16, multiple=1, square=False):
    """Parse a command-line image size ``WIDTHxHEIGHT`` (an argparse ``type``).

    Parameters
    ----------
    text : str
        ``WIDTHxHEIGHT`` such as ``1024x768`` (``x`` in either case); with
        ``square``, also ``N`` for ``NxN``.
    minimum : int, optional
        Smallest width and height allowed (pixels).
    multiple : int, optional
        Width and height must be multiples of this.
    square : bool, optional
        Also accept a single number ``N``.

    Returns
    -------
    width, height : int
        In pixels, in the order written (columns, then rows).

    Raises
    ------
    argparse.ArgumentTypeError
        For text of another form or a size out of bounds, naming the text.

    Examples
    --------
    >>> parse_size("1024x768")
    (1024, 768)
    >>> parse_size("256", square=True, multiple=16)
    (256, 256)
    """
    form = "N or WIDTHxHEIGHT" if square else "WIDTHxHEIGHT"
    try:
        parts = [int(v) for v in text.lower().split("x")]
    except ValueError:
        parts = []
    if square and len(parts) == 1:
        parts *= 2
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected {form} like 1024x768 (got {text!r})")
    width, height = parts
    if width < minimum or height < minimum:
        raise argparse.ArgumentTypeError(f"size must be at least {minimum}x{minimum} (got {text!r})")
    if width % multiple or height % multiple:
        raise argparse.ArgumentTypeError(f"width and height must be multiples of {multiple} (got {text!r})")
    return width, height


def _nearest_existing(path):
    """``path`` or its nearest ancestor that exists (the folder a write would create folders in)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_creatable(path, name):
    """Raise :class:`CommandError` unless the folders up to ``path`` exist or can be created and written."""
    base = _nearest_existing(path)
    if not base.is_dir():
        raise CommandError(f"{name} {path}: {base} is a file, not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise CommandError(f"{name} {path}: cannot write into {base} (permission denied)")


def check_output_file(path, suffixes, *, name="output"):
    """Check, before any work, that a command can write the file ``path``.

    Writes nothing: missing parent folders are only checked to be creatable
    (the command creates them when it writes). Call it for every file a
    command will write, right after parsing and before loading or computing,
    so that a bad path fails at once and not after minutes of work.

    Parameters
    ----------
    path : str or path-like
        The file to be written.
    suffixes : sequence of str
        Allowed extensions with their dot, lower case, e.g. ``(".png",)`` or
        ``(".jpg", ".jpeg")``; the path's extension is compared in lower
        case.
    name : str, optional
        How the error message names the argument, e.g. ``"-o/--output"``.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    CommandError
        One line naming ``name`` and the path when the extension is not one
        of ``suffixes``, ``path`` is an existing folder or an unwritable
        file, or its parent cannot be created or written (an ancestor is a
        file, or permission is denied).

    Examples
    --------
    >>> check_output_file("out/texture.png", (".png",))
    PosixPath('out/texture.png')
    >>> check_output_file("out/texture", (".png",))
    Traceback (most recent call last):
    ...
    server.cli.CommandError: output out/texture: unknown file extension '' (expected .png)
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in suffixes:
        raise CommandError(f"{name} {path}: unknown file extension {suffix!r} (expected {' or '.join(suffixes)})")
    if path.is_dir():
        raise CommandError(f"{name} {path}: is a folder, not a file")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise CommandError(f"{name} {path}: cannot overwrite it (permission denied)")
    else:
        _check_creatable(path.parent, name)
    return path


def check_output_folder(path, *, name="output", exist_ok=True):
    """Check, before any work, that a command can write into the folder ``path``.

    Writes nothing (the command creates the folder when it writes); see
    :func:`check_output_file`, its counterpart for files.

    Parameters
    ----------
    path : str or path-like
        The folder to be written (created with its parents if missing).
    name : str, optional
        How the error message names the argument, e.g. ``"-o/--output"``.
    exist_ok : bool, optional
        Whether ``path`` may exist already (default); False for commands
        that create a new folder and refuse to write into an existing one.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    CommandError
        One line naming ``name`` and the path when ``path`` is an existing
        file, exists although ``exist_ok`` is False, or cannot be created or
        written (an ancestor is a file, or permission is denied).

    Examples
    --------
    >>> check_output_folder("out/result")
    PosixPath('out/result')
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CommandError(f"{name} {path}: is a file, not a folder")
    if path.exists() and not exist_ok:
        raise CommandError(f"{name} {path}: already exists")
    _check_creatable(path, name)
    return path


def check_input_file(path, *, name="input"):
    """Check, before any work, that the input file ``path`` exists; returns it as a Path.

    Raises :class:`CommandError` (one line naming ``name``) when ``path``
    does not exist or is a folder.
    """
    path = Path(path)
    if not path.exists():
        raise CommandError(f"{name} {path} does not exist")
    if path.is_dir():
        raise CommandError(f"{name} {path} is a folder, not a file")
    return path


def _cmd_synth(args):
    from server.material import Camera
    from server.synth import MATERIALS, synth_capture, write_capture

    _check_family(args.family)
    if args.heldout < 0:
        raise CommandError(f"--heldout must be at least 0 (got {args.heldout})")
    _check_focal(args.focal35)
    check_output_folder(args.output, name="-o/--output")
    width, height = args.size
    material = MATERIALS[args.family]((height, width), rng=args.seed)
    camera = Camera.from_focal_35mm(width, height, args.focal35)
    capture = synth_capture(material, camera=camera, rng=args.seed, degrade=not args.clean,
                            n_heldout=args.heldout)
    write_capture(capture, args.output)
    print(f"wrote synthetic {args.family} capture ({width}x{height}, seed {args.seed}) to {args.output}")


def _check_family(family):
    from server.synth import MATERIALS

    if family not in MATERIALS:
        raise CommandError(f"unknown material family {family!r}; choose one of: {', '.join(MATERIALS)}")


def _check_focal(focal35):
    if not focal35 > 0:
        raise CommandError(f"--focal35 must be positive (got {focal35})")


def _is_capture(folder):
    return (folder / "gt").is_dir() and (folder / "capture.json").is_file()


def _check_maps(folder):
    """The maps folder as a Path; :class:`CommandError` unless it is a folder (checked before loading)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CommandError(f"{folder} is not a folder of maps (a result folder or a synthetic capture)")
    return folder


def _load_maps(folder):
    from server.export import read_maps

    folder = _check_maps(folder)
    if _is_capture(folder):
        from server.synth import read_capture

        return read_capture(folder).material
    return read_maps(folder)


def _cmd_render(args):
    from server.capture import linear_to_srgb
    from server.material import Camera, PointLight, render

    _check_maps(args.maps)
    check_output_file(args.output, RENDER_SUFFIXES, name="-o/--output")
    _check_focal(args.focal35)
    if not args.intensity >= 0:
        raise CommandError(f"--intensity must be at least 0 (got {args.intensity})")
    if not args.exposure > 0:
        raise CommandError(f"--exposure must be positive (got {args.exposure})")
    material = _load_maps(args.maps)
    height, width = material.shape
    camera = Camera.from_focal_35mm(width, height, args.focal35)
    light_pos = args.light if args.light is not None else tuple(camera.position)
    eye = args.eye if args.eye is not None else tuple(camera.position)
    image = render(material, camera.surface_points(), np.asarray(eye), PointLight(light_pos, args.intensity))
    _write_image(args.output, linear_to_srgb(np.clip(image * args.exposure, 0.0, 1.0)))
    print(f"rendered {width}x{height} under a light at {light_pos} seen from {eye} to {args.output}")


RENDER_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")
"""Image files ``svbrdf render`` writes (8-bit sRGB, the format from the extension)."""


def _write_image(path, srgb):
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.round(np.clip(srgb, 0, 1) * 255).astype(np.uint8)).save(path)


def _cmd_export(args):
    from server.export import export_result

    _check_maps(args.maps)
    check_output_folder(args.output, name="-o/--output")
    material = _load_maps(args.maps)
    written = export_result(material, args.output, normal_convention=args.normals, formats=("png16", "exr", "gltf"),
                            max_side=None, manifest_extra={"exported_from": str(args.maps)})
    print(f"exported {len(written)} files to {args.output}")


def _cmd_info(args):
    path = Path(args.path)
    if not path.exists():
        raise CommandError(f"{path} does not exist")
    if path.is_dir():
        info = _folder_info(path)
    else:
        info = _photo_info(path, args.linear)
    print(json.dumps(info, indent=2, default=str))


def _folder_info(path):
    if (path / "capture.json").is_file():
        return {"kind": "synthetic capture", **json.loads((path / "capture.json").read_text())}
    material = _load_maps(path)
    info = {"kind": "result", "size": list(material.shape[::-1]), "model": material.model,
            "anisotropic": material.is_anisotropic}
    for name, values in material.maps().items():
        info[name] = {"min": float(values.min()), "mean": float(values.mean()), "max": float(values.max())}
    return info


def _photo_info(path, linear):
    from server.capture import check_flash_photo, load_photo

    photo = load_photo(path, colorspace="linear" if linear else "srgb")
    issues = check_flash_photo(photo)
    return {"kind": "photo", "size": list(photo.size), "exif": photo.exif,
            "checks": [issue.as_dict() for issue in issues]}


def _cmd_demo(args):
    from tqdm import tqdm

    from server.export import export_result
    from server.material import Camera
    from server.synth import MATERIALS, synth_capture, write_capture

    _check_family(args.family)
    out = check_output_folder(args.output, name="-o/--output")
    width, height = args.size
    stages = tqdm(total=3, desc="demo", unit="stage", file=sys.stderr)
    started = time.perf_counter()
    material = MATERIALS[args.family]((height, width), rng=args.seed)
    camera = Camera.from_focal_35mm(width, height, 28.0)
    stages.set_postfix_str("rendering the capture")
    capture = synth_capture(material, camera=camera, rng=args.seed, n_heldout=4)
    stages.update()
    stages.set_postfix_str("writing the capture")
    write_capture(capture, out / "capture")
    stages.update()
    stages.set_postfix_str("exporting the maps")
    export_result(material, out / "result", photo=capture.flash, camera=camera,
                  manifest_extra={"source": "synthetic ground truth", "family": args.family,
                                  "seed": args.seed})
    stages.update()
    stages.close()
    print(f"demo: synthetic {args.family} capture in {out / 'capture'}, its maps exported "
          f"(PNG, EXR, glTF, previews, zip) to {out / 'result'} in {time.perf_counter() - started:.1f} s")


def _material_families():
    from server.synth import MATERIALS

    return list(MATERIALS)


def build_parser():
    """The argument parser of the ``svbrdf`` command."""
    parser = argparse.ArgumentParser(
        prog="svbrdf",
        description="Capture real-world materials: photographs of a flat surface in, "
                    "SVBRDF texture maps (diffuse, specular, roughness, anisotropy, normals) out.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("synth", help="render a synthetic phone capture of a procedural material",
                       description="Render a synthetic flash + no-flash capture (with ground-truth maps and "
                                   "held-out relighting shots) of a procedural material into a folder.")
    p.add_argument("family", help="material family: " + ", ".join(_material_families()))
    p.add_argument("-o", "--output", required=True, type=Path, help="folder to write")
    p.add_argument("--size", type=parse_size, default=(1024, 768), help="image size WIDTHxHEIGHT (default 1024x768)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--focal35", type=float, default=28.0, help="35 mm-equivalent focal length (default 28)")
    p.add_argument("--heldout", type=int, default=4, help="number of held-out relighting shots (default 4)")
    p.add_argument("--clean", action="store_true", help="no phone degradations (noise, JPEG, misalignment...)")
    p.set_defaults(run=_cmd_synth)

    p = sub.add_parser("render", help="render maps under a point light",
                       description="Render a result folder (or a synthetic capture's ground truth) under a "
                                   "point light. Positions are in units of the camera height above the sample, "
                                   "x right, y up the image, z toward the camera.")
    p.add_argument("maps", type=Path, help="result folder or synthetic capture folder")
    p.add_argument("-o", "--output", required=True, type=Path,
                   help="image file to write (sRGB; PNG, JPEG or TIFF by its extension)")
    p.add_argument("--light", type=_parse_vec3, help="light position x,y,z (default: the flash, 0,0,1)")
    p.add_argument("--eye", type=_parse_vec3, help="viewer position x,y,z (default: the camera, 0,0,1)")
    p.add_argument("--intensity", type=float, default=1.0, help="light intensity (default 1)")
    p.add_argument("--exposure", type=float, default=1.0, help="multiply the radiance before display (default 1)")
    p.add_argument("--focal35", type=float, default=28.0, help="35 mm-equivalent focal length (default 28)")
    p.set_defaults(run=_cmd_render)

    p = sub.add_parser("export", help="write maps as PNG, EXR, glTF, previews and a zip",
                       description="Export maps (a result folder or a synthetic capture's ground truth) to the "
                                   "result layout: PNG and EXR maps, material.gltf, svbrdf.json, previews, zip.")
    p.add_argument("maps", type=Path, help="result folder or synthetic capture folder")
    p.add_argument("-o", "--output", required=True, type=Path, help="folder to write")
    p.add_argument("--normals", choices=("opengl", "directx"), default="opengl",
                   help="normal map convention: opengl (glTF, Blender, Unity) or directx (Unreal)")
    p.set_defaults(run=_cmd_export)

    p = sub.add_parser("info", help="describe a photo, a capture folder or a result folder",
                       description="Print what is known about a photo (size, EXIF, input checks), a synthetic "
                                   "capture folder or a result folder, as JSON.")
    p.add_argument("path", help="photo file or folder")
    p.add_argument("--linear", action="store_true", help="the photo is already linear (no sRGB curve)")
    p.set_defaults(run=_cmd_info)

    p = sub.add_parser("demo", help="run the product end to end on a synthetic capture",
                       description="Render a synthetic capture of a procedural material and export its maps "
                                   "end to end: the embedded-defaults run of the README.")
    p.add_argument("-o", "--output", type=Path, default=Path("out/demo"), help="folder to write (default out/demo)")
    p.add_argument("--family", default="leather", help="material family (default leather)")
    p.add_argument("--size", type=parse_size, default=(1024, 768), help="image size WIDTHxHEIGHT (default 1024x768)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(run=_cmd_demo)

    register_commands(sub, COMMAND_GROUP)
    return parser


def main(argv=None):
    """Entry point of the ``svbrdf`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    return run_command(args.run, args, name=f"svbrdf {args.command}")


if __name__ == "__main__":
    sys.exit(main())
