"""What the benchmark feeds the methods: synthetic and real captures as :class:`Inputs`.

*Synthetic*: every case of :func:`server.synth.standard_benchmark_set` (fixed
materials and seeds) at a given size, captured by :func:`server.synth.synth_capture`
with its default phone degradations, once per capture seed (seed 0 is the
case's own; :mod:`tools.bench.cache`), and cached. Methods get the photo files decoded by
:func:`server.capture.load_photo`, exactly as an upload.

*Real*: :data:`DEFAULT_REAL` (``tests/data/real/`` in the repository):
``flash_single/*.png`` (flash only, already linear, about 45 degrees field of
view) and ``flash_pair_towel`` (``point.jpg`` flash, ``ambient.jpg`` no-flash,
sRGB). They have no ground truth.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np

from server.capture import Photo, focal_px, load_photo
from server.material import Camera, PointLight, flash_light
from server.synth import standard_benchmark_set

from tools.bench.cache import cached_capture

DEFAULT_REAL = Path(__file__).resolve().parents[2] / "tests" / "data" / "real"
"""The real inputs: ``tests/data/real`` of the repository this package sits in."""
FLASH_SINGLE_FOV_DEG = 45.0
"""Field of view of the flash_single photos (their README: about 45 degrees)."""
CLIPPED = 0.99
"""Photo values at or above this are treated as clipped."""
PHOTOS = ("flash", "noflash")
"""The photos an input may have."""


@dataclasses.dataclass(frozen=True)
class Inputs:
    """What a method gets.

    Attributes
    ----------
    name : str
        Input name, e.g. ``"plastic_red"`` or ``"real/flash_pair_towel"``.
    camera : Camera
        The capture camera (for synthetic inputs, the true one).
    flash_light : PointLight
        The flash at its nominal intensity (1; the photo's exposure is unknown).
    flash, noflash : Photo or None
        The decoded photos; None where the input has no such photo.
    """

    name: str
    camera: Camera
    flash_light: PointLight
    flash: Photo | None
    noflash: Photo | None = None

    @property
    def available(self):
        """The photos this input has, as a frozenset of names."""
        return frozenset(name for name in PHOTOS if getattr(self, name) is not None)


def synthetic_inputs(out, size, names=None, *, capture_seed=0):
    """The synthetic cases at ``size`` captured with one capture seed: a list of ``(Inputs, SynthCapture)``.

    Parameters
    ----------
    out : path
        Benchmark output folder; the captures are cached under ``out/captures``.
    size : (int, int)
        (rows, cols) of the captures.
    names : sequence of str, optional
        Case names of :func:`server.synth.standard_benchmark_set`; all by default.
    capture_seed : int
        The capture seed (:func:`tools.bench.cache.capture_rng`); 0 is the case's own.

    Raises
    ------
    ValueError
        If ``names`` holds an unknown case.
    """
    cases = standard_benchmark_set(size)
    if names is not None:
        known = {case.name for case in cases}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ValueError(f"unknown materials {unknown}; known: {sorted(known)}")
        cases = [case for case in cases if case.name in names]
    result = []
    for case in cases:
        capture = cached_capture(out, case, size, capture_seed)
        colorspace = "srgb" if capture.degradations.srgb else "linear"
        ext = capture.degradations.extension
        photos = {name: load_photo(capture.files[name + ext], colorspace=colorspace, name=name + ext)
                  for name in PHOTOS}
        result.append((Inputs(case.name, capture.camera, capture.flash_light, **photos), capture))
    return result


def real_inputs(root, *, limit=None, max_side=None):
    """Inputs from ``root``: the flash_single photos and the towel pair.

    ``limit`` keeps the first photos of each folder; ``max_side`` downscales
    photos whose long side is larger (area averaging), the camera with them.
    """
    root = Path(root)
    found = []
    single = sorted((root / "flash_single").glob("*.png"))[:limit]
    for path in single:
        photo = _downscaled(load_photo(path, colorspace="linear"), max_side)
        camera = Camera.from_fov(photo.width, photo.height, FLASH_SINGLE_FOV_DEG)
        found.append(Inputs(f"real/flash_single/{path.stem}", camera, flash_light(camera), photo))
    pair = root / "flash_pair_towel"
    if (pair / "point.jpg").is_file() and (pair / "ambient.jpg").is_file():
        flash = _downscaled(load_photo(pair / "point.jpg"), max_side)
        noflash = _downscaled(load_photo(pair / "ambient.jpg"), max_side)
        camera = Camera(flash.width, flash.height, focal_px(flash).px)
        found.append(Inputs("real/flash_pair_towel", camera, flash_light(camera), flash, noflash))
    return found


def _downscaled(photo, max_side):
    if max_side is None or max(photo.width, photo.height) <= max_side:
        return photo
    factor = max_side / max(photo.width, photo.height)
    size = (max(1, round(photo.width * factor)), max(1, round(photo.height * factor)))
    small = cv2.resize(np.asarray(photo.linear), size, interpolation=cv2.INTER_AREA)
    return Photo.from_array(small, colorspace="linear", exif=photo.exif, source_name=photo.source_name)
