"""The general ``svbrdf`` verbs: ``synth``, ``render``, ``export``, ``info`` and ``demo``.

Synthetic captures, rendering and exporting maps, describing a photo or a
folder, and the README's end-to-end demo; registered through the
``svbrdf.commands`` entry points like every verb that is not a method's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from server.command_line import CommandError, check_output_file, check_output_folder, parse_size

__all__ = ["register"]


def register(sub):
    """Add ``synth``, ``render``, ``export``, ``info`` and ``demo`` to the ``svbrdf`` parser."""
    p = sub.add_parser("synth", help="render a synthetic phone capture of a procedural material",
                       description="Render a synthetic flash + no-flash capture (with ground-truth maps and "
                                   "held-out relighting shots) of a procedural material into a folder.")
    p.add_argument("family", help="material family: " + ", ".join(_material_families()))
    p.add_argument("-o", "--output", required=True, type=Path, help="folder to write")
    p.add_argument("--size", type=parse_size, default=(1024, 768), help="image size WIDTHxHEIGHT (default 1024x768)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--focal35", type=float, default=28.0, help="35 mm-equivalent focal length (default 28)")
    p.add_argument("--heldout", type=int, default=4, help="number of held-out relighting shots (default 4)")
    p.add_argument("--clean", action="store_true", help="no phone degradations (noise, JPEG, misalignment...)")
    p.set_defaults(run=_cmd_synth)

    p = sub.add_parser("render", help="render maps under a point light",
                       description="Render a result folder (or a synthetic capture's ground truth) under a "
                                   "point light. Positions are in units of the camera height above the sample, "
                                   "x right, y up the image, z toward the camera.")
    p.add_argument("maps", type=Path, help="result folder or synthetic capture folder")
    p.add_argument("-o", "--output", required=True, type=Path,
                   help="image file to write (sRGB; PNG, JPEG or TIFF by its extension)")
    p.add_argument("--light", type=_parse_vec3, help="light position x,y,z (default: the flash, 0,0,1)")
    p.add_argument("--eye", type=_parse_vec3, help="viewer position x,y,z (default: the camera, 0,0,1)")
    p.add_argument("--intensity", type=float, default=1.0, help="light intensity (default 1)")
    p.add_argument("--exposure", type=float, default=1.0, help="multiply the radiance before display (default 1)")
    p.add_argument("--focal35", type=float, default=28.0, help="35 mm-equivalent focal length (default 28)")
    p.set_defaults(run=_cmd_render)

    p = sub.add_parser("export", help="write maps as PNG, EXR, glTF, previews and a zip",
                       description="Export maps (a result folder or a synthetic capture's ground truth) to the "
                                   "result layout: PNG and EXR maps, material.gltf, svbrdf.json, previews, zip.")
    p.add_argument("maps", type=Path, help="result folder or synthetic capture folder")
    p.add_argument("-o", "--output", required=True, type=Path, help="folder to write")
    p.add_argument("--normals", choices=("opengl", "directx"), default="opengl",
                   help="normal map convention: opengl (glTF, Blender, Unity) or directx (Unreal)")
    p.set_defaults(run=_cmd_export)

    p = sub.add_parser("info", help="describe a photo, a capture folder or a result folder",
                       description="Print what is known about a photo (size, EXIF, input checks), a synthetic "
                                   "capture folder or a result folder, as JSON.")
    p.add_argument("path", help="photo file or folder")
    p.add_argument("--linear", action="store_true", help="the photo is already linear (no sRGB curve)")
    p.set_defaults(run=_cmd_info)

    p = sub.add_parser("demo", help="run the product end to end on a synthetic capture",
                       description="Render a synthetic capture of a procedural material and export its maps "
                                   "end to end: the embedded-defaults run of the README.")
    p.add_argument("-o", "--output", type=Path, default=Path("out/demo"), help="folder to write (default out/demo)")
    p.add_argument("--family", default="leather", help="material family (default leather)")
    p.add_argument("--size", type=parse_size, default=(1024, 768), help="image size WIDTHxHEIGHT (default 1024x768)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(run=_cmd_demo)


def _parse_vec3(text):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers like 0.3,0,1 (got {text!r})")
    return tuple(values)


def _cmd_synth(args):
    from server.material import Camera
    from server.synth import MATERIALS, synth_capture, write_capture

    _check_family(args.family)
    if args.heldout < 0:
        raise CommandError(f"--heldout must be at least 0 (got {args.heldout})")
    _check_focal(args.focal35)
    check_output_folder(args.output, name="-o/--output")
    width, height = args.size
    material = MATERIALS[args.family]((height, width), rng=args.seed)
    camera = Camera.from_focal_35mm(width, height, args.focal35)
    capture = synth_capture(material, camera=camera, rng=args.seed, degrade=not args.clean,
                            n_heldout=args.heldout)
    write_capture(capture, args.output)
    print(f"wrote synthetic {args.family} capture ({width}x{height}, seed {args.seed}) to {args.output}")


def _check_family(family):
    from server.synth import MATERIALS

    if family not in MATERIALS:
        raise CommandError(f"unknown material family {family!r}; choose one of: {', '.join(MATERIALS)}")


def _check_focal(focal35):
    if not focal35 > 0:
        raise CommandError(f"--focal35 must be positive (got {focal35})")


def _is_capture(folder):
    return (folder / "gt").is_dir() and (folder / "capture.json").is_file()


def _check_maps(folder):
    """The maps folder as a Path; :class:`CommandError` unless it is a folder (checked before loading)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CommandError(f"{folder} is not a folder of maps (a result folder or a synthetic capture)")
    return folder


def _load_maps(folder):
    from server.export import read_maps

    folder = _check_maps(folder)
    if _is_capture(folder):
        from server.synth import read_capture

        return read_capture(folder).material
    return read_maps(folder)


def _cmd_render(args):
    from server.capture import linear_to_srgb
    from server.material import Camera, PointLight, render

    _check_maps(args.maps)
    check_output_file(args.output, RENDER_SUFFIXES, name="-o/--output")
    _check_focal(args.focal35)
    if not args.intensity >= 0:
        raise CommandError(f"--intensity must be at least 0 (got {args.intensity})")
    if not args.exposure > 0:
        raise CommandError(f"--exposure must be positive (got {args.exposure})")
    material = _load_maps(args.maps)
    height, width = material.shape
    camera = Camera.from_focal_35mm(width, height, args.focal35)
    light_pos = args.light if args.light is not None else tuple(camera.position)
    eye = args.eye if args.eye is not None else tuple(camera.position)
    image = render(material, camera.surface_points(), np.asarray(eye), PointLight(light_pos, args.intensity))
    _write_image(args.output, linear_to_srgb(np.clip(image * args.exposure, 0.0, 1.0)))
    print(f"rendered {width}x{height} under a light at {light_pos} seen from {eye} to {args.output}")


RENDER_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")
"""Image files ``svbrdf render`` writes (8-bit sRGB, the format from the extension)."""


def _write_image(path, srgb):
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.round(np.clip(srgb, 0, 1) * 255).astype(np.uint8)).save(path)


def _cmd_export(args):
    from server.export import export_result

    _check_maps(args.maps)
    check_output_folder(args.output, name="-o/--output")
    material = _load_maps(args.maps)
    written = export_result(material, args.output, normal_convention=args.normals, formats=("png16", "exr", "gltf"),
                            max_side=None, manifest_extra={"exported_from": str(args.maps)})
    print(f"exported {len(written)} files to {args.output}")


def _cmd_info(args):
    path = Path(args.path)
    if not path.exists():
        raise CommandError(f"{path} does not exist")
    if path.is_dir():
        info = _folder_info(path)
    else:
        info = _photo_info(path, args.linear)
    print(json.dumps(info, indent=2, default=str))


def _folder_info(path):
    if (path / "capture.json").is_file():
        return {"kind": "synthetic capture", **json.loads((path / "capture.json").read_text())}
    material = _load_maps(path)
    info = {"kind": "result", "size": list(material.shape[::-1]), "model": material.model,
            "anisotropic": material.is_anisotropic}
    for name, values in material.maps().items():
        info[name] = {"min": float(values.min()), "mean": float(values.mean()), "max": float(values.max())}
    return info


def _photo_info(path, linear):
    from server.capture import check_flash_photo, load_photo

    photo = load_photo(path, colorspace="linear" if linear else "srgb")
    issues = check_flash_photo(photo)
    return {"kind": "photo", "size": list(photo.size), "exif": photo.exif,
            "checks": [issue.as_dict() for issue in issues]}


def _cmd_demo(args):
    from tqdm import tqdm

    from server.export import export_result
    from server.material import Camera
    from server.synth import MATERIALS, synth_capture, write_capture

    _check_family(args.family)
    out = check_output_folder(args.output, name="-o/--output")
    width, height = args.size
    stages = tqdm(total=3, desc="demo", unit="stage", file=sys.stderr)
    started = time.perf_counter()
    material = MATERIALS[args.family]((height, width), rng=args.seed)
    camera = Camera.from_focal_35mm(width, height, 28.0)
    stages.set_postfix_str("rendering the capture")
    capture = synth_capture(material, camera=camera, rng=args.seed, n_heldout=4)
    stages.update()
    stages.set_postfix_str("writing the capture")
    write_capture(capture, out / "capture")
    stages.update()
    stages.set_postfix_str("exporting the maps")
    export_result(material, out / "result", photo=capture.flash, camera=camera,
                  manifest_extra={"source": "synthetic ground truth", "family": args.family,
                                  "seed": args.seed})
    stages.update()
    stages.close()
    print(f"demo: synthetic {args.family} capture in {out / 'capture'}, its maps exported "
          f"(PNG, EXR, glTF, previews, zip) to {out / 'result'} in {time.perf_counter() - started:.1f} s")


def _material_families():
    from server.synth import MATERIALS

    return list(MATERIALS)
