"""``svbrdf rig app``: the desktop app's verb of the ``svbrdf rig`` group.

Declared in pyproject.toml as the ``app`` entry point of the ``svbrdf.rig_commands`` group
(:data:`server.fourier.command.RIG_COMMAND_GROUP`), so :mod:`server` adds it without naming this
package. Light to import: the app itself (:mod:`tools.rig.app`, numpy, OpenCV, pygame) loads only when
the verb runs.
"""

from __future__ import annotations


def register(subparsers):
    """Add the ``app`` verb to the ``svbrdf rig`` subcommands ``subparsers``."""
    p = subparsers.add_parser("app", help="the desktop rig app (pygame): calibrate, capture, solve, export")
    add_app_arguments(p)
    p.set_defaults(run=_app)


def add_app_arguments(parser):
    """Add the options of the desktop app (:func:`tools.rig.app.main_args` reads them) to ``parser``."""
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


def _app(args):
    from .app import main_args

    status = main_args(args)
    if status:
        raise SystemExit(status)
