"""What every ``svbrdf`` verb shares: argument checks, one-line errors, and the generated method verbs.

Each verb is a thin front over the library; bad input ends with a one-line
message on stderr and exit status 2, never a traceback (:func:`run_command`,
also used by the standalone fronts). Every command checks its arguments,
output paths included (:func:`check_output_file`,
:func:`check_output_folder`, :func:`check_input_file`), before it loads or
computes anything, so bad input fails at once and writes nothing. Sizes on
the command line are ``WIDTHxHEIGHT`` everywhere (:func:`parse_size`);
inside, arrays are (rows, cols).

A method's verb (its ``command.py``) is generated from its ``options.py``:
:func:`photo_method_command` for photo methods; a session method adds its
own parsers with :func:`add_reconstruction_arguments` and
:func:`run_reconstruction`.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import sys
from pathlib import Path

__all__ = ["EXIT_BAD_INPUT", "CommandError", "BAD_INPUT_ERRORS", "run_command", "register_commands",
           "add_reconstruction_arguments", "method_options", "run_reconstruction", "photo_method_command",
           "GEOMETRY_FILE", "PHOTO_SUFFIXES", "folder_photos",
           "parse_size", "check_output_file", "check_output_folder", "check_input_file"]

EXIT_BAD_INPUT = 2

def register_commands(subparsers, group):
    """Add the subcommands that the installed packages declare in an entry-point group.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        Where the subcommands go (``add_subparsers()``'s result).
    group : str
        Entry-point group, e.g. :data:`server.cli.COMMAND_GROUP`. Each entry point names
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


def run_reconstruction(method, args, *, inputs, guide=None, geometry=None, stage_text, summary):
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
    inputs : list of Path, or object
        The flash photos, or the session (folder) of a session method.
    guide : Path, optional
        The no-flash guide photo.
    geometry : bytes, optional
        The ``capture.json`` of the photos (:func:`server.capture.read_geometry`).
    stage_text : callable
        ``stage_text(stage, details)``: the bar's text for a progress report
        (``details`` the report's keyword arguments).
    summary : callable
        ``summary(result, written, output)``: the summary line after
        ``"METHOD: "`` (``output`` the result folder). One ``warning: ...``
        line per warning of the result follows it.
    """
    from tqdm import tqdm

    from server.reconstruct import reconstruct

    options = method_options(method, args)
    check_output_folder(args.output, name="-o/--output")
    photo_arguments = ({"colorspace": "linear" if args.linear else "srgb", "focal_35mm": args.focal35, "guide": guide,
                        "geometry": geometry} if hasattr(args, "linear") else {})
    bar = tqdm(total=100, desc=method, unit="%", file=sys.stderr, disable=args.no_progress,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed} {postfix}")

    def progress(stage, fraction, **details):
        bar.n = round(100 * fraction)
        bar.set_postfix_str(stage_text(stage, details))

    try:
        result, written = reconstruct(method, inputs, args.output, options=options, progress=progress,
                                      **photo_arguments)
    finally:
        bar.close()
    print(f"{method}: {summary(result, written, args.output)}")
    for warning in result.info.get("warnings", []):
        print(f"warning: {warning['message']}")


def photo_method_command(method, *, help, description, summary, stage_text=None, extra_arguments=None):
    """The ``register(subparsers)`` of a photo method's ``svbrdf`` verb, generated from its ``options.py``.

    The verb is the method's name. Its photo arguments follow the method's
    :class:`server.methods.PhotoNeeds`: a positional ``FLASH`` (or
    ``FLASH...`` for several flash photos, in the order taken, or a folder of
    them, :data:`PHOTO_SUFFIXES` in name order), then a
    positional ``NOFLASH`` where a single flash photo needs a guide, else
    ``--guide`` where a guide is optional (or needed beside several flash
    photos); for several flash photos ``--geometry capture.json`` (known
    camera and flash positions; a folder's own ``capture.json`` is used when
    the flag is not given); then ``-o/--output`` and the options of
    :func:`add_reconstruction_arguments`. Missing photo files end the
    command before anything is computed.

    Parameters
    ----------
    method : str
        Key of :data:`server.methods.METHODS` (a photo method).
    help, description : str
        The verb's one-line help and its ``--help`` description.
    summary : callable
        ``summary(result, written, output)``, the line printed after the run (:func:`run_reconstruction`).
    stage_text : callable, optional
        ``stage_text(stage, details)``, the progress bar's text; default the
        stage in plain words (:meth:`server.methods.Method.stage_label`).
    extra_arguments : callable, optional
        ``extra_arguments(parser)`` adds the verb's own flags (e.g. a preset shortcut).

    Returns
    -------
    callable
        ``register(subparsers)``.
    """
    def register(subparsers):
        from server.methods import METHODS

        needs = METHODS[method].photos
        parser = subparsers.add_parser(method, help=help, description=description)
        many = needs.flash_max > 1
        parser.add_argument("flash", type=Path, nargs="+" if many else None,
                            help="the flash photos, in the order taken, or a folder of them (every photo in it, "
                                 "in name order)" if many else
                            "the flash photo (JPEG, PNG or HEIC)")
        positional_guide = needs.guide == "required" and not many
        if positional_guide:
            parser.add_argument("noflash", type=Path, help="the no-flash photo of the same spot")
        elif needs.guide != "unused":
            parser.add_argument("--guide", dest="noflash", type=Path, required=needs.guide == "required",
                                help="the no-flash guide photo, taken from the first flash photo's place")
        if many:
            parser.add_argument("--geometry", type=Path, metavar="capture.json",
                                help="known camera and flash positions of the photos (default: the folder's "
                                     "capture.json, where a folder is given and has one)")
        parser.add_argument("-o", "--output", required=True, type=Path, help="result folder to write")
        if extra_arguments is not None:
            extra_arguments(parser)
        add_reconstruction_arguments(parser, method)
        parser.set_defaults(run=lambda args: _run_photo_method(method, args, summary, stage_text))

    return register


def _run_photo_method(method, args, summary, stage_text):
    from server.methods import METHODS

    flash = args.flash if isinstance(args.flash, list) else [args.flash]
    guide = getattr(args, "noflash", None)
    geometry = getattr(args, "geometry", None)
    if isinstance(args.flash, list) and len(flash) == 1 and flash[0].is_dir():
        folder = flash[0]
        flash = folder_photos(folder, exclude=guide)
        if geometry is None and (folder / GEOMETRY_FILE).is_file():
            geometry = folder / GEOMETRY_FILE
    if geometry is not None and not geometry.is_file():
        raise FileNotFoundError(f"the geometry file {geometry} does not exist")
    for index, path in enumerate(flash):
        if not path.is_file():
            role = f"flash photo {index + 1}" if len(flash) > 1 else "flash photo"
            raise FileNotFoundError(f"the {role} {path} does not exist")
    if guide is not None and not guide.is_file():
        raise FileNotFoundError(f"the no-flash photo {guide} does not exist")
    spec = METHODS[method]
    text = stage_text or (lambda stage, details: spec.stage_label(stage))
    run_reconstruction(method, args, inputs=flash, guide=guide, stage_text=text, summary=summary,
                       geometry=None if geometry is None else geometry.read_bytes())


GEOMETRY_FILE = "capture.json"
"""The known geometry a folder of flash photos may hold (:func:`server.capture.read_geometry`)."""

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".heic", ".heif")
"""File name endings (any case) of the photos a folder given for several flash photos holds."""


def folder_photos(folder, *, exclude=None):
    """The photos in ``folder`` (:data:`PHOTO_SUFFIXES`, any case), in name order.

    Parameters
    ----------
    folder : Path
        A folder of flash photos.
    exclude : Path, optional
        A photo to leave out (the no-flash guide, where it sits in the same folder).

    Returns
    -------
    list of Path

    Raises
    ------
    CommandError
        If the folder holds no photo.
    """
    left_out = None if exclude is None else Path(exclude).resolve()
    photos = sorted(path for path in Path(folder).iterdir()
                    if path.is_file() and path.suffix.lower() in PHOTO_SUFFIXES and path.resolve() != left_out)
    if not photos:
        raise CommandError(f"the folder {folder} holds no photo ({', '.join(PHOTO_SUFFIXES)})")
    return photos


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
    server.command_line.CommandError: output out/texture: unknown file extension '' (expected .png)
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
