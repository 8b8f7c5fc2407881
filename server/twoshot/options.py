"""What the two-shot method accepts: one flash photo and a no-flash guide, and its options (JSON Schema).

Read by the registry (:mod:`server.methods`), the command line
(:mod:`server.twoshot.command`) and the API's method list.
"""

from server.methods import BOOLEAN, SEED, Option, PhotoNeeds, integer, number, pair

INPUTS = "photos"
PHOTOS = PhotoNeeds(flash_min=1, flash_max=1, guide="required")
KIND = "pixel"
DESCRIPTION = "two-shot capture (flash + no-flash guide, stationary material; Publication II)"

OPTIONS = (
    Option("tile_px", integer(16, 4096, nullable=True), None, "tile side at the working resolution (px); default: "
           "measured from the guide, at least 192 and two repeats of the texture", flag="--tile"),
    Option("working_side", integer(64, 8192), 1024, "long side the photos are processed at (px); maps come out at "
           "the photo size"),
    Option("master", pair(integer(0), nullable=True), None, "grid (row, col) of the master tile (default: the "
           "tile whose colours and structure best cover the photo's)", syntax="json"),
    Option("model", {"enum": ["ggx", "model_a", "blinn_phong"]}, "ggx", "BRDF model of the fit: anisotropic GGX, "
           "the paper's Model A lobe or Blinn-Phong (both converted to GGX on export)"),
    Option("anisotropic", BOOLEAN, True, "fit anisotropy"),
    Option("model_a_exponent", number(above=0, high=16), 2.0, "kurtosis exponent of the model_a lobe"),
    Option("refine", BOOLEAN, True, "run the Heeger-Bergen refinement step"),
    Option("priors", number(0, 100), 1.0, "scale of the smoothness, curl and pointwise prior weights (0 = none)"),
    Option("initial_iterations", integer(0, 200), 10, "Levenberg-Marquardt iterations of the initial fit"),
    Option("final_iterations", integer(0, 200), 6, "Levenberg-Marquardt iterations of the final fit"),
    Option("initial_binning", integer(1, 8), 2, "binning factor of the initial fit's stack"),
    Option("match_iterations", integer(0, 32), 4, "PatchMatch iterations of both transports"),
    Option("refine_iterations", integer(0, 32), 4, "Heeger-Bergen refinement rounds"),
    Option("screen", number(above=0, high=100), 0.05, "screened Poisson weight of the reverse transport"),
    Option("clip_level", number(above=0, high=1), 0.98, "flash values at or above this (linear) count as clipped"),
    Option("rng", SEED, 0, "random seed of the matching and of the BRIEF pattern", flag="--seed"),
    Option("flash_position", {"enum": ["fit", "lens"]}, "fit", "where the flash was: 'fit' (its offset from the "
           "lens fitted to the highlight and fall-off) or 'lens' (at the camera)"),
    Option("photometric", BOOLEAN, True, "refine the maps per pixel against both photos at the photo's resolution"),
    Option("photometric_iterations", integer(1, 100), 4, "Levenberg-Marquardt iterations of the photometric "
           "refinement's first round (later rounds take half)"),
    Option("fit_pixels", integer(4096, 40_000_000), 1_050_000, "most pixels the photometric refinement fits at (the "
           "photo's own resolution up to this; larger maps are upsampled from it)"),
)
"""Options of :func:`server.twoshot.method.fit`."""

STAGES = {
    "align": "Aligning the two photos",
    "transport": "Matching the two photos",
    "initial_fit": "Fitting the material",
    "refine": "Refining the texture",
    "final_fit": "Fitting the material in detail",
    "reverse": "Spreading the material over the photo",
    "photometric": "Refining the maps pixel by pixel",
    "output": "Finishing the maps",
}
"""Stages of :func:`server.twoshot.method.fit`, in order."""
