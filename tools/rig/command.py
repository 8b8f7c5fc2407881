"""``svbrdf rig app`` and ``svbrdf rig upload``: the desktop front's verbs of the ``svbrdf rig`` group.

Declared in pyproject.toml as the ``app`` and ``upload`` entry points of the ``svbrdf.rig_commands``
group (:data:`server.fourier.command.RIG_COMMAND_GROUP`), so :mod:`server` adds them without naming
this package. Light to import: the app (:mod:`.app`: numpy, OpenCV, pygame) and the upload client
(:mod:`.upload`) load only when their verb runs.
"""

from __future__ import annotations


def register_app(subparsers):
    """Add the ``app`` verb to the ``svbrdf rig`` subcommands ``subparsers``."""
    p = subparsers.add_parser("app", help="the desktop rig app (pygame): calibrate, capture, solve, export")
    p.add_argument("-o", "--output", required=True, help="folder for the session and the result")
    p.add_argument("--camera", default="simulated", choices=("simulated", "opencv", "gphoto2", "manual"))
    p.add_argument("--camera-index", type=int, default=0, help="OpenCV camera index")
    p.add_argument("--import-folder", help="manual camera: folder the photos arrive in")
    p.add_argument("--display", type=int, default=0, help="index of the rig's monitor")
    p.add_argument("--windowed", action="store_true", help="a window instead of full screen")
    p.add_argument("--size", type=int, default=64, help="texels per side")
    p.add_argument("--sample", default="mix", help="simulated camera: the sample (server.fourier.SAMPLES)")
    p.add_argument("--frames", type=int, default=120, help="black/white frames per exposure")
    p.add_argument("--exposure", type=float, default=2.0, help="exposure per part photo (s)")
    p.add_argument("--monitor", default="1920x1080", help="monitor resolution COLSxROWS")
    p.add_argument("--pitch-mm", type=float, default=0.2766, help="monitor pixel pitch (mm)")
    p.add_argument("--screenshots", help="save each screen as a PNG here")
    p.add_argument("--auto", action="store_true", help="advance without key presses")
    p.set_defaults(run=_app)


def register_upload(subparsers):
    """Add the ``upload`` verb to the ``svbrdf rig`` subcommands ``subparsers``."""
    p = subparsers.add_parser("upload", help="upload a session to a server, follow the solve, download the result")
    p.add_argument("session", help="the session folder (or a zip of one)")
    p.add_argument("--server", required=True, help="the server's URL, e.g. http://192.168.1.20:8000")
    p.add_argument("--token", help="the server's API token, if it has one")
    p.add_argument("-o", "--output", help="result zip to write (default: SESSION-result.zip beside the session)")
    p.add_argument("--options", help="solver options as a JSON object, e.g. '{\"fit_kurtosis\": true}'")
    p.set_defaults(run=_upload)


def _app(args):
    from .app import main_args

    status = main_args(args)
    if status:
        raise SystemExit(status)


def _upload(args):
    from .upload import upload_session

    upload_session(args.session, args.server, token=args.token, output=args.output, options=args.options)
