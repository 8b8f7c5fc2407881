"""``svbrdf multiflash PHOTO... -o OUT`` (or a FOLDER of photos): the multi-flash method's verb.

A thin front over :func:`server.reconstruct.reconstruct` (decoding, checks,
camera from EXIF, export), with a progress bar on stderr; the photo
arguments and the flags come from :mod:`server.multiflash.options`
(:func:`server.command_line.photo_method_command`).
"""

from server.command_line import photo_method_command

__all__ = ["register"]


def _summary(result, written, output):
    rows, cols = result.svbrdf.shape
    info = result.info
    return (f"{cols} x {rows} maps from {len(info['registration']['photos'])} photos written to {output} "
            f"({len(written)} files) in {info['timings']['total_s']:.1f} s; median confidence "
            f"{info['confidence']['median']:.2f}; texels seen by 2+ photos "
            f"{100 * info['coverage']['seen_by_at_least']['2']:.0f} %")


register = photo_method_command(
    "multiflash", help="reconstruct SVBRDF maps from a few hand-held flash photos",
    description="Multi-flash capture: 2 to 12 flash photos of a flat sample taken from different places (the "
                "phone's flash or torch next to the lens; no marker), in any order, the first from above the "
                "sample; optionally a no-flash guide (--guide) and known geometry (--geometry capture.json, or a "
                "folder's own capture.json). Out: per-pixel maps (diffuse, specular, roughness, normals) of the "
                "part of the sample the photos share, as PNG, EXR and glTF, a confidence map and a coverage "
                "picture.",
    summary=_summary, stage_text=lambda stage, details: stage.replace("_", " "))
