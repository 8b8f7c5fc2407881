"""What the multi-flash method accepts: 2 to 12 flash photos, an optional guide and geometry, and its options.

Read by the registry (:mod:`server.methods`), the command line
(:mod:`server.multiflash.command`) and the API's method list.
"""

from server.methods import Option, PhotoNeeds, integer, number

INPUTS = "photos"
PHOTOS = PhotoNeeds(flash_min=2, flash_max=12, guide="optional")
KIND = "pixel"
DESCRIPTION = ("multi-flash capture (2 to 12 hand-held flash photos from different places, no marker; optional "
               "no-flash guide and capture.json geometry)")

OPTIONS = (
    Option("size", integer(64, 8192), 2048, "most texels on the maps' long side (the photos' own resolution "
           "where they are smaller)"),
    Option("specular", {"enum": ["rgb", "grey"]}, "rgb", "specular colour per texel ('rgb': metals keep their "
           "colour) or grey (dielectrics only)"),
    Option("anisotropic", {"enum": ["auto", "on", "off"]}, "auto", "fit anisotropy (brushed metals, woven "
           "fabrics): 'auto' where the photos' highlights call for it"),
    Option("iterations", integer(1, 100), 8, "Levenberg-Marquardt iterations of the full-resolution fit"),
    Option("fit_texels", integer(4096, 40_000_000), 1_100_000, "most texels the photometric fit solves at (larger "
           "maps are upsampled from it)"),
    Option("flash_position", {"enum": ["fit", "lens"]}, "fit", "where the flash was: 'fit' (its offset from the "
           "lens, shared by all photos, fitted) or 'lens' (at the camera); ignored with known geometry"),
    Option("priors", number(0, 100), 1.0, "scale of the per-material-cluster prior weights (0 = none)"),
    Option("clip_level", number(above=0, high=1), 0.98, "linear values at or above this count as clipped: lower "
           "bounds, not data"),
)
"""Options of :func:`server.multiflash.method.fit`."""

STAGES = {
    "register": "Placing the photos on one another",
    "fit": "Fitting the material pixel by pixel",
    "output": "Finishing the maps",
}
"""Stages of :func:`server.multiflash.method.fit`, in order."""
