"""Camera backends of the rig app: simulated, OpenCV (UVC), gphoto2 (DSLR tethering) and manual.

Every backend has ``name`` and ``capture(shot, *, exposure_s) -> (h, w, 3) float32``
linear RGB. ``shot`` (:class:`Shot`) says what the monitor shows at the time;
real cameras ignore it (they see it), the simulated one renders from it,
since it cannot look at the screen.

- :class:`SimulatedCamera`: a pinhole camera at the rig's eye position. Its photos
  are the true scene: the printed board, the monitor (showing a board or a
  spot), the checkerboard views for the intrinsics, and under each pattern part
  the sample's radiance from :func:`server.fourier.simulate` plus ambient light and
  noise, all projected through its own K and pose, so the app's calibration
  has to recover them.
- :class:`OpenCVCamera`: ``cv2.VideoCapture(index)``; frames are sRGB, linearised
  with :func:`server.capture.srgb_to_linear` (set a fixed exposure in the driver).
- :class:`GPhoto2Camera`: the ``gphoto2`` Python package (optional dependency);
  captures to a temporary file and decodes it with :func:`server.capture.load_photo`.
- :class:`ManualCamera`: tells the operator when to press the shutter (through
  ``prompt``) and imports the newest image file that appears in a folder.
"""

from __future__ import annotations

import dataclasses
import pathlib
import tempfile
import time

import cv2
import numpy as np

from server.fourier import FREQUENCIES, sample_points, simulate

from .calibration import Board


@dataclasses.dataclass(frozen=True)
class Shot:
    """What is on the monitor: ``kind`` in {"pattern", "sample_board", "monitor_board", "intrinsics", "spot",
    "dark"}, with ``index`` (frequency index, view or spot number) and ``part`` (0..3) for patterns."""

    kind: str
    index: int = 0
    part: int = 0


class CameraError(RuntimeError):
    """The camera could not deliver a photo (one-line message for the operator)."""


class SimulatedCamera:
    """A virtual camera and scene driven by the simulator (see the module notes).

    Parameters
    ----------
    rig : Rig
        The true rig (the app has to calibrate it).
    material : SVBRDF
        The sample, centred on the origin, ``size_m`` wide.
    size_m : float
    image_size : (int, int)
        Photo (width, height).
    focal_px : float
    board : Board
        The printed board lying on the sample plane during the sample-plane step.
    monitor_board : (Board, (int, int))
        The board the app displays on the monitor (``square_m`` = its displayed size)
        and the (left, top) monitor pixel of its corner.
    spots : sequence of (int, int, int)
        (col, row, half size) of the emission-calibration spots, in monitor pixels.
    ambient, read_noise, shot_noise : float
    rng : Generator or int
    """

    name = "simulated"

    def __init__(self, rig, material, size_m, *, image_size=(800, 600), focal_px=300.0, board=Board(),
                 monitor_board=(None, (0, 0)), spots=(), ambient=0.01, read_noise=2.5e-4, shot_noise=2.5e-5,
                 rng=0, frequencies=FREQUENCIES, reference_albedo=0.8):
        self.rig, self.material, self.size_m = rig, material, float(size_m)
        self.w, self.h = image_size
        self.k = np.array([[focal_px, 0, (self.w - 1) / 2], [0, focal_px, (self.h - 1) / 2], [0, 0, 1.0]])
        self.board, self.monitor_board, self.spots = board, monitor_board, list(spots)
        self.ambient, self.read_noise, self.shot_noise = ambient, read_noise, shot_noise
        self.rng = np.random.default_rng(rng)
        self.frequencies = np.asarray(frequencies)
        self.reference_albedo = reference_albedo
        eye = np.asarray(rig.eye)
        z = -eye / np.linalg.norm(eye)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        self.r = np.stack([x, y, z])                   # world -> camera rows
        self.t = -self.r @ eye
        self._measured = None

    # geometry -------------------------------------------------------------------------------
    def _homography(self, plane_from_px):
        """Homography from a plane's 2-D pixel coordinates (3, 3 affine into homogeneous world (4, 3))."""
        hom = self.k @ np.column_stack([self.r, self.t]) @ plane_from_px
        return hom / hom[2, 2]

    def _sample_plane(self, px_m, origin):
        """Plane pixel (x, y) -> world: x along +x, y down = -y, from world point ``origin`` (top-left)."""
        return np.array([[px_m, 0, origin[0]], [0, -px_m, origin[1]], [0, 0, 0], [0, 0, 1.0]])

    def _monitor_plane(self):
        """Monitor pixel (c, r) corner coordinates -> world."""
        rig = self.rig
        cols, rows = rig.monitor_px
        pitch = rig.monitor_size_m[0] / cols
        u, v = np.asarray(rig.monitor_u), np.asarray(rig.monitor_v)
        corner = (np.asarray(rig.monitor_centre) - u * rig.monitor_size_m[0] / 2 + v * rig.monitor_size_m[1] / 2)
        return np.column_stack([np.append(u * pitch, 0), np.append(-v * pitch, 0), np.append(corner, 1)])

    def _warp(self, texture, plane_from_px, background=0.0):
        hom = self._homography(plane_from_px)
        out = cv2.warpPerspective(np.ascontiguousarray(texture, np.float32), hom, (self.w, self.h),
                                  flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background)
        mask = cv2.warpPerspective(np.ones(texture.shape[:2], np.float32), hom, (self.w, self.h),
                                   flags=cv2.INTER_LINEAR)
        return out, mask

    def texel_homography(self, shape):
        """The true texel -> photo homography (for tests)."""
        rows, cols = shape
        h = self.size_m / cols
        origin = (-(cols - 1) / 2 * h, (rows - 1) / 2 * h)
        return self._homography(self._sample_plane(h, origin))

    # scenes -------------------------------------------------------------------------------
    def _board_photo(self):
        per = 60
        img = self.board.image(per).astype(np.float32) / 255.0 * 0.8
        bw, bh = self.board.size_m
        return self._warp(np.repeat(img[..., None], 3, -1), self._sample_plane(self.board.square_m / per,
                                                                              (-bw / 2, bh / 2)))[0]

    def _monitor_photo(self, image):
        return self._warp(image, self._monitor_plane())

    def _intrinsics_photo(self, index):
        """The printed board held at one of several tilts in front of the camera."""
        angle = np.radians([-25, 0, 25, -15, 15, 0, 20, -20][index % 8])
        axis = [(1, 0, 0), (0, 1, 0)][index % 2]
        rot = cv2.Rodrigues(np.asarray(axis, float) * angle)[0]
        per = 60
        img = self.board.image(per).astype(np.float32) / 255.0 * 0.8
        bw, bh = self.board.size_m
        s = self.board.square_m / per
        local = np.array([[s, 0, -bw / 2], [0, s, -bh / 2], [0, 0, 0]])
        plane = rot @ local
        plane[2, 2] += 0.25
        hom = self.k @ plane
        hom /= hom[2, 2]
        out = cv2.warpPerspective(np.repeat(img[..., None], 3, -1), hom, (self.w, self.h), borderValue=0.2)
        return out

    def _spot_photo(self, index):
        """The white reference card on the sample plane lit by one small square of the monitor."""
        col, row, half = self.spots[index]
        rig = self.rig
        cols, rows = rig.monitor_px
        pitch = rig.monitor_size_m[0] / cols
        centre = self._monitor_plane() @ np.array([col + 0.5, row + 0.5, 1.0])
        area = (2 * half * pitch) ** 2
        n = 64
        pts = sample_points((n, n), 0.1).reshape(-1, 3).astype(np.float64)
        d = centre[:3] - pts
        r = np.linalg.norm(d, axis=1)
        cos_m = (-(d / r[:, None]) @ rig.normal)
        value = (rig.radiance * self.reference_albedo / np.pi * rig.emission(cos_m) * cos_m * d[:, 2] / r * area
                 / r ** 2)
        tex = np.repeat(value.reshape(n, n, 1), 3, -1).astype(np.float32)
        h = 0.1 / n
        return self._warp(tex, self._sample_plane(h, (-(n - 1) / 2 * h, (n - 1) / 2 * h)))[0]

    def _pattern_photo(self, j, k):
        rows, cols = self.material.shape
        if self._measured is None:
            z, dc = simulate(self.material, self.rig, sample_points((rows, cols), self.size_m),
                             frequencies=self.frequencies)
            self._measured = (z, dc)
        z, dc = self._measured
        c, s = z[:, :, j].real, -z[:, :, j].imag
        part = 0.5 * dc + 0.5 * [c, -c, s, -s][k]
        h = self.size_m / cols
        return self._warp(part.astype(np.float32), self._sample_plane(h, (-(cols - 1) / 2 * h, (rows - 1) / 2 * h)))[0]

    def capture(self, shot, *, exposure_s=1.0):
        if shot.kind == "pattern":
            img = self._pattern_photo(shot.index, shot.part)
        elif shot.kind == "sample_board":
            img = self._board_photo()
        elif shot.kind == "monitor_board":
            shown, (left, top) = self.monitor_board
            cols, rows = self.rig.monitor_px
            per = int(round(shown.square_m / (self.rig.monitor_size_m[0] / cols)))
            screen = np.zeros((rows, cols), np.float32)
            b = shown.image(per).astype(np.float32) / 255.0
            screen[top:top + b.shape[0], left:left + b.shape[1]] = b
            img = self._monitor_photo(np.repeat(screen[..., None], 3, -1) * 0.8)[0]
        elif shot.kind == "intrinsics":
            img = self._intrinsics_photo(shot.index)
        elif shot.kind == "spot":
            img = self._spot_photo(shot.index)
        elif shot.kind == "dark":
            img = np.zeros((self.h, self.w, 3), np.float32)
        else:
            raise CameraError(f"the simulated camera cannot show {shot.kind!r}")
        img = img + self.ambient
        noise = self.rng.standard_normal(img.shape) * np.sqrt(self.read_noise ** 2 + self.shot_noise * img)
        return (img + noise).astype(np.float32)


class OpenCVCamera:
    """A UVC camera through ``cv2.VideoCapture`` (sRGB frames, linearised)."""

    name = "opencv"

    def __init__(self, index=0):
        self.cap = cv2.VideoCapture(int(index))
        if not self.cap.isOpened():
            raise CameraError(f"no camera at OpenCV index {index}")

    def capture(self, shot, *, exposure_s=1.0):
        from server.capture import srgb_to_linear

        self.cap.grab()                      # drop a frame that may predate the pattern
        ok, frame = self.cap.read()
        if not ok:
            raise CameraError("the OpenCV camera returned no frame")
        return srgb_to_linear(frame[..., ::-1].astype(np.float32) / 255.0)


class GPhoto2Camera:
    """A tethered DSLR through the ``gphoto2`` package (``pip install gphoto2``)."""

    name = "gphoto2"

    def __init__(self):
        try:
            import gphoto2
        except ImportError:
            raise CameraError("the gphoto2 backend needs the 'gphoto2' Python package (pip install gphoto2)") from None
        self.gp = gphoto2
        self.camera = gphoto2.Camera()
        try:
            self.camera.init()
        except gphoto2.GPhoto2Error as exc:
            raise CameraError(f"no tethered camera found: {exc}") from None

    def capture(self, shot, *, exposure_s=1.0):
        from server.capture import load_photo

        path = self.camera.capture(self.gp.GP_CAPTURE_IMAGE)
        target = pathlib.Path(tempfile.mkdtemp()) / path.name
        self.camera.file_get(path.folder, path.name, self.gp.GP_FILE_TYPE_NORMAL).save(str(target))
        return load_photo(str(target)).linear


class ManualCamera:
    """The operator presses the shutter when told; photos are imported from ``folder`` as they appear."""

    name = "manual"

    def __init__(self, folder, *, prompt=print, timeout_s=120.0, poll_s=0.25):
        self.folder = pathlib.Path(folder)
        if not self.folder.is_dir():
            raise CameraError(f"manual import folder {self.folder} does not exist")
        self.prompt, self.timeout_s, self.poll_s = prompt, timeout_s, poll_s
        self.seen = {p.name for p in self.folder.iterdir()}

    def capture(self, shot, *, exposure_s=1.0):
        from server.capture import load_photo

        self.prompt(f"press the shutter now ({exposure_s:g} s exposure) for {shot.kind} {shot.index}/{shot.part}")
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            new = sorted(p for p in self.folder.iterdir() if p.name not in self.seen and p.is_file())
            if new:
                self.seen.add(new[0].name)
                time.sleep(self.poll_s)          # let the camera finish writing
                return load_photo(str(new[0])).linear
            time.sleep(self.poll_s)
        raise CameraError(f"no new photo appeared in {self.folder} within {self.timeout_s:.0f} s")


def open_camera(kind, **options):
    """A backend by name: simulated, opencv, gphoto2 or manual."""
    kinds = {"simulated": SimulatedCamera, "opencv": OpenCVCamera, "gphoto2": GPhoto2Camera, "manual": ManualCamera}
    if kind not in kinds:
        raise ValueError(f"camera must be one of {sorted(kinds)}, got {kind!r}")
    return kinds[kind](**options)


__all__ = ["CameraError", "GPhoto2Camera", "ManualCamera", "OpenCVCamera", "Shot", "SimulatedCamera", "open_camera"]
