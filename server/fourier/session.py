"""Rig session folders: what the desktop app records and the server accepts, and their zip archives.

A session is one folder::

    session.json          the manifest (below)
    photos/f00_p0.png     part photo k of frequency j: f{j:02d}_p{k}.png, 16-bit linear RGB (the default;
                          also .tif), or .npy (float32 linear RGB)
    ...

``session.json``::

    {"version": 2,
     "rig": {...Rig.to_dict()...},
     "frequencies": [[0, 0], [1, 0], ...],
     "texels": {"shape": [H, W], "size_m": 0.05},
     "homography": [[...3 x 3...]],      # texel (col, row) -> photo pixel (x, y); identity if rectified
     "white_level": 65535,               # photo code at which pixels saturate
     "black_level": 1024,                # photo code of no light
     "read_noise": 0.00025,              # photo noise standard deviation, in units of white - black
     "shot_noise": 0.000025,             # photon noise: variance per unit photo value (same units; optional)
     "photos": {"0": ["photos/f00_p0.png", ... 4 names], ...}}

**Photo values.** Reading turns a photo's codes into linear values
``(code - black_level) / (white_level - black_level)``, so 1 is the
saturation level, and flags codes at or above ``white_level`` as saturated;
the rig's ``radiance``, ``read_noise`` and ``shot_noise`` are in these units
(the noise of Re z and Im z is ``sqrt(2 read_noise^2 + shot_noise (I1 + I2))``
per texel).
:class:`SessionWriter` takes linear photos in the camera's units with the
camera's saturation level ``white_level`` and stores them so: as 16-bit
PNG codes (black level 1024, so read noise below black is kept, white level
65535: steps of 1.6e-5 of white) or, with ``photo_format="npy"``, as float32
values (black 0, white 1); it divides the rig's radiance and the read noise
by the camera's white level likewise. Version 1 sessions (no black level,
``white_level`` a photo value, integer photos read as code / max code) are
still read.

**Size.** A PNG session of 37 frequencies is 148 photos of 6 bytes a pixel
before compression; noise fills the low bits, so the zip is ~70 % of that
(docs/fourier.md, "Sessions on disk"). :func:`upload_advice` says when an
archive exceeds the service's default upload limit and how to raise it.

:func:`read_session` checks everything before loading (clear :class:`RigDataError`
for a missing or unreadable file, a missing frequency, a bad manifest),
rectifies each photo into the texel grid, recombines the parts and flags
saturated texels. :class:`SessionWriter` (and :func:`write_session`) records
into a temporary ``<name>.part`` folder renamed only when every photo is
there, so an interrupted capture leaves nothing half-written under the final name.

A session travels as a zip archive (:func:`pack_session`: the manifest and the
photos it lists, relative to the session folder). :func:`unpack_session`
extracts one that came from elsewhere (the server's uploads) and trusts
nothing in it: only ``zip`` archives with stored or deflated members, no
absolute, ``..``, backslash or symbolic-link member, exactly one manifest,
a cap on the total unpacked size (a zip bomb is refused from the archive's
directory, before anything is written, and ``zipfile`` never inflates a
member past its declared size), and only the manifest and photo-named files
are written. Messages name files relative to the session folder.
"""

from __future__ import annotations

import io
import json
import math
import pathlib
import re
import shutil
import stat
import warnings
import zipfile
import zlib

import cv2
import numpy as np
import PIL.Image

from server.capture import DEFAULT_UPLOAD_LIMIT, clipped_mask

from .data import Measurements, RigDataError, check_frequencies
from .patterns import FREQUENCIES, recombine
from .rig import Rig, sample_points

MANIFEST = "session.json"
_PHOTO_NAME = re.compile(r"photos/f\d{2,3}_p[0-3]\.(npy|png|tif|tiff)")
"""Accepted photo paths (relative, inside photos/: nothing from a manifest can point elsewhere)."""
VERSION = 2
READ_VERSIONS = (1, 2)
"""Session versions :func:`read_session` reads (1: no black level, white level as a photo value)."""
PHOTO_FORMATS = {"png16": (".png", 1024, 65535), "npy": (".npy", 0.0, 1.0)}
"""Photo formats :class:`SessionWriter` writes: file suffix, black level and white level (codes)."""
MAX_ARCHIVE_MEMBERS = 10_000
"""Most entries :func:`unpack_session` reads from an archive (a session of 37 frequencies has 149)."""
_ZIP_METHODS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
"""Member compressions accepted from outside: deflate bounds its output per read, bzip2 and LZMA do not."""


def photo_name(j, k, ext=".png"):
    """Relative path of part photo k of frequency index j."""
    return f"photos/f{j:02d}_p{k}{ext}"


def upload_advice(nbytes, *, limit=None):
    """None if an archive of ``nbytes`` fits the upload limit (default :data:`DEFAULT_UPLOAD_LIMIT`), else a
    message saying how to raise it."""
    limit = DEFAULT_UPLOAD_LIMIT if limit is None else limit
    if nbytes <= limit:
        return None
    need = 2 ** int(np.ceil(np.log2(nbytes)))
    return (f"the session archive is {nbytes / 2**20:.0f} MiB, more than the {limit / 2**20:g} MiB a server "
            f"accepts by default: start the server with SVBRDF_MAX_CONTENT_LENGTH={need} (bytes) or more, or "
            "record a smaller texel grid")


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
        Photos are stored cropped to the texel grid's bounding box in the photo
        (plus 2 pixels), and the manifest's homography says so.
    white_level, read_noise, shot_noise : float
        The camera's saturation level, photo noise standard deviation and
        photon noise (variance per unit photo value), in the units of the
        photos given to :meth:`add` (and of ``rig.radiance``).
    photo_format : {"png16", "npy"}
        16-bit linear PNG (default) or float32 ``.npy`` files (see the module notes).
    extra : dict, optional
        More manifest content (calibration results, camera, timings).
    """

    def __init__(self, folder, rig, *, frequencies=FREQUENCIES, shape, size_m, homography=None, white_level=1.0,
                 read_noise=0.0, shot_noise=0.0, photo_format="png16", extra=None):
        self.folder = pathlib.Path(folder)
        if self.folder.exists():
            raise ValueError(f"session folder {self.folder} already exists")
        if not isinstance(rig, Rig):
            raise ValueError(f"rig must be a Rig, got {type(rig).__name__}")
        if photo_format not in PHOTO_FORMATS:
            raise ValueError(f"photo_format must be one of {sorted(PHOTO_FORMATS)}, got {photo_format!r}")
        if not (np.isfinite(white_level) and white_level > 0):
            raise ValueError(f"white_level must be positive, got {white_level!r}")
        self.ext, black, white = PHOTO_FORMATS[photo_format]
        self.white = float(white_level)
        self.tmp = self.folder.with_name(self.folder.name + ".part")
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        (self.tmp / "photos").mkdir(parents=True)
        self.frequencies = np.asarray(frequencies, np.float64).reshape(-1, 2)
        self.levels = (black, white)
        self.homography = np.eye(3) if homography is None else np.asarray(homography, np.float64).reshape(3, 3)
        self.shape = (int(shape[0]), int(shape[1]))
        self.window = None                               # (row slice, col slice) of the photos kept, from the first
        self.manifest = {"version": VERSION, "rig": rig.replace(radiance=rig.radiance / self.white).to_dict(),
                         "frequencies": self.frequencies.tolist(),
                         "texels": {"shape": [int(shape[0]), int(shape[1])], "size_m": float(size_m)},
                         "homography": self.homography.tolist(),
                         "white_level": white, "black_level": black, "read_noise": float(read_noise) / self.white,
                         "shot_noise": float(shot_noise) / self.white,
                         "photos": {}, **(extra or {})}

    def add(self, j, k, photo):
        """Store part photo k (0..3) of frequency index j: (h, w, 3) linear, in the camera's units."""
        photo = np.asarray(photo, np.float32)
        if photo.ndim != 3 or photo.shape[2] != 3:
            raise ValueError(f"photo must be (h, w, 3), got {photo.shape}")
        if not (0 <= j < len(self.frequencies) and 0 <= k < 4):
            raise ValueError(f"no part ({j}, {k}) in this session")
        if self.window is None:
            self.window = self._crop(photo.shape[:2])
        elif photo.shape[:2] != self.photo_size:
            raise ValueError(f"photo must be {self.photo_size} like the first one, got {photo.shape[:2]}")
        photo = photo[self.window]
        name = photo_name(j, k, self.ext)
        black, white = self.levels
        if self.ext == ".npy":
            np.save(self.tmp / name, photo / np.float32(self.white))
        else:
            code = np.clip(np.round(black + photo / self.white * (white - black)), 0, 65535).astype(np.uint16)
            if not cv2.imwrite(str(self.tmp / name), np.ascontiguousarray(code[..., ::-1]),
                               [cv2.IMWRITE_PNG_COMPRESSION, 1]):
                raise OSError(f"cannot write {self.tmp / name}")
        names = self.manifest["photos"].setdefault(str(j), [None] * 4)
        names[k] = name

    def _crop(self, size):
        """The window of the photos around the texel grid; records the cropped photos' homography."""
        self.photo_size = size
        rows, cols = self.shape
        corners = np.array([[c, r, 1.0] for c in (-0.5, cols - 0.5) for r in (-0.5, rows - 0.5)]) @ self.homography.T
        xy = corners[:, :2] / corners[:, 2:]
        x0, y0 = (int(max(0, np.floor(v) - 2)) for v in xy.min(0))
        x1, y1 = (int(min(n, np.ceil(v) + 3)) for v, n in zip(xy.max(0), (size[1], size[0])))
        if x1 <= x0 or y1 <= y0:
            raise ValueError("the homography maps the texel grid outside the photo")
        shift = np.array([[1.0, 0, -x0], [0, 1, -y0], [0, 0, 1]])
        self.manifest["homography"] = (shift @ self.homography).tolist()
        return slice(y0, y1), slice(x0, x1)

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
        raise RigDataError("bad_manifest", f"{MANIFEST} is not valid JSON: {exc}") from None
    if not isinstance(manifest, dict):
        raise RigDataError("bad_manifest", f"{MANIFEST} must hold a JSON object")
    for key in ("rig", "frequencies", "texels", "photos"):
        if key not in manifest:
            raise RigDataError("bad_manifest", f"{MANIFEST} lacks the {key!r} entry")
    if manifest.get("version") not in READ_VERSIONS:
        raise RigDataError("bad_manifest", f"{MANIFEST} has version {manifest.get('version')!r}, expected one of "
                                           f"{list(READ_VERSIONS)}")
    return manifest


def _photo_names(folder, manifest, n_freq):
    """The manifest's part-photo names per frequency, checked: safe names, four per frequency, all present."""
    names = manifest["photos"]
    if not isinstance(names, dict) or not all(isinstance(v, list) for v in names.values()):
        raise RigDataError("bad_manifest", f"{MANIFEST}: 'photos' must map frequency indices to lists")
    bad = [name for v in names.values() for name in v if not (isinstance(name, str) and _PHOTO_NAME.fullmatch(name))]
    if bad:
        raise RigDataError("bad_manifest", f"{MANIFEST}: photo names must look like photos/f00_p0.png, "
                           f"got {str(bad[0])[:60]!r}")
    missing = [f"frequency {j}" for j in range(n_freq) if str(j) not in names or len(names[str(j)]) != 4]
    missing += [name for j in range(n_freq) for name in names.get(str(j), []) if not (folder / name).is_file()]
    if missing:
        raise RigDataError("missing_file", f"the session lacks {len(missing)} photos: "
                           + ", ".join(missing[:6]) + (" ..." if len(missing) > 6 else ""))
    return [names[str(j)] for j in range(n_freq)]


def read_session(folder, *, required=FREQUENCIES, max_texels=None, max_pixels=None):
    """Rectified measurements and the rig of a session folder.

    Parameters
    ----------
    folder : str or Path
        The session folder (``session.json`` and ``photos/``).
    required : (K, 2) array_like
        Frequencies the session must have (default all 37); DC always.
    max_texels : int, optional
        Largest texel grid (rows x cols) accepted; None: any.
    max_pixels : int, optional
        Largest photo (width x height) decoded, checked from each file's
        header before it is read; None: any.

    Returns
    -------
    (Measurements, Rig)

    Raises
    ------
    RigDataError
        ``missing_file`` (every missing photo is listed), ``missing_frequencies``,
        ``bad_manifest``, ``calibration`` (an unusable rig or homography),
        ``bad_file``, ``too_many_texels``, ``image_too_large``.
    """
    folder = pathlib.Path(folder)
    manifest = read_manifest(folder)
    try:
        rig = Rig.from_dict(manifest["rig"])
    except (ValueError, TypeError) as exc:
        raise RigDataError("calibration", f"the rig calibration in {MANIFEST} is unusable ({exc}); calibrate "
                                          "the rig again") from None
    try:
        freq = np.asarray(manifest["frequencies"], np.float64).reshape(-1, 2)
        shape = tuple(int(v) for v in manifest["texels"]["shape"])
        size_m = float(manifest["texels"]["size_m"])
        homography = np.asarray(manifest.get("homography", np.eye(3).tolist()), np.float64).reshape(3, 3)
        white = float(manifest.get("white_level", np.inf))
        black = float(manifest.get("black_level", 0.0))
        read_noise = float(manifest.get("read_noise", 0.0))
        shot_noise = float(manifest.get("shot_noise", 0.0))
    except (ValueError, TypeError, KeyError) as exc:
        raise RigDataError("bad_manifest", f"{MANIFEST}: {exc}") from None
    if len(shape) != 2 or min(shape) < 1 or not (np.isfinite(size_m) and size_m > 0):
        raise RigDataError("bad_manifest", f"{MANIFEST}: texels must have a shape [rows, cols] >= 1 and a "
                                           f"size_m > 0, got {manifest['texels']!r:.80}")
    if manifest["version"] >= 2 and not (np.isfinite(white) and np.isfinite(black) and white > black):
        raise RigDataError("bad_manifest", f"{MANIFEST}: white_level must be finite and above black_level, got "
                                           f"{white!r} and {black!r}")
    if max_texels is not None and shape[0] * shape[1] > max_texels:
        raise RigDataError("too_many_texels", f"the session's texel grid {shape[0]} x {shape[1]} is larger than "
                                              f"the {max_texels} texels accepted: record a smaller grid")
    if not np.all(np.isfinite(homography)) or np.linalg.cond(homography) > 1e12:
        raise RigDataError("calibration", f"the texel-to-photo homography in {MANIFEST} is not invertible; "
                                          "calibrate the sample plane again")
    names = _photo_names(folder, manifest, len(freq))
    z = np.zeros(shape + (len(freq), 3), np.complex64)
    saturated = np.zeros(shape + (len(freq),), bool)
    dc_sum = np.zeros(shape + (3,))
    for j, parts in enumerate(names):
        codes = [_load_photo(folder, name, max_pixels) for name in parts]
        if manifest["version"] == 1:                          # codes as photo values, integer images scaled to 1
            codes = [c / (np.iinfo(c.dtype).max if c.dtype.kind == "u" else 1) for c in codes]
        codes = np.stack([_rectify(c.astype(np.float32), homography, shape) for c in codes])
        saturated[:, :, j] = clipped_mask(codes, white, axis=(0, 3))
        parts = codes if manifest["version"] == 1 else (codes - black) / (white - black)
        z[:, :, j] = recombine(parts.astype(np.float32))
        dc_sum += parts.sum(0)
    meas_dc = dc_sum / len(freq) / 2                      # mean of I1 + I2: DC plus twice the ambient
    var = 2 * read_noise ** 2 + shot_noise * np.maximum(meas_dc, 0.0)
    sigma = np.sqrt(np.maximum(var, 1e-4 * max(float(meas_dc.mean()), 1e-12) ** 2))     # floor: 1% of the mean DC
    meas = Measurements(z, freq, sample_points(shape, size_m), sigma.astype(np.float32), ~saturated)
    check_frequencies(meas, required=required)
    return meas, rig


def _load_photo(folder, name, max_pixels):
    """The stored codes of one photo: (h, w, 3) RGB, uint8 / uint16 from an image file, any number from .npy."""
    path = folder / name
    try:
        if path.suffix == ".npy":
            with open(path, "rb") as fh:
                version = np.lib.format.read_magic(fh)
                read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
                    np.lib.format.read_array_header_2_0
                dims, _, dtype = read_header(fh)
                if math.prod(dims) * dtype.itemsize > path.stat().st_size - fh.tell():
                    raise ValueError(f"the file is shorter than its header's {dims} array")
                _check_pixels(name, dims[1::-1], max_pixels)
                img = np.load(path, allow_pickle=False)
        else:
            if max_pixels is not None:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", PIL.Image.DecompressionBombWarning)
                    with PIL.Image.open(path) as im:
                        _check_pixels(name, im.size, max_pixels)
            img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise ValueError("not an image")
            img = img[..., ::-1]
    except PIL.Image.DecompressionBombError:
        raise RigDataError("image_too_large", f"photo {name} has more than the {max_pixels / 1e6:g} megapixels "
                                              "accepted") from None
    except (OSError, ValueError, SyntaxError) as exc:
        if isinstance(exc, RigDataError):
            raise
        reason = "not a PNG or TIFF image" if isinstance(exc, PIL.UnidentifiedImageError) else exc
        raise RigDataError("bad_file", f"cannot read photo {name}: {reason}") from None
    if img.ndim != 3 or img.shape[2] != 3 or not (img.dtype.kind == "u" or np.all(np.isfinite(img))):
        raise RigDataError("bad_file", f"photo {name} must be a finite (h, w, 3) image, got shape {img.shape}")
    return img


def _check_pixels(name, size, max_pixels):
    if max_pixels is not None and len(size) == 2 and size[0] * size[1] > max_pixels:
        raise RigDataError("image_too_large", f"photo {name} has {size[0]} x {size[1]} pixels, more than the "
                                              f"{max_pixels / 1e6:g} megapixels accepted")


def _rectify(img, homography, shape):
    rows, cols = shape
    if np.allclose(homography, np.eye(3)) and img.shape[:2] == (rows, cols):
        return img
    return cv2.warpPerspective(img, homography, (cols, rows), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_REPLICATE)


def pack_session(folder, target):
    """Zip a session folder: its manifest and the photos it lists, relative to the folder.

    Parameters
    ----------
    folder : str or Path
        A session folder (checked: manifest, photo names, every listed photo present).
    target : str, Path or binary file
        Where the archive goes.

    Returns
    -------
    int
        Number of files archived.

    Raises
    ------
    RigDataError
        As :func:`read_manifest`, and ``missing_file`` for listed photos that are not there.
    """
    folder = pathlib.Path(folder)
    manifest = read_manifest(folder)
    try:
        n_freq = len(manifest["frequencies"])
    except TypeError:
        raise RigDataError("bad_manifest", f"{MANIFEST}: 'frequencies' must be a list of [f1, f2] pairs") from None
    names = [name for parts in _photo_names(folder, manifest, n_freq) for name in parts]
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        zf.write(folder / MANIFEST, MANIFEST)
        for name in names:
            zf.write(folder / name, name)
    return 1 + len(names)


def unpack_session(archive, folder, *, max_bytes, max_members=MAX_ARCHIVE_MEMBERS):
    """Safely extract a zipped session (from :func:`pack_session`, or a zip of a session folder).

    The manifest may sit at the top of the archive or inside one folder (a
    zipped session folder). Everything is checked from the archive's
    directory before anything is written (see the module notes); only the
    manifest and the files named like photos beside it are extracted.

    Parameters
    ----------
    archive : bytes, str, Path or binary file
        The zip archive.
    folder : str or Path
        Folder to create for the session; must not exist. Removed again if
        the archive is refused.
    max_bytes : int
        Largest total unpacked size of the extracted files (bytes).
    max_members : int
        Most entries the archive may have.

    Returns
    -------
    dict
        ``files`` (extracted) and ``unpacked_bytes``.

    Raises
    ------
    RigDataError
        ``not_a_zip``, ``unsafe_path`` (absolute, ``..``, backslash or link
        members), ``bad_archive`` (encrypted, unsupported compression,
        duplicate names, several manifests, damaged data), ``archive_too_large``,
        ``missing_manifest``.
    """
    folder = pathlib.Path(folder)
    if folder.exists():
        raise ValueError(f"folder {folder} already exists")
    try:
        zf = zipfile.ZipFile(io.BytesIO(archive) if isinstance(archive, (bytes, bytearray)) else archive)
    except (zipfile.BadZipFile, EOFError, ValueError) as exc:
        raise RigDataError("not_a_zip", f"the session must be a zip archive of a session folder ({exc})") from None
    with zf:
        members = _session_members(zf.infolist(), max_bytes, max_members)
        folder.mkdir(parents=True)
        try:
            for name, info in members.items():
                target = folder / name
                target.parent.mkdir(exist_ok=True)
                with zf.open(info) as src, open(target, "wb") as dst:
                    shutil.copyfileobj(src, dst, 1 << 20)
        except BaseException as exc:
            shutil.rmtree(folder, ignore_errors=True)
            if isinstance(exc, (zipfile.BadZipFile, EOFError, zlib.error)):
                raise RigDataError("bad_archive", f"the archive is damaged ({exc})") from None
            raise
    return {"files": len(members), "unpacked_bytes": sum(info.file_size for info in members.values())}


def _session_members(infos, max_bytes, max_members):
    """Check an archive's directory; the members to extract, by their name in the session folder."""
    if len(infos) > max_members:
        raise RigDataError("archive_too_large", f"the archive has {len(infos)} entries, more than the "
                                                f"{max_members} accepted")
    seen = set()
    for info in infos:
        name = info.filename
        parts = name.split("/")
        if ("\\" in name or "\0" in name or name.startswith("/") or re.match(r"[A-Za-z]:", name)
                or ".." in parts or stat.S_ISLNK(info.external_attr >> 16)):
            raise RigDataError("unsafe_path", f"the archive holds {name[:80]!r}: absolute paths, '..', "
                                              "backslashes and links are not accepted; zip the session folder "
                                              "itself")
        if info.flag_bits & 0x1 or info.compress_type not in _ZIP_METHODS:
            raise RigDataError("bad_archive", f"{name[:80]!r} is encrypted or compressed with an unsupported "
                                              "method; make a plain zip (deflate)")
        if name in seen:
            raise RigDataError("bad_archive", f"the archive lists {name[:80]!r} twice")
        seen.add(name)
    roots = [name[:-len(MANIFEST)] for name in seen if name == MANIFEST or name.endswith("/" + MANIFEST)]
    if not roots:
        raise RigDataError("missing_manifest", f"the archive has no {MANIFEST}: zip a whole session folder "
                                               f"(its {MANIFEST} and photos/)")
    if len(roots) > 1:
        raise RigDataError("bad_archive", f"the archive holds {len(roots)} sessions; upload one at a time")
    root = roots[0]
    members = {info.filename[len(root):]: info for info in infos if info.filename.startswith(root)
               and not info.is_dir() and (info.filename[len(root):] == MANIFEST
                                          or _PHOTO_NAME.fullmatch(info.filename[len(root):]))}
    total = sum(info.file_size for info in members.values())
    if total > max_bytes:
        raise RigDataError("archive_too_large", f"the session unpacks to {total / 2**20:.1f} MB, more than the "
                                                f"{max_bytes / 2**20:g} MB accepted")
    return members
