"""``svbrdf oneshot FLASH -o OUT``: the one-shot method's verb, generated from its options.

A thin front over :func:`server.reconstruct.reconstruct` (decoding, checks,
camera from EXIF, export), with a progress bar on stderr; the photo
arguments and the flags come from :mod:`server.oneshot.options`
(:func:`server.command_line.photo_method_command`), plus ``--quick``.
"""

from server.command_line import photo_method_command

from .options import PRESETS

__all__ = ["register"]


def _quick_flag(parser):
    quick = PRESETS["quick"]
    parser.add_argument("--quick", action="store_const", dest="option_preset", const="quick",
                        help=f"the quick preset, same as --preset quick: {quick['n_tiles']} tiles and a "
                             f"{quick['max_seconds']:.0f} s optimisation budget (under a minute on 2 cores)")


def _summary(result, written, output):
    info = result.info
    rows, cols = result.svbrdf.shape
    return (f"{cols} x {rows} tile from {len(info['tiles'])} photo tiles, {info['iterations']} iterations, "
            f"written to {output} ({len(written)} files) in {info['timings']['total_s']:.1f} s; "
            f"final loss {info['loss_curve'][-1]:.4f}")


def _stage_text(stage, details):
    if "iteration" in details:
        return f"level {details['level'] + 1} iteration {details['iteration']} loss {details['loss']:.4f}"
    return stage


register = photo_method_command(
    "oneshot", help="reconstruct a tileable SVBRDF from one flash photo",
    description="One-shot capture (Aittala et al. 2016): one flash photo of a flat, stationary material (the same "
                "kind of texture everywhere), taken head-on, in; a seamlessly tileable SVBRDF tile (diffuse, "
                "specular, roughness, normals) as PNG, EXR and glTF, maps tiled to a larger size, and the photo "
                "with the re-rendered tiles overlaid, out.",
    summary=_summary, stage_text=_stage_text, extra_arguments=_quick_flag)
