"""A hand-held capture as a folder: the photos, optionally ``capture.json``, and the truth (:func:`write_handheld`).

The folder is what a user would upload (the photo files exactly as
:func:`server.synth.synth_handheld` encoded them, 8-bit ones with EXIF
FocalLengthIn35mmFilm) plus the ground truth for whoever scores a result:
``truth.json`` (every camera, flash, exposure and homography, the held-out
shots, the degradations, the material's provenance and the conventions of
:mod:`server.synth.handheld`) and the exact float32 truth maps as
``gt/<map>.npy``.

Examples
--------
>>> import json, os, pathlib, tempfile
>>> from server.synth import MATERIALS, synth_handheld
>>> cap = synth_handheld(MATERIALS["paint"]((64, 64), rng=0), n_photos=2, rng=0, photo_size=(96, 72),
...                      guide=False, n_heldout=1)
>>> with tempfile.TemporaryDirectory() as tmp:
...     folder = write_handheld(cap, tmp)
...     sorted(os.listdir(folder)), json.loads(pathlib.Path(folder, "truth.json").read_text())["rectified"]
(['00.jpg', '01.jpg', 'capture.json', 'gt', 'truth.json'], False)
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from server.synth.handheld import HandheldCapture, geometry_document

FORMAT_VERSION = 1
"""Version of the layout of ``truth.json``."""

_CONVENTIONS = {
    "world": "sample plane z = 0; x along truth map columns (right), y up its rows (toward row 0), z toward the "
             "cameras; origin at the map centre; metres. Texel (row, col) is at ((col - (S - 1) / 2) t, "
             "((S - 1) / 2 - row) t, 0), t = texel_size_m; the sample is the (periodic) truth repeated over the plane",
    "cameras": "pinhole, OpenCV axes: x_cam = R (X - C), pixel (x, y) = K x_cam / z, pixel centres at integers",
    "flash": "point light at C + R.T @ flash_offset_m (camera axes), intensity light_intensity",
    "homography": "3x3, maps truth texel (col, row, 1) to photo pixel (x, y, 1); identity in a rectified folder",
    "exposure": "factor the linear radiance was multiplied by before vignetting, noise and clipping",
    "photos": "auto-exposed, degraded, clipped, quantised; linear value = inverse sRGB of the file value when "
              "encoding is 'srgb'",
    "heldout": "texture-space renders: texel [row, col] is the radiance leaving that texel toward the eye, "
               "L = f_r * max(0, n.wi) * I / r^2",
    "maps": "gt/*.npy float32, SVBRDF conventions of server.material.svbrdf (GGX, alpha = roughness^2, OpenGL "
            "tangent-space unit normals)",
}


def _list(array):
    return np.asarray(array, np.float64).tolist()


def write_handheld(capture, folder, *, rectified=False, geometry=True):
    """Write a hand-held capture as a folder (module notes).

    Parameters
    ----------
    capture : HandheldCapture
    folder : str or os.PathLike
        Created if missing; files of the same names are overwritten.
    rectified : bool
        Write the rectified variant of the photos (``capture.json`` then says ``"rectified": true``).
    geometry : bool
        Write ``capture.json`` (:func:`~server.synth.handheld.geometry_document`).

    Returns
    -------
    str
        The folder.
    """
    if not isinstance(capture, HandheldCapture):
        raise ValueError(f"capture must be a HandheldCapture, got {type(capture).__name__}")
    photos = capture.photo_set(rectified)
    folder = os.fspath(folder)
    os.makedirs(os.path.join(folder, "gt"), exist_ok=True)
    for name, data in photos.files.items():
        with open(os.path.join(folder, name), "wb") as fh:
            fh.write(data)
    if geometry:
        with open(os.path.join(folder, "capture.json"), "w") as fh:
            json.dump(geometry_document(capture, rectified), fh, indent=2)
    for name, arr in capture.material.maps().items():
        np.save(os.path.join(folder, "gt", name + ".npy"), arr)
    identity = np.eye(3)
    truth = {
        "format": "server.synth hand-held capture", "version": FORMAT_VERSION, "conventions": _CONVENTIONS,
        "rectified": bool(rectified), "sample_size_m": capture.sample_size_m, "texel_size_m": capture.texel_size,
        "map_shape": list(capture.material.shape), "focal_35mm": capture.focal_35mm,
        "flash_offset_m": list(capture.flash_offset_m), "blurred": capture.blurred,
        "photos": [{"file": shot.file, "size": list(photos.photos[i].shape[1::-1]), "K": _list(shot.K),
                    "R": _list(shot.R), "C": _list(shot.C), "aim": _list(shot.aim),
                    "light_m": list(shot.light.position), "light_intensity": list(shot.light.intensity),
                    "exposure": shot.exposure, "blur_sigma_px": shot.blur_sigma_px,
                    "viewing_angle_deg": shot.viewing_angle_deg, "distance_m": shot.distance_m,
                    "homography": _list(identity if rectified else shot.homography)}
                   for i, shot in enumerate(capture.shots)],
        "guide": None if capture.guide is None else {
            "file": capture.guide.file, "eye_m": _list(capture.guide.eye), "exposure": capture.guide.exposure,
            "homography": _list(identity if rectified else capture.guide.homography),
            "dome": dataclasses.asdict(capture.guide.dome)},
        "heldout": [{"eye_m": list(shot.eye), "light_m": list(shot.light.position),
                     "light_intensity": list(shot.light.intensity)} for shot in capture.heldout],
        "degradations": dict(dataclasses.asdict(capture.degradations),
                             encoding="srgb" if capture.degradations.srgb else "linear"),
        "material": {"family": capture.material.metadata.get("family"),
                     "params": capture.material.metadata.get("params"),
                     "seed": capture.material.metadata.get("seed"), "model": capture.material.model,
                     "maps": {name: f"gt/{name}.npy" for name in capture.material.maps()}},
    }
    with open(os.path.join(folder, "truth.json"), "w") as fh:
        json.dump(truth, fh, indent=2)
    return folder
