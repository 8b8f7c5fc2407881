"""The capture folder format: :func:`write_capture` and :func:`read_capture`.

A folder holds one :class:`~server.synth.capture.SynthCapture`: the photo
files exactly as :func:`server.synth.synth_capture` encoded them (8-bit ones
carry EXIF Make, Model and FocalLengthIn35mmFilm, see
:func:`server.synth.degradations.encode_photo`), 16-bit linear PNGs of the
clean renders, the exact ground-truth maps as ``.npy`` and a ``capture.json``
manifest that states its own conventions (the layout is in
:func:`write_capture`). Reading it back gives the maps, geometry, lights,
homography and photo files exactly, the clean renders to 16-bit precision.

Examples
--------
>>> import tempfile
>>> import numpy as np
>>> from server.material import Camera
>>> from server.synth import MATERIALS, synth_capture
>>> cap = synth_capture(MATERIALS["paint"]((24, 32), rng=0), camera=Camera.from_focal_35mm(32, 24), rng=0,
...                     n_heldout=1)
>>> with tempfile.TemporaryDirectory() as tmp:
...     back = read_capture(write_capture(cap, tmp))
>>> back.files == cap.files, bool(np.array_equal(back.material.diffuse, cap.material.diffuse))
(True, True)
"""

from __future__ import annotations

import dataclasses
import json
import os

import cv2
import numpy as np

from server.material.geometry import Camera, PointLight
from server.material.svbrdf import MAP_NAMES, SVBRDF
from server.synth.capture import DomeLight, HeldOut, SynthCapture
from server.synth.degradations import Degradations, decode_photo

FORMAT_VERSION = 1
"""Version of the capture folder layout written by :func:`write_capture`."""


def _write_linear_png(path, image):
    """16-bit PNG of a linear image scaled by its maximum; returns that maximum."""
    top = float(max(np.max(image), 1e-12))
    q = np.round(np.clip(image / top, 0.0, 1.0) * 65535.0).astype(np.uint16)
    if not cv2.imwrite(path, cv2.cvtColor(q, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return top


def _read_linear_png(path, top):
    arr = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise OSError(f"could not read {path}")
    return (cv2.cvtColor(arr, cv2.COLOR_BGR2RGB).astype(np.float64) / 65535.0 * top).astype(np.float32)


def _light_json(light):
    return {"position": list(light.position), "intensity": list(light.intensity)}


def write_capture(capture, folder):
    """Write a capture folder.

    Layout: ``flash.jpg`` and ``noflash.jpg`` (``.png`` without JPEG), the
    photos; ``flash_clean.png``, ``noflash_clean.png`` and ``heldout_XX.png``,
    16-bit linear PNGs of the clean renders, each scaled by its maximum (the
    ``png_max`` in the manifest: radiance = value / 65535 * png_max);
    ``gt/<map>.npy``, the exact float32 ground-truth maps; ``capture.json``,
    the manifest (geometry, lights, exposure, homography, degradations,
    material provenance, conventions).

    Parameters
    ----------
    capture : SynthCapture
    folder : str or os.PathLike
        Created if missing; existing files of the same names are overwritten.

    Returns
    -------
    str
        The folder.
    """
    if not isinstance(capture, SynthCapture):
        raise ValueError(f"capture must be a SynthCapture, got {type(capture).__name__}")
    folder = os.fspath(folder)
    os.makedirs(os.path.join(folder, "gt"), exist_ok=True)
    for name, data in capture.files.items():
        with open(os.path.join(folder, name), "wb") as fh:
            fh.write(data)
    for name, arr in capture.material.maps().items():
        np.save(os.path.join(folder, "gt", name + ".npy"), arr)
    cam = capture.camera
    ext = capture.degradations.extension
    flash_max = _write_linear_png(os.path.join(folder, "flash_clean.png"), capture.flash_clean)
    noflash_max = _write_linear_png(os.path.join(folder, "noflash_clean.png"), capture.noflash_clean)
    heldout = []
    for k, shot in enumerate(capture.heldout):
        file = f"heldout_{k:02d}.png"
        top = _write_linear_png(os.path.join(folder, file), shot.image)
        heldout.append({"file": file, "eye": list(shot.eye), "light": _light_json(shot.light), "png_max": top})
    manifest = {
        "format": "server.synth capture",
        "version": FORMAT_VERSION,
        "conventions": {
            "world": "sample plane z = 0; x along image columns (right), y up the image (toward row 0), "
                     "z toward the camera; lengths in camera heights (camera distance 1)",
            "pixels": "pixel (row, col) of the reference camera sees ((col - cx) / f, (cy - row) / f, 0), "
                      "(cx, cy) = ((W - 1) / 2, (H - 1) / 2), f = focal_px",
            "renders": "texture space: pixel [row, col] is the radiance leaving map texel [row, col] toward "
                       "the eye; L = f_r * max(0, n.wi) * I / r^2, linear, before exposure",
            "photos": "flash/noflash files: auto-exposed, degraded, clipped, quantised; linear value = "
                      "inverse sRGB of the file value when encoding is 'srgb'",
            "homography": "3x3, maps flash-photo pixel (col, row, 1) to no-flash-photo pixel coordinates",
            "linear_png": "16-bit PNG value v means radiance v / 65535 * png_max",
            "maps": "gt/*.npy float32, SVBRDF conventions of server.material.svbrdf (GGX, alpha = roughness^2, "
                    "OpenGL tangent-space unit normals)",
        },
        "image": {"width": cam.width, "height": cam.height},
        "camera": {"focal_px": cam.focal_px, "focal_35mm": cam.focal_px * 36.0 / max(cam.width, cam.height),
                   "distance": cam.distance, "position": [float(v) for v in cam.position]},
        "flash": {"file": "flash" + ext, "light": _light_json(capture.flash_light),
                  "offset": [float(a - b) for a, b in zip(capture.flash_light.position, cam.position)],
                  "exposure_scale": capture.flash_exposure, "clean_file": "flash_clean.png", "png_max": flash_max},
        "noflash": {"file": "noflash" + ext, "dome": dataclasses.asdict(capture.dome),
                    "dome_lights": [_light_json(light) for light in capture.dome.lights()],
                    "exposure_scale": capture.noflash_exposure, "homography": capture.homography.tolist(),
                    "clean_file": "noflash_clean.png", "png_max": noflash_max},
        "heldout": heldout,
        "degradations": dict(dataclasses.asdict(capture.degradations),
                             encoding="srgb" if capture.degradations.srgb else "linear"),
        "material": {"family": capture.material.metadata.get("family"),
                     "params": capture.material.metadata.get("params"),
                     "seed": capture.material.metadata.get("seed"), "model": capture.material.model,
                     "metadata": capture.material.metadata,
                     "maps": {name: f"gt/{name}.npy" for name in capture.material.maps()}},
    }
    with open(os.path.join(folder, "capture.json"), "w") as fh:
        json.dump(manifest, fh, indent=2)
    return folder


def read_capture(folder):
    """Load a folder written by :func:`write_capture` back into a :class:`SynthCapture`.

    Ground-truth maps, geometry, lights, homography and photo files come back
    exactly; the clean renders to 16-bit precision.
    """
    folder = os.fspath(folder)
    path = os.path.join(folder, "capture.json")
    if not os.path.isfile(path):
        raise ValueError(f"folder has no capture.json: {folder!r}")
    with open(path) as fh:
        manifest = json.load(fh)
    if manifest.get("version") != FORMAT_VERSION:
        raise ValueError(f"unsupported capture version {manifest.get('version')!r} in {folder!r}")
    mat = manifest["material"]
    maps = {name: np.load(os.path.join(folder, file)) for name, file in mat["maps"].items()}
    material = SVBRDF(**{name: maps.get(name) for name in MAP_NAMES}, model=mat["model"],
                      metadata=mat["metadata"])
    cam = manifest["camera"]
    camera = Camera(manifest["image"]["width"], manifest["image"]["height"], cam["focal_px"], cam["distance"])
    settings = {k: v for k, v in manifest["degradations"].items() if k != "encoding"}
    degrade = Degradations(**settings)
    files = {}
    for key in ("flash", "noflash"):
        with open(os.path.join(folder, manifest[key]["file"]), "rb") as fh:
            files[manifest[key]["file"]] = fh.read()
    light = lambda d: PointLight(tuple(d["position"]), tuple(d["intensity"]))
    heldout = [HeldOut(tuple(s["eye"]), light(s["light"]),
                       _read_linear_png(os.path.join(folder, s["file"]), s["png_max"]))
               for s in manifest["heldout"]]
    fl, nf = manifest["flash"], manifest["noflash"]
    return SynthCapture(
        material=material, camera=camera, flash_light=light(fl["light"]), dome=DomeLight(**nf["dome"]),
        degradations=degrade, flash=decode_photo(files[fl["file"]], srgb=degrade.srgb, bits=degrade.bits),
        noflash=decode_photo(files[nf["file"]], srgb=degrade.srgb, bits=degrade.bits),
        flash_clean=_read_linear_png(os.path.join(folder, fl["clean_file"]), fl["png_max"]),
        noflash_clean=_read_linear_png(os.path.join(folder, nf["clean_file"]), nf["png_max"]),
        flash_exposure=fl["exposure_scale"], noflash_exposure=nf["exposure_scale"],
        homography=np.asarray(nf["homography"], np.float64), heldout=heldout, files=files)
