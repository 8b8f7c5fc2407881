"""Non-stationary test samples for the rig: printed label, tape on paper, embossed foil, a mix,
a bumpy dielectric with a coloured metal stripe, and glossy dots on a bumpy dielectric.

Each is ``sample(shape, *, rng=None) -> SVBRDF`` (isotropic GGX maps) in
:data:`SAMPLES`, built from :mod:`server.synth`'s noise and height-field
tools. Features scale with the map, and so do the heights of the embossing,
print and tape wrinkles (``min(shape) / 256`` texels per unit), so their
slopes are the same at every resolution; only the paper's fibre bumps keep a
fixed height in texels.
Unlike the stationary families of :mod:`server.synth`, these have regions of
very different reflectance side by side with sharp borders, which is what the
rig's per-texel solver is for (the thesis, 5.4: paper, tape, print, foil).

Examples
--------
>>> m = SAMPLES["mix"]((32, 32), rng=1)
>>> m.shape, float(m.roughness.min()) < 0.15 < float(m.roughness.max())
((32, 32), True)
"""

from __future__ import annotations

import cv2
import numpy as np

from server.material import SVBRDF
from server.synth._noise import as_generator, fbm_noise, gaussian_noise, height_to_normal

PAPER = {"diffuse": (0.80, 0.78, 0.72), "specular": 0.03, "roughness": 0.70}
INK = {"diffuse": (0.06, 0.10, 0.35), "specular": 0.05, "roughness": 0.35}
TAPE = {"transmission": 0.92, "specular": 0.05, "roughness": 0.10}
FOIL = {"diffuse": (0.02, 0.02, 0.015), "specular": (0.90, 0.68, 0.30), "roughness": 0.22}
SLATE = {"diffuse": (0.22, 0.27, 0.34), "specular": 0.04, "roughness": 0.60}
COPPER = {"diffuse": (0.02, 0.015, 0.01), "specular": (0.95, 0.64, 0.54), "roughness": 0.25}
CERAMIC = {"diffuse": (0.62, 0.60, 0.52), "specular": 0.04, "roughness": 0.50}
STEEL = {"diffuse": (0.02, 0.02, 0.02), "specular": (0.56, 0.57, 0.58), "roughness": 0.15}
LACQUER = {"diffuse": (0.50, 0.04, 0.03), "specular": 0.05, "roughness": 0.08}


def _text_mask(shape, rng, *, lines=3):
    """Anti-aliased glyph mask (rows, cols) in [0, 1]: a few lines of letters and a bar."""
    rows, cols = shape
    mask = np.zeros(shape, np.uint8)
    scale = max(rows, cols) / 256.0
    letters = "ABCDEFGHKMNPRSTWXYZ0123456789"
    for k in range(lines):
        text = "".join(rng.choice(list(letters), size=6))
        y = int(rows * (0.3 + 0.25 * k))
        cv2.putText(mask, text, (int(0.06 * cols), y), cv2.FONT_HERSHEY_SIMPLEX, 1.1 * scale, 255,
                    max(1, int(round(3 * scale))), cv2.LINE_AA)
    cv2.rectangle(mask, (int(0.06 * cols), int(0.82 * rows)), (int(0.7 * cols), int(0.9 * rows)), 255, -1)
    return mask.astype(np.float64) / 255.0


def _relief_scale(shape):
    """Heights scale with the sample's size in texels, so its slopes do not depend on the resolution."""
    return min(shape) / 256.0


def _paper(shape, rng):
    height = 0.25 * fbm_noise(shape, 6.0, rng, octaves=3)
    fibres = 1.0 + 0.03 * gaussian_noise(shape, 2.0, rng)
    diffuse = np.asarray(PAPER["diffuse"]) * fibres[..., None]
    return height, diffuse, np.full(shape + (3,), PAPER["specular"]), np.full(shape, PAPER["roughness"])


def _assemble(height, diffuse, specular, roughness):
    return SVBRDF(diffuse=np.clip(diffuse, 0, 1), specular=np.clip(specular, 0, 1),
                  roughness=np.clip(roughness, 0.05, 1), normal=height_to_normal(height), model="ggx")


def _check(shape):
    rows, cols = (int(v) for v in shape)
    if rows < 8 or cols < 8:
        raise ValueError(f"shape must be at least (8, 8), got {shape!r}")
    return rows, cols


def printed_label(shape, *, rng=None):
    """Paper with glossier ink letters and a printed bar; the ink sits slightly proud of the paper."""
    shape = _check(shape)
    rng = as_generator(rng)
    height, diffuse, specular, rough = _paper(shape, rng)
    ink = _text_mask(shape, rng)
    w = ink[..., None]
    diffuse = diffuse * (1 - w) + np.asarray(INK["diffuse"]) * w
    specular = specular * (1 - w) + INK["specular"] * w
    rough = rough * (1 - ink) + INK["roughness"] * ink
    height = height + 0.6 * _relief_scale(shape) * cv2.GaussianBlur(ink, (0, 0), 1.0)
    return _assemble(height, diffuse, specular, rough)


def tape_on_paper(shape, *, rng=None):
    """Paper with a diagonal strip of glossy clear tape, gently wrinkled."""
    shape = _check(shape)
    rng = as_generator(rng)
    rows, cols = shape
    height, diffuse, specular, rough = _paper(shape, rng)
    r, c = np.mgrid[0:rows, 0:cols]
    across = (r - rows / 2) * np.cos(0.5) - (c - cols / 2) * np.sin(0.5)
    tape = (np.abs(across) < 0.22 * min(rows, cols)).astype(np.float64)
    wrinkles = 1.5 * _relief_scale(shape) * fbm_noise(shape, max(rows, cols) / 4.0, rng, octaves=2)
    height = height * (1 - tape) + (wrinkles + 0.05 * height) * tape
    w = tape[..., None]
    diffuse = diffuse * (1 - w + TAPE["transmission"] * w)
    specular = specular * (1 - w) + TAPE["specular"] * w
    rough = rough * (1 - tape) + TAPE["roughness"] * tape
    return _assemble(height, diffuse, specular, rough)


def embossed_foil(shape, *, rng=None):
    """Gold foil embossed with rings and a raised square, bordered by paper on one side."""
    shape = _check(shape)
    rng = as_generator(rng)
    rows, cols = shape
    height, diffuse, specular, rough = _paper(shape, rng)
    r, c = np.mgrid[0:rows, 0:cols]
    foil = (c > 0.15 * cols).astype(np.float64)
    rad = np.hypot(r - 0.45 * rows, c - 0.6 * cols) / min(rows, cols)
    emboss = ((np.abs(rad - 0.18) < 0.035) | (np.abs(rad - 0.32) < 0.03)).astype(np.float64)
    emboss = np.maximum(emboss, ((np.abs(r - 0.8 * rows) < 0.08 * rows) & (np.abs(c - 0.45 * cols) < 0.2 * cols)))
    relief = 2.5 * _relief_scale(shape) * cv2.GaussianBlur(emboss.astype(np.float64), (0, 0), min(rows, cols) / 80)
    relief += 0.15 * fbm_noise(shape, 10.0, rng, octaves=2)
    height = height * (1 - foil) + relief * foil
    w = foil[..., None]
    diffuse = diffuse * (1 - w) + np.asarray(FOIL["diffuse"]) * w
    specular = specular * (1 - w) + np.asarray(FOIL["specular"]) * w
    rough = rough * (1 - foil) + (FOIL["roughness"] + 0.03 * gaussian_noise(shape, 8.0, rng)) * foil
    return _assemble(height, diffuse, specular, rough)


def mix(shape, *, rng=None):
    """The three side by side: label top left, tape on paper top right, embossed foil below."""
    rows, cols = _check(shape)
    rng = as_generator(rng)
    top, left = rows // 2, cols // 2
    parts = [(printed_label, slice(0, top), slice(0, left)), (tape_on_paper, slice(0, top), slice(left, cols)),
             (embossed_foil, slice(top, rows), slice(0, cols))]
    maps = {k: np.zeros((rows, cols) + s, np.float64)
            for k, s in (("diffuse", (3,)), ("specular", (3,)), ("roughness", ()), ("normal", (3,)))}
    for func, rs, cs in parts:
        piece = func((rs.stop - rs.start, cs.stop - cs.start), rng=rng)
        for k in maps:
            maps[k][rs, cs] = getattr(piece, k)
    return SVBRDF(**maps, model="ggx", metadata={"family": "fourier_mix"})


def _bumps(shape, rng):
    """A dielectric's bump relief: fBm heights with rms slopes of about 0.12-0.14 at any resolution."""
    return _relief_scale(shape) * fbm_noise(shape, min(shape) / 6.0, rng, octaves=3)


def _paint(maps, mask, material):
    """Blend ``material`` (diffuse, specular, roughness) into ``maps`` with the weights ``mask`` (rows, cols)."""
    w = mask[..., None]
    diffuse, specular, rough = maps
    diffuse = diffuse * (1 - w) + np.asarray(material["diffuse"]) * w
    specular = specular * (1 - w) + np.asarray(material["specular"]) * w
    rough = rough * (1 - mask) + material["roughness"] * mask
    return diffuse, specular, rough


def _base(shape, material, rng):
    """Maps of a uniform bumpy dielectric: height, diffuse, specular, roughness."""
    return (_bumps(shape, rng), np.broadcast_to(material["diffuse"], shape + (3,)).astype(np.float64),
            np.full(shape + (3,), material["specular"]), np.full(shape, material["roughness"]))


def metal_stripe(shape, *, rng=None):
    """A bumpy blue-grey dielectric (F0 0.04, roughness 0.6) crossed by a smooth-edged vertical copper stripe.

    The stripe is a quarter of the width, a little to the right of the centre,
    with gentler bumps than the dielectric (half their slope).
    """
    shape = _check(shape)
    rng = as_generator(rng)
    rows, cols = shape
    height, diffuse, specular, rough = _base(shape, SLATE, rng)
    c = np.arange(cols)[None, :] + 0.5
    stripe = np.clip(0.125 * cols - np.abs(c - 0.6 * cols) + 0.5, 0, 1) * np.ones((rows, 1))
    diffuse, specular, rough = _paint((diffuse, specular, rough), stripe, COPPER)
    height = height * (1 - 0.5 * stripe)
    return _assemble(height, diffuse, specular, rough)


def glossy_dots(shape, *, rng=None):
    """Small raised glossy dots, steel and red lacquer alternating, on a bumpy off-white ceramic (F0 0.04).

    A 4 x 4 lattice of dots about 1/10 of the side across (6 texels at 64 x 64),
    each a low dome (edge slopes about 0.3) that hides the bumps beneath it.
    """
    shape = _check(shape)
    rng = as_generator(rng)
    rows, cols = shape
    height, diffuse, specular, rough = _base(shape, CERAMIC, rng)
    r, c = np.mgrid[0:rows, 0:cols] + 0.5
    radius = 0.05 * min(rows, cols)
    for i in range(4):
        for j in range(4):
            d = np.hypot(r - (i + 0.5) * rows / 4, c - (j + 0.5) * cols / 4)
            dot = np.clip(radius - d + 0.5, 0, 1)
            dome = 0.15 * radius * np.clip(1 - (d / (radius + 0.5)) ** 2, 0, None)
            height = height * (1 - dot) + dome
            diffuse, specular, rough = _paint((diffuse, specular, rough), dot, STEEL if (i + j) % 2 else LACQUER)
    return _assemble(height, diffuse, specular, rough)


SAMPLES = {"printed_label": printed_label, "tape_on_paper": tape_on_paper, "embossed_foil": embossed_foil,
           "mix": mix, "metal_stripe": metal_stripe, "glossy_dots": glossy_dots}
"""Non-stationary rig test samples by name."""
