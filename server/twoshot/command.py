"""``svbrdf twoshot FLASH NOFLASH -o OUT``: the two-shot method's verb, generated from its options.

A thin front over :func:`server.reconstruct.reconstruct` (decoding, checks,
camera from EXIF, export), with a progress bar on stderr; the photo
arguments and the flags come from :mod:`server.twoshot.options`
(:func:`server.command_line.photo_method_command`).
"""

from server.command_line import photo_method_command

__all__ = ["register"]


def _summary(result, written, output):
    rows, cols = result.svbrdf.shape
    return (f"{cols} x {rows} maps written to {output} ({len(written)} files) in "
            f"{result.info['timings']['total_s']:.1f} s; median confidence {result.info['confidence']['median']:.2f}")


register = photo_method_command(
    "twoshot", help="reconstruct SVBRDF maps from a flash + no-flash photo pair",
    description="Two-shot capture (Aittala et al. 2015): a flash photo and a no-flash photo of the same spot of a "
                "flat, stationary material (the same kind of texture everywhere), taken from the same place, in; "
                "full-size maps (diffuse, specular, roughness, anisotropy, normals) as PNG, EXR and glTF, a "
                "confidence map and the fitted master tile out.",
    summary=_summary, stage_text=lambda stage, details: stage.replace("_", " "))
