"""Rig session folders (what the desktop app records and the server accepts) and result export.

A session is one folder::

    session.json          the manifest (below)
    photos/f00_p0.npy     part photo k of frequency j: f{j:02d}_p{k}.npy (float32 linear RGB)
                          or .png / .tif (16-bit linear, as a raw converter writes it)
    ...

``session.json``::

    {"version": 1,
     "rig": {...Rig.to_dict()...},
     "frequencies": [[0, 0], [1, 0], ...],
     "texels": {"shape": [H, W], "size_m": 0.05},
     "homography": [[...3 x 3...]],      # texel (col, row) -> photo pixel (x, y); identity if rectified
     "white_level": 1.0,                 # photo value at which pixels saturate
     "read_noise": 0.00025,              # photo noise standard deviation (same units)
     "photos": {"0": ["photos/f00_p0.npy", ... 4 names], ...}}

:func:`read_session` checks everything before loading (clear :class:`RigDataError`
for a missing or unreadable file, a missing frequency, a bad manifest),
rectifies each photo into the texel grid, recombines the parts and flags
saturated texels. :class:`SessionWriter` (and :func:`write_session`) records
into a temporary ``<name>.part`` folder renamed only when every photo is
there, so an interrupted capture leaves nothing half-written under the final name.
"""

from __future__ import annotations

import json
import pathlib
import re
import shutil

import cv2
import numpy as np

from .data import Measurements, RigDataError, check_frequencies
from .patterns import FREQUENCIES, recombine
from .rig import Rig, sample_points

MANIFEST = "session.json"
_PHOTO_NAME = re.compile(r"photos/f\d{2,3}_p[0-3]\.(npy|png|tif|tiff)")
"""Accepted photo paths (relative, inside photos/: nothing from a manifest can point elsewhere)."""
VERSION = 1


def photo_name(j, k, ext=".npy"):
    """Relative path of part photo k of frequency index j."""
    return f"photos/f{j:02d}_p{k}{ext}"


class SessionWriter:
    """Record a session photo by photo into ``<folder>.part``; :meth:`finish` renames it to ``folder``.

    Parameters
    ----------
    folder : str or Path
        Final session folder; must not exist yet.
    rig : Rig
    frequencies : (J, 2) array_like
    shape : (int, int)
        Texel grid (H, W) to rectify into.
    size_m : float
        Width of the texel grid on the sample (metres).
    homography : (3, 3) array_like, optional
        Texel (col, row) -> photo (x, y); identity when photos are already rectified.
    white_level, read_noise : float
        Photo value at which pixels saturate; photo noise standard deviation.
    extra : dict, optional
        More manifest content (calibration results, camera, timings).
    """

    def __init__(self, folder, rig, *, frequencies=FREQUENCIES, shape, size_m, homography=None, white_level=1.0,
                 read_noise=0.0, extra=None):
        self.folder = pathlib.Path(folder)
        if self.folder.exists():
            raise ValueError(f"session folder {self.folder} already exists")
        if not isinstance(rig, Rig):
            raise ValueError(f"rig must be a Rig, got {type(rig).__name__}")
        self.tmp = self.folder.with_name(self.folder.name + ".part")
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        (self.tmp / "photos").mkdir(parents=True)
        self.frequencies = np.asarray(frequencies, np.float64).reshape(-1, 2)
        self.manifest = {"version": VERSION, "rig": rig.to_dict(), "frequencies": self.frequencies.tolist(),
                         "texels": {"shape": [int(shape[0]), int(shape[1])], "size_m": float(size_m)},
                         "homography": (np.eye(3) if homography is None else np.asarray(homography)).tolist(),
                         "white_level": float(white_level), "read_noise": float(read_noise), "photos": {},
                         **(extra or {})}

    def add(self, j, k, photo):
        """Store part photo k (0..3) of frequency index j: (h, w, 3) linear float."""
        photo = np.asarray(photo, np.float32)
        if photo.ndim != 3 or photo.shape[2] != 3:
            raise ValueError(f"photo must be (h, w, 3), got {photo.shape}")
        if not (0 <= j < len(self.frequencies) and 0 <= k < 4):
            raise ValueError(f"no part ({j}, {k}) in this session")
        name = photo_name(j, k)
        np.save(self.tmp / name, photo)
        names = self.manifest["photos"].setdefault(str(j), [None] * 4)
        names[k] = name

    def finish(self):
        """Write the manifest and move the folder into place; returns its Path."""
        missing = [f"f{j:02d}_p{k}" for j in range(len(self.frequencies)) for k in range(4)
                   if self.manifest["photos"].get(str(j), [None] * 4)[k] is None]
        if missing:
            raise RigDataError("missing_file", f"cannot finish the session: {len(missing)} photos were not taken "
                               f"({', '.join(missing[:6])}{' ...' if len(missing) > 6 else ''})")
        (self.tmp / MANIFEST).write_text(json.dumps(self.manifest, indent=2))
        self.tmp.rename(self.folder)
        return self.folder

    def abort(self):
        """Remove the partial recording."""
        shutil.rmtree(self.tmp, ignore_errors=True)


def write_session(folder, photos, rig, *, frequencies=FREQUENCIES, **options):
    """Write a whole session folder from (J, 4, h, w, 3) linear part photos (see :class:`SessionWriter`)."""
    photos = np.asarray(photos, np.float32)
    freq = np.asarray(frequencies, np.float64).reshape(-1, 2)
    if photos.ndim != 5 or photos.shape[:2] != (len(freq), 4) or photos.shape[-1] != 3:
        raise ValueError(f"photos must be (J, 4, h, w, 3) with J = {len(freq)}, got {photos.shape}")
    writer = SessionWriter(folder, rig, frequencies=freq, **options)
    for j in range(len(freq)):
        for k in range(4):
            writer.add(j, k, photos[j, k])
    return writer.finish()


def read_manifest(folder):
    """The parsed, checked ``session.json`` of a session folder."""
    folder = pathlib.Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise RigDataError("missing_file", f"{folder} is not a rig session: {MANIFEST} is missing")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RigDataError("bad_manifest", f"{path} is not valid JSON: {exc}") from None
    for key in ("rig", "frequencies", "texels", "photos"):
        if key not in manifest:
            raise RigDataError("bad_manifest", f"{path} lacks the {key!r} entry")
    if manifest.get("version") != VERSION:
        raise RigDataError("bad_manifest", f"{path} has version {manifest.get('version')!r}, expected {VERSION}")
    return manifest


def read_session(folder, *, required=FREQUENCIES):
    """Rectified measurements and the rig of a session folder.

    Returns
    -------
    (Measurements, Rig)

    Raises
    ------
    RigDataError
        ``missing_file`` (every missing photo is listed), ``missing_frequencies``,
        ``bad_manifest``, ``bad_file``.
    """
    folder = pathlib.Path(folder)
    manifest = read_manifest(folder)
    try:
        rig = Rig.from_dict(manifest["rig"])
        freq = np.asarray(manifest["frequencies"], np.float64).reshape(-1, 2)
        shape = tuple(int(v) for v in manifest["texels"]["shape"])
        size_m = float(manifest["texels"]["size_m"])
        homography = np.asarray(manifest.get("homography", np.eye(3).tolist()), np.float64).reshape(3, 3)
        white = float(manifest.get("white_level", np.inf))
        read_noise = float(manifest.get("read_noise", 0.0))
    except (ValueError, TypeError, KeyError) as exc:
        raise RigDataError("bad_manifest", f"{folder / MANIFEST}: {exc}") from None
    names = manifest["photos"]
    if not isinstance(names, dict) or not all(isinstance(v, list) for v in names.values()):
        raise RigDataError("bad_manifest", f"{folder / MANIFEST}: 'photos' must map frequency indices to lists")
    bad = [name for v in names.values() for name in v if not (isinstance(name, str) and _PHOTO_NAME.fullmatch(name))]
    if bad:
        raise RigDataError("bad_manifest", f"{folder / MANIFEST}: photo names must look like photos/f00_p0.npy, "
                           f"got {str(bad[0])[:60]!r}")
    missing = [f"frequency {j}" for j in range(len(freq)) if str(j) not in names or len(names[str(j)]) != 4]
    missing += [name for j in range(len(freq)) for name in names.get(str(j), [])
                if not (folder / name).is_file()]
    if missing:
        raise RigDataError("missing_file", f"the session lacks {len(missing)} photos: "
                           + ", ".join(missing[:6]) + (" ..." if len(missing) > 6 else ""))
    z = np.zeros(shape + (len(freq), 3), np.complex64)
    saturated = np.zeros(shape + (len(freq),), bool)
    dc_sum = np.zeros(shape + (3,))
    for j in range(len(freq)):
        parts = np.stack([_rectify(_load_photo(folder / name), homography, shape) for name in names[str(j)]])
        saturated[:, :, j] = np.any(parts >= white, axis=(0, 3))
        z[:, :, j] = recombine(parts)
        dc_sum += parts.sum(0)
    meas_dc = dc_sum / len(freq) / 2                      # mean of I1 + I2: DC plus twice the ambient
    sigma = np.sqrt(np.maximum(2 * read_noise ** 2, 1e-4 * max(float(meas_dc.mean()), 1e-12) ** 2))
    meas = Measurements(z, freq, sample_points(shape, size_m), np.full(shape + (3,), sigma, np.float32),
                        ~saturated)
    check_frequencies(meas, required=required)
    return meas, rig


def _load_photo(path):
    try:
        if path.suffix == ".npy":
            img = np.load(path, allow_pickle=False)
        else:
            img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise ValueError("not an image")
            img = img[..., ::-1].astype(np.float32) / (65535.0 if img.dtype == np.uint16 else 255.0)
    except (OSError, ValueError) as exc:
        raise RigDataError("bad_file", f"cannot read photo {path}: {exc}") from None
    if img.ndim != 3 or img.shape[2] != 3 or not np.all(np.isfinite(img)):
        raise RigDataError("bad_file", f"photo {path} must be a finite (h, w, 3) image, got shape {img.shape}")
    return img.astype(np.float32)


def _rectify(img, homography, shape):
    rows, cols = shape
    if np.allclose(homography, np.eye(3)) and img.shape[:2] == (rows, cols):
        return img
    return cv2.warpPerspective(img, homography, (cols, rows), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_REPLICATE)


def export(result, folder, *, rig=None, manifest_extra=None, formats=("png16", "exr", "gltf")):
    """Write a :class:`~server.fourier.solve.FourierResult` with :func:`server.export.export_result`.

    The confidence map becomes ``confidence.png`` / ``.exr`` (``extra_images``);
    the solver's settings, timings and status go to the manifest.
    """
    from server.export import export_result

    extra = {"method": {"name": "fourier", "status": result.status, "message": result.message,
                        "settings": result.info.get("settings", {})},
             "timings": {"solve_s": result.info.get("time_s")},
             "quality": {"confidence_mean": float(result.confidence.mean())}}
    if rig is not None:
        extra["capture"] = {"rig": rig.to_dict()}
    extra.update(manifest_extra or {})
    images = {"confidence": result.confidence}
    if np.any(result.kurtosis != 1):
        images["kurtosis"] = np.clip(result.kurtosis / 2, 0, 1)
    return export_result(result.svbrdf, folder, manifest_extra=extra, formats=formats, extra_images=images)
