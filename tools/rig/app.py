"""The rig desktop app: guided calibration, pattern capture, local solve and export (pygame).

One full-screen window on the rig's monitor (``--display``) shows the
operator's guidance between steps and the patterns during capture (only
pure black and white frames; grey levels are on-times, see
:mod:`server.fourier.patterns`). Keys: space or return continues, escape
aborts (the partial session is removed). ``--auto`` advances by itself
(tests, unattended runs); with SDL's dummy video driver
(``SDL_VIDEODRIVER=dummy``) it runs headless, and ``--screenshots DIR`` saves
every screen as a PNG.

Steps (:class:`Workflow`): camera intrinsics (ChArUco views), sample plane
(the printed board where the sample goes), monitor pose (the board shown on
the monitor), emission falloff (white reference card under monitor spots),
capture (37 frequencies x 4 parts into a session folder of 16-bit linear PNGs,
:class:`server.fourier.session.SessionWriter`), solve
and export through the one reconstruction pipeline (:func:`server.reconstruct.reconstruct`, method ``fourier``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import time

import numpy as np

from server.command_line import CommandError
from server.fourier import FREQUENCIES, RigDataError, Session, on_counts, pattern_parts
from server.fourier.session import SessionWriter, read_session, upload_advice
from server.reconstruct import reconstruct

from . import calibration
from .calibration import Board, CalibrationError
from .cameras import Shot

SCREENS = ("welcome", "intrinsics", "sample_plane", "monitor_pose", "emission", "capture", "solve", "done")
"""The app's screens, in order (screenshot names)."""


@dataclasses.dataclass
class Settings:
    """What the operator sets before a session.

    Parameters
    ----------
    monitor_px : (int, int)
        Monitor resolution (cols, rows).
    pixel_pitch_m : float
        Monitor pixel size (metres), from its data sheet.
    sample_shape : (int, int)
        Texel grid (rows, cols) to reconstruct.
    sample_size_m : float
        Width of that grid on the sample (metres), centred on the printed board's centre.
    board : Board
        The printed ChArUco board.
    exposure_s, n_frames : float, int
        Exposure per part photo, and black/white frames shown during it.
    intrinsic_views : int
    white_level : float
        Photo value at which the camera saturates.
    reference_albedo : float
        Albedo of the white reference card (emission step).
    """

    monitor_px: tuple = (1920, 1080)
    pixel_pitch_m: float = 0.2766e-3
    sample_shape: tuple = (64, 64)
    sample_size_m: float = 0.05
    board: Board = Board((6, 5), 0.04)
    exposure_s: float = 2.0
    n_frames: int = 120
    intrinsic_views: int = 6
    white_level: float = 1.0
    reference_albedo: float = 0.8
    frequencies: np.ndarray = dataclasses.field(default_factory=lambda: FREQUENCIES.copy())

    def monitor_board(self):
        """The board the app displays for the monitor pose, and its (left, top) corner pixel."""
        cols, rows = self.monitor_px
        per = max(8, min(cols // 7, rows // 6))
        board = Board((6, 4), per * self.pixel_pitch_m)
        return board, (int((cols - 6 * per) // 2), int(rows - 4 * per - rows // 20))

    def spots(self):
        """Emission-calibration spots (col, row, half size) in monitor pixels: a 3 x 3 grid."""
        cols, rows = self.monitor_px
        half = max(4, cols // 20)
        return [(int(cols * fx), int(rows * fy), half) for fy in (0.2, 0.5, 0.8) for fx in (0.2, 0.5, 0.8)]


class Workflow:
    """The session logic, independent of the window (``display`` draws, ``camera`` shoots)."""

    def __init__(self, camera, display, settings, out):
        self.camera, self.display, self.settings = camera, display, settings
        self.out = pathlib.Path(out)
        self.state = {}

    def intrinsics(self):
        s = self.settings
        views = []
        for i in range(s.intrinsic_views):
            self.display.guide("intrinsics", "Camera intrinsics",
                               [f"Hold the printed board in front of the camera, tilted differently each time "
                                f"(view {i + 1} of {s.intrinsic_views})."], progress=i / s.intrinsic_views)
            views.append(self.camera.capture(Shot("intrinsics", i), exposure_s=0.1))
        k, dist, rms = calibration.calibrate_intrinsics(views, s.board)
        self.state.update(k=k, dist=dist, intrinsics_rms_px=rms)
        return rms

    def sample_plane(self):
        s = self.settings
        self.display.guide("sample_plane", "Sample plane",
                           ["Lay the printed ChArUco board flat where the sample will go, centred on the mark.",
                            "Do not move the camera from now on."])
        photo = self._undistort(self.camera.capture(Shot("sample_board"), exposure_s=0.2))
        r, t, rms = calibration.board_pose(photo, s.board, self.state["k"], np.zeros(5))
        self.state.update(sample_pose=(r, t), sample_rms_px=rms)
        return rms

    def monitor_pose(self):
        s = self.settings
        shown, corner = s.monitor_board()
        cols, rows = s.monitor_px
        per = int(round(shown.square_m / s.pixel_pitch_m))
        screen = np.zeros((rows, cols), np.uint8)
        img = shown.image(per)
        screen[corner[1]:corner[1] + img.shape[0], corner[0]:corner[0] + img.shape[1]] = img
        self.display.show(screen, "monitor_pose", "Monitor pose",
                          ["The monitor shows a ChArUco board; the camera must see it (and the sample area)."])
        photo = self._undistort(self.camera.capture(Shot("monitor_board"), exposure_s=0.2))
        r, t, rms = calibration.board_pose(photo, shown, self.state["k"], np.zeros(5))
        geometry = calibration.rig_geometry(self.state["sample_pose"], (r, t), s.board, corner, s.monitor_px,
                                            s.pixel_pitch_m)
        self.state.update(geometry=geometry, monitor_rms_px=rms)
        return geometry

    def emission(self):
        s = self.settings
        geometry = self.state["geometry"]
        hom = calibration.texel_homography(self.state["k"], self.state["sample_pose"], s.board, (8, 8), 0.03)
        dark = self._reading(self.camera.capture(Shot("dark"), exposure_s=s.exposure_s), hom)
        cos_list, values = [], []
        centre, u, v = (np.asarray(geometry[k]) for k in ("monitor_centre", "monitor_u", "monitor_v"))
        normal = np.cross(u, v)
        cols, rows = s.monitor_px
        for i, (col, row, half) in enumerate(s.spots()):
            screen = np.zeros((rows, cols), np.uint8)
            screen[row - half:row + half, col - half:col + half] = 255
            self.display.show(screen, "emission", "Emission falloff",
                              ["Place the white reference card on the sample plane.",
                               f"Spot {i + 1} of {len(s.spots())}."], progress=i / len(s.spots()))
            photo = self.camera.capture(Shot("spot", i), exposure_s=s.exposure_s)
            x = centre + ((col + 0.5) / cols - 0.5) * geometry["monitor_size_m"][0] * u \
                + (0.5 - (row + 0.5) / rows) * geometry["monitor_size_m"][1] * v
            r = np.linalg.norm(x)
            cos_m = float((-x / r) @ normal)
            geom = (2 * half * s.pixel_pitch_m) ** 2 * cos_m * (x[2] / r) / (np.pi * r * r)
            cos_list.append(cos_m)
            values.append((self._reading(photo, hom) - dark) / geom)
        emission, radiance = calibration.fit_emission(cos_list, values, reference_albedo=s.reference_albedo)
        self.state.update(emission=emission, radiance=radiance)
        return emission, radiance

    def capture(self):
        s = self.settings
        rig = calibration.make_rig(self.state["geometry"], s.monitor_px, self.state["emission"],
                                   self.state["radiance"])
        self.state["rig"] = rig
        hom = calibration.texel_homography(self.state["k"], self.state["sample_pose"], s.board, s.sample_shape,
                                           s.sample_size_m)
        extra = {"calibration": {k: float(self.state[k]) for k in ("intrinsics_rms_px", "sample_rms_px",
                                                                   "monitor_rms_px")},
                 "camera": {"backend": self.camera.name, "K": self.state["k"].tolist()}}
        writer = SessionWriter(self.out / "session", rig, frequencies=s.frequencies, shape=s.sample_shape,
                               size_m=s.sample_size_m, homography=hom, white_level=s.white_level, extra=extra)
        cols, rows = s.monitor_px
        total = len(s.frequencies) * 4
        try:
            for j, omega in enumerate(s.frequencies):
                parts = pattern_parts(omega, (rows, cols), sigma=rig.window_sigma)
                for k in range(4):
                    counts = on_counts(parts[k], s.n_frames, rng=j * 4 + k)
                    self.display.frames(counts, s.n_frames, "capture",
                                        f"Capturing frequency {tuple(int(v) for v in omega)}, part {k + 1} of 4",
                                        progress=(j * 4 + k) / total)
                    photo = self.camera.capture(Shot("pattern", j, k), exposure_s=s.exposure_s)
                    writer.add(j, k, self._undistort(photo))
            return writer.finish()
        except BaseException:
            writer.abort()
            raise

    def solve(self):
        meas, rig = read_session(self.out / "session", required=self.settings.frequencies)

        def progress(stage, frac, message=""):
            self.display.guide("solve", "Solving", [message or stage], progress=frac)

        result, files = reconstruct("fourier", Session(meas, rig, "session"), output=self.out / "result",
                                    progress=progress)
        self.state["result"] = result
        return files

    def _undistort(self, photo):
        dist = self.state.get("dist")
        if dist is None or not np.any(dist):
            return photo
        import cv2

        return cv2.undistort(photo, self.state["k"], dist)

    @staticmethod
    def _reading(photo, hom):
        import cv2

        patch = cv2.warpPerspective(photo, hom, (8, 8), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        return float(patch.mean())


class Display:
    """The pygame window: guidance screens, patterns and timed binary frames; optional screenshots."""

    def __init__(self, monitor_px, *, display_index=0, fullscreen=True, screenshots=None, auto=False, fps=60):
        self.pg = pygame = _import_pygame()
        pygame.display.init()
        pygame.font.init()
        flags = pygame.FULLSCREEN if fullscreen else 0
        self.size = tuple(int(v) for v in monitor_px)
        self.surface = pygame.display.set_mode(self.size, flags, display=display_index)
        pygame.display.set_caption("svbrdf rig")
        self.font = pygame.font.Font(None, max(18, self.size[1] // 24))
        self.title_font = pygame.font.Font(None, max(24, self.size[1] // 12))
        self.screenshots = None if screenshots is None else pathlib.Path(screenshots)
        if self.screenshots is not None:
            self.screenshots.mkdir(parents=True, exist_ok=True)
        self.auto, self.clock, self.fps = auto, pygame.time.Clock(), fps
        self.shot = set()

    def _text(self, title, lines, progress, y0=None):
        pg = self.pg
        w, h = self.size
        y = h // 10 if y0 is None else y0
        self.surface.blit(self.title_font.render(title, True, (255, 255, 255)), (w // 20, y))
        y += self.title_font.get_linesize() * 2
        for line in lines:
            self.surface.blit(self.font.render(line, True, (200, 200, 200)), (w // 20, y))
            y += self.font.get_linesize()
        if progress is not None:
            bar = pg.Rect(w // 20, h - h // 8, int((w - w // 10) * min(max(progress, 0), 1)), h // 40)
            pg.draw.rect(self.surface, (255, 255, 255), pg.Rect(w // 20, h - h // 8, w - w // 10, h // 40), 1)
            pg.draw.rect(self.surface, (255, 255, 255), bar)

    def _flip(self, screen):
        self.pg.display.flip()
        self._events()
        if self.screenshots is not None and screen not in self.shot:
            self.pg.image.save(self.surface, str(self.screenshots / f"{SCREENS.index(screen):02d}_{screen}.png"))
            self.shot.add(screen)

    def _events(self):
        for event in self.pg.event.get():
            if event.type == self.pg.QUIT or (event.type == self.pg.KEYDOWN and event.key == self.pg.K_ESCAPE):
                raise KeyboardInterrupt("aborted by the operator")

    def guide(self, screen, title, lines, *, progress=None):
        self.surface.fill((20, 20, 28))
        self._text(title, lines, progress)
        self._flip(screen)

    def wait(self, screen, title, lines):
        """A guidance screen that waits for space/return (or not, with ``auto``)."""
        self.guide(screen, title, lines + ["", "Press space to continue, escape to abort."])
        while not self.auto:
            for event in self.pg.event.get():
                if event.type == self.pg.QUIT or (event.type == self.pg.KEYDOWN and event.key == self.pg.K_ESCAPE):
                    raise KeyboardInterrupt("aborted by the operator")
                if event.type == self.pg.KEYDOWN and event.key in (self.pg.K_SPACE, self.pg.K_RETURN):
                    return
            self.clock.tick(30)

    def show(self, image, screen, title, lines, *, progress=None):
        """Show a grey image (rows, cols) uint8 full-screen (guidance text only in the screenshot's corner)."""
        arr = np.repeat(np.asarray(image, np.uint8).T[..., None], 3, -1)
        self.pg.surfarray.blit_array(self.surface, arr)
        self._flip(screen)
        if self.screenshots is not None and f"{screen}_text" not in self.shot:
            self._text(title, lines, progress, y0=self.size[1] // 40)
            self.pg.image.save(self.surface, str(self.screenshots / f"{SCREENS.index(screen):02d}_{screen}_guide.png"))
            self.shot.add(f"{screen}_text")

    def frames(self, counts, n_frames, screen, title, *, progress=None):
        """Show the pure black/white frames of one exposure at the display's frame rate."""
        counts_t = np.asarray(counts).T
        for k in range(int(n_frames)):
            frame = np.where(counts_t > k, 255, 0).astype(np.uint8)
            self.pg.surfarray.blit_array(self.surface, np.repeat(frame[..., None], 3, -1))
            self.pg.display.flip()
            self._events()
            if not self.auto:
                self.clock.tick(self.fps)
        if self.screenshots is not None and screen not in self.shot:
            self._text(title, [], progress, y0=self.size[1] // 40)
            self._flip(screen)

    def close(self):
        self.pg.display.quit()


def run(camera, settings, out, *, display):
    """Run every step; returns the workflow (its ``state`` holds the calibration and the result)."""
    flow = Workflow(camera, display, settings, out)
    out = pathlib.Path(out)
    if (out / "session").exists():
        raise ValueError(f"{out / 'session'} already exists: choose a new output folder")
    display.wait("welcome", "svbrdf rig", [f"Camera: {camera.name}", f"Session folder: {out}",
                                           f"Sample: {settings.sample_shape[1]} x {settings.sample_shape[0]} texels, "
                                           f"{settings.sample_size_m * 100:.1f} cm"])
    rms = flow.intrinsics()
    display.wait("intrinsics", "Camera intrinsics", [f"Calibrated: RMS reprojection error {rms:.2f} px."])
    flow.sample_plane()
    flow.monitor_pose()
    g = flow.state["geometry"]
    display.wait("monitor_pose", "Geometry", [f"Camera at {np.round(g['eye'], 3).tolist()} m",
                                              f"Monitor centre {np.round(g['monitor_centre'], 3).tolist()} m"])
    emission, radiance = flow.emission()
    display.wait("emission", "Emission falloff", [f"cos^{emission_exponent(emission):.2f} falloff, "
                                                  f"white radiance {radiance:.3f}"])
    t0 = time.perf_counter()
    folder = flow.capture()
    nbytes = sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())
    advice = upload_advice(nbytes)
    display.wait("capture", "Capture done", [f"{len(settings.frequencies) * 4} photos in "
                                             f"{time.perf_counter() - t0:.0f} s, {nbytes / 2**20:.1f} MiB on disk",
                                             *([f"To upload: {advice}."] if advice else []), "Solving next."])
    flow.solve()
    res = flow.state["result"]
    display.wait("done", "Done", [res.info["message"], f"Maps and material.gltf in {out / 'result'}",
                                  f"Mean confidence {res.info['confidence']['mean']:.2f}"])
    return flow


def emission_exponent(emission):
    """The k of a cos^k :class:`~server.fourier.Emission` (fitted through its samples)."""
    c = np.cos(np.radians(emission.angle_deg[1:]))
    return float(np.polyfit(np.log(c), np.log(emission.value[1:]), 1)[0])


def _import_pygame():
    """The :mod:`pygame` module, imported quietly.

    Raises
    ------
    server.command_line.CommandError
        One line saying how to install it, when pygame is not installed (it is the ``rig`` extra).
    """
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise CommandError("the rig app needs pygame, which is not installed: "
                           "pip install 'svbrdf-capture[rig]' (or pip install pygame)") from None
    return pygame


def main_args(args):
    """Run ``svbrdf rig app``: ``args`` are the verb's parsed options (:func:`.command.register_app`); 0 on success."""
    from server.fourier import SAMPLES, default_rig

    from .cameras import open_camera

    _import_pygame()
    try:
        cols, rows = (int(v) for v in args.monitor.lower().split("x"))
    except ValueError:
        raise ValueError(f"--monitor must be COLSxROWS like 1920x1080, got {args.monitor!r}") from None
    settings = Settings(monitor_px=(cols, rows), pixel_pitch_m=args.pitch_mm / 1000, sample_shape=(args.size, args.size),
                        n_frames=args.frames, exposure_s=args.exposure)
    if args.camera == "simulated":
        if args.sample not in SAMPLES:
            raise ValueError(f"--sample must be one of {', '.join(SAMPLES)}")
        rig = default_rig(monitor_size_m=(cols * settings.pixel_pitch_m, rows * settings.pixel_pitch_m),
                          monitor_px=(cols, rows))
        camera = open_camera("simulated", rig=rig, material=SAMPLES[args.sample]((args.size, args.size), rng=1),
                             size_m=settings.sample_size_m, board=settings.board,
                             monitor_board=settings.monitor_board(), spots=settings.spots())
    elif args.camera == "opencv":
        camera = open_camera("opencv", index=args.camera_index)
    elif args.camera == "manual":
        if not args.import_folder:
            raise ValueError("--import-folder is required with --camera manual")
        camera = open_camera("manual", folder=args.import_folder)
    else:
        camera = open_camera("gphoto2")
    display = Display(settings.monitor_px, display_index=args.display, fullscreen=not args.windowed,
                      screenshots=args.screenshots, auto=args.auto)
    try:
        flow = run(camera, settings, args.output, display=display)
    except KeyboardInterrupt:
        print("aborted; the partial session was removed")
        return 1
    except RigDataError as exc:
        raise ValueError(exc.message) from None
    finally:
        display.close()
    res = flow.state["result"]
    print(json.dumps({"status": res.info["status"], "message": res.info["message"], "result": str(pathlib.Path(args.output) / "result"),
                      "calibration": {k: flow.state[k] for k in ("intrinsics_rms_px", "sample_rms_px",
                                                                 "monitor_rms_px", "radiance")}}, indent=1))
    return 0


__all__ = ["SCREENS", "CalibrationError", "Display", "Settings", "Workflow", "main_args", "run"]
