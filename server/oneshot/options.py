"""What the one-shot method accepts: one flash photo, and its options (JSON Schema) and presets.

Read by the registry (:mod:`server.methods`), the command line
(:mod:`server.oneshot.command`) and the API's method list.
"""

from server.methods import SEED, Option, PhotoNeeds, integer, number, pair

INPUTS = "photos"
PHOTOS = PhotoNeeds(flash_min=1, flash_max=1, guide="unused")
KIND = "tile"
DESCRIPTION = "one-shot capture (one flash photo, neural texture descriptor, tileable tile; Publication III)"

OPTIONS = (
    Option("preset", {"enum": ["default", "quick"]}, "default", "named option set: 'quick' uses 9 tiles and "
           "a 40 s optimisation budget (under a minute on 2 cores); explicit options win"),
    Option("n_tiles", integer(1, 64), 15, "number of photo tiles around the highlight", flag="--tiles"),
    Option("tile", integer(16, 1024, nullable=True), None, "tile side at the working resolution (px), a multiple "
           "of 16 at every level; default: from the texture's scale in the photo (two repeats, 64 to 128 px)"),
    Option("working_side", integer(16, 4096, nullable=True), None, "long side the photo is reduced to (px); "
           "default: 256, smaller for a pattern too large for a 128 px tile, adjusted so that a tile holds whole repeats "
           "of a periodic pattern"),
    Option("spacing", number(above=0, high=4), 0.75, "least distance between tile centres, in tiles"),
    Option("levels", integer(1, 4), 2, "coarse-to-fine scales, each halving the tile"),
    Option("iterations", {"anyOf": [integer(0, 5000), {"type": "array", "items": integer(0, 5000), "minItems": 1,
                                                    "maxItems": 4}]},
           (300, 300), "most L-BFGS iterations per level, coarse to fine, or one number for all (the fit "
           "stops earlier on a loss plateau or at max_seconds)", syntax="integers"),
    Option("model", {"enum": ["ggx", "blinn_phong"]}, "ggx", "BRDF model of the fit: isotropic GGX or the "
           "paper's Blinn-Phong (converted to GGX on export)"),
    Option("specular", {"enum": ["auto", "grey", "rgb"]}, "auto", "specular albedo: grey (dielectrics), RGB "
           "(coloured metals), or auto: RGB where the photo's highlight is coloured"),
    Option("anisotropic", {"enum": ["auto", "on", "off"]}, "auto", "anisotropic lobe with a tangent per texel "
           "(brushed metals, woven fabrics): 'auto' where the flash highlight is elongated, 'on', or 'off' "
           "(isotropic); GGX only"),
    Option("highlight", {"anyOf": [{"enum": ["fit", "centre"]}, pair(number())]}, "fit",
           "the flash highlight: 'fit' (found by a homogeneous fit), 'centre', or a (row, col) pixel",
           syntax="pixel"),
    Option("preconditioner", {"enum": ["fourier", "none", "pyramid"]}, "fourier",
           "variables of the optimiser (the others than fourier are ablations)"),
    Option("descriptor", {"enum": ["gram", "spectrum"]}, "gram",
           "texture descriptor: VGG Gram matrices, or the power spectrum (an ablation)"),
    Option("prior_weight", number(0, 100), 0.05, "weight of the stationarity prior (0 = none)", flag="--prior"),
    Option("colour_weight", number(0, 100), 0.2, "weight of the colour-distribution and low-frequency terms "
           "(0 = texture statistics only)"),
    Option("prior_terms", {"type": ["object", "null"], "additionalProperties": number(0, 100),
                           "propertyNames": {"enum": ["mean", "variance", "skewness", "kurtosis", "correlation"]}}, None,
           "weights of the stationarity prior's terms", syntax="json"),
    Option("prior_cutoff", number(above=0, high=64), 2.0, "cut-off of the stationarity prior (cycles per tile)"),
    Option("low_cut", number(above=0, high=64), 2.0, "low cut of the texture loss (cycles per tile)"),
    Option("spectrum_power", number(0, 4), 1.0, "photo spectrum weighting power (0 = none)"),
    Option("step_scales", {"type": ["object", "null"], "additionalProperties": number(above=0, high=10),
                           "propertyNames": {"enum": ["diffuse", "specular", "roughness", "height", "anisotropy"]}}, None,
           "per-group optimiser step scales", syntax="json"),
    Option("init_noise", number(above=0, high=10), 0.5, "amplitude of the starting noise"),
    Option("patience", integer(1, 1000), 15, "iterations over which the loss must fall by rel_tol to go on"),
    Option("rel_tol", number(above=0, high=100), 1e-3, "early stop: least relative loss decrease per iteration"),
    Option("max_seconds", number(above=0, high=86400, nullable=True), 240.0, "time limit of the optimisation "
           "(s; null = none), shared between the levels by their cost"),
    Option("expand", pair(integer(1, 16384), nullable=True), (2048, 2048), "(rows, cols) of the tiled maps in "
           "expanded/ (null: the working photo's size)", syntax="size"),
    Option("rng", SEED, 0, "random seed of the starting noise", flag="--seed"),
)
"""Options of :func:`server.oneshot.method.fit`."""

STAGES = {
    "setup": "Finding the highlight and the texture's scale",
    "fit": "Fitting the material",
    "result": "Finishing the tile",
}
"""Stages of :func:`server.oneshot.method.fit`, in order."""

PRESETS = {
    "default": {},
    "quick": {"n_tiles": 9, "max_seconds": 40.0},
}
"""Named option sets over the defaults (``preset``); explicit options win."""

STEP_SCALES = {"diffuse": 0.3, "specular": 0.3, "roughness": 0.5, "height": 0.1, "anisotropy": 0.5}
"""Default per-group step scales sigma_g (log albedo, roughness variable, slope, anisotropy vector), see
``_precondition``."""
