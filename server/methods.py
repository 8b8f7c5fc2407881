"""The method contract: what a reconstruction method takes, accepts and returns.

A leaf module (it imports nothing of :mod:`server`): the pipeline
(:mod:`server.reconstruct`), the command line, the jobs and the web layer all
read it, and the methods import :class:`FitResult` and their option schemas
from it.

A method is a module with a ``fit`` function. Photo methods (``inputs =
"photos"``)::

    fit(flash, noflash, *, camera, progress, **options) -> FitResult

with ``flash`` and ``noflash`` :class:`server.capture.Photo` (``noflash`` None
for flash-only methods). Session methods (``inputs = "session"``, the monitor
rig)::

    fit(session, *, progress, **options) -> FitResult

with ``session`` what :func:`Method.load_session` of the method's module
returns. ``progress(stage, fraction, **details)`` reports the fraction of
the method's own work done, in [0, 1]; the stage names it uses are listed,
with their words for people, in :attr:`Method.stages` (the job's and the
pipeline's in :data:`STAGE_LABELS`).

Besides its own options, every method takes the export's
(:data:`EXPORT_OPTIONS`: ``full_resolution``, ``exr``), which
:func:`server.reconstruct.reconstruct` splits off
(:meth:`Method.split_options`) and hands to the export.

Options are declared once, here, as JSON Schema (:class:`Option`). The schema
is an allowlist: a name that is not declared, or a value outside its type,
range or choices, raises :class:`OptionError` naming the option and what it
accepts. Settings that only the operator may choose (threads, model or data
paths) are never options; they are keyword parameters of the method's own
``fit``.

>>> METHODS["twoshot"].check_options({"tile_px": 256})
{'tile_px': 256}
>>> try:
...     METHODS["twoshot"].check_options({"tile_px": 8})
... except OptionError as error:
...     print(error)
option 'tile_px': 8 is less than the minimum of 16 (allowed: an integer from 16 to 4096 or null)
"""

from __future__ import annotations

import dataclasses
import importlib
import numbers

import jsonschema

__all__ = ["FitResult", "Option", "OptionError", "Method", "METHODS", "INPUTS", "KINDS", "EXPORT_OPTIONS",
           "STAGE_LABELS"]

INPUTS = ("photos", "session")
"""What a method reconstructs from: a flash (and no-flash) photo, or a rig session folder."""

KINDS = ("pixel", "tile")
"""What a method's maps are: aligned with the input ("pixel") or a stationary, tileable tile ("tile")."""


@dataclasses.dataclass
class FitResult:
    """What a method's ``fit`` returns.

    Parameters
    ----------
    svbrdf : server.material.SVBRDF
        The result maps.
    extra_images : dict
        Auxiliary per-pixel images by name, e.g. ``{"confidence": (H, W)}``
        in [0, 1].
    extra_results : dict
        Auxiliary SVBRDFs by name, e.g. ``{"master_tile": tile}``.
    info : dict
        JSON-serialisable method report (settings, per-stage timings,
        iterations, loss curve, ``status`` and ``message`` where the method
        has them, ``warnings``); goes into the manifest as ``method``.
    """

    svbrdf: object
    extra_images: dict = dataclasses.field(default_factory=dict)
    extra_results: dict = dataclasses.field(default_factory=dict)
    info: dict = dataclasses.field(default_factory=dict)


class OptionError(ValueError):
    """An option a method does not accept, or a value it does not allow.

    Attributes
    ----------
    option : str
        The option's name.
    """

    def __init__(self, option, message):
        super().__init__(message)
        self.option = option


def _is_array(checker, value):
    return isinstance(value, (list, tuple))


def _is_integer(checker, value):
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(checker, value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


_Validator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    type_checker=jsonschema.Draft202012Validator.TYPE_CHECKER.redefine_many(
        {"array": _is_array, "integer": _is_integer, "number": _is_number}))
"""JSON Schema validation that also takes Python callers' tuples and numpy scalars."""


@dataclasses.dataclass(frozen=True)
class Option:
    """One option of a method.

    Parameters
    ----------
    name : str
        Keyword of the method's ``fit`` and key in an API request's ``options``.
    schema : dict
        JSON Schema (draft 2020-12) of the value, without ``default``.
    default : object
        The value when the option is not given (JSON-compatible).
    help : str
        One line for users, also the schema's ``description``.
    flag : str, optional
        Command-line spelling; default ``--`` and the name with dashes.
    syntax : {None, "size", "pixel", "integers", "json"}
        Command-line syntax of values argparse cannot type by itself:
        ``"size"`` reads ``WIDTHxHEIGHT`` into (rows, cols), ``"pixel"``
        reads ``ROW,COL`` (or a name), ``"integers"`` one or more integers
        (one is a number, more a list), ``"json"`` a JSON value.
    """

    name: str
    schema: dict
    default: object
    help: str
    flag: str | None = None
    syntax: str | None = None

    def json_schema(self):
        """The option's JSON Schema with ``default`` and ``description``."""
        default = list(self.default) if isinstance(self.default, tuple) else self.default
        return dict(self.schema, default=default, description=self.help)

    def check(self, value):
        """``value`` if the schema allows it, else :class:`OptionError` saying what is allowed."""
        error = jsonschema.exceptions.best_match(_Validator(self.schema).iter_errors(value))
        if error is not None:
            where = "".join(f"[{p}]" for p in error.absolute_path)
            raise OptionError(self.name, f"option {self.name!r}{where}: {error.message} (allowed: {self.allowed()})")
        return value

    def allowed(self):
        """The allowed values in a few words, e.g. ``"an integer from 16 to 4096"``."""
        return _describe(self.schema)


def _describe(schema):
    if "anyOf" in schema:
        return " or ".join(_describe(s) for s in schema["anyOf"])
    if "enum" in schema:
        return "one of " + ", ".join(repr(v) for v in schema["enum"])
    if "const" in schema:
        return repr(schema["const"])
    kind = schema.get("type")
    if isinstance(kind, list):
        return " or ".join(_describe(dict(schema, type=k)) for k in kind)
    if kind == "null":
        return "null"
    if kind == "boolean":
        return "true or false"
    if kind in ("integer", "number"):
        words = "an integer" if kind == "integer" else "a number"
        low = schema.get("minimum", schema.get("exclusiveMinimum"))
        high = schema.get("maximum", schema.get("exclusiveMaximum"))
        above = "above" if "exclusiveMinimum" in schema else "from"
        if low is not None and high is not None:
            return f"{words} {above} {low} to {high}"
        if low is not None:
            return f"{words} {'above' if 'exclusiveMinimum' in schema else 'of at least'} {low}"
        return f"{words} up to {high}" if high is not None else words
    if kind == "array":
        count = schema.get("minItems"), schema.get("maxItems")
        size = f"{count[0]} " if count[0] == count[1] and count[0] is not None else ""
        return f"a list of {size}items, each {_describe(schema.get('items', {}))}"
    if kind == "object":
        keys = schema.get("properties")
        return f"an object with keys from {', '.join(keys)}" if keys else "an object"
    if kind == "string":
        return "a string"
    return "any JSON value"


@dataclasses.dataclass(frozen=True)
class Method:
    """A registered reconstruction method.

    Parameters
    ----------
    name : str
        Its key in :data:`METHODS`, the API's ``method`` and the manifest's.
    module : str
        Importable module with ``fit`` (imported on first use; session
        methods also have ``load_session``).
    inputs : {"photos", "session"}
        What it reconstructs from (:data:`INPUTS`).
    needs_noflash : bool
        Whether a photo method needs the no-flash guide photo.
    kind : {"pixel", "tile"}
        :data:`KINDS`.
    description : str
        One line for users.
    options : tuple of Option
        The keyword options of the method's ``fit``. A user may also set
        the :data:`EXPORT_OPTIONS` (:attr:`user_options`).
    stages : dict
        The stage names the method's ``fit`` reports through ``progress``,
        in order, -> the stage in plain words for a person
        (:meth:`stage_label`).
    """

    name: str
    module: str
    inputs: str
    needs_noflash: bool
    kind: str
    description: str
    options: tuple = ()
    stages: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.inputs not in INPUTS:
            raise ValueError(f"inputs must be one of {INPUTS}, got {self.inputs!r}")
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")

    @property
    def option_names(self):
        """The names of the ``fit`` options, in declaration order."""
        return tuple(o.name for o in self.options)

    @property
    def user_options(self):
        """Everything a user may set: the ``fit`` options, then :data:`EXPORT_OPTIONS` (the API's
        ``options``, the command line's flags)."""
        return self.options + EXPORT_OPTIONS

    def option(self, name):
        """The :class:`Option` called ``name`` (a ``fit`` or an export option)."""
        for option in self.user_options:
            if option.name == name:
                return option
        raise OptionError(name, f"unknown option {name!r} for method {self.name!r}; it accepts: "
                                f"{', '.join(o.name for o in self.user_options)}")

    def defaults(self):
        """``fit`` option name -> default value."""
        return {o.name: o.default for o in self.options}

    def split_options(self, options):
        """Checked options (:meth:`check_options`) as ``(fit options, export options)``.

        The export options come back complete (defaults filled in), the
        ``fit`` options as given.
        """
        options = self.check_options(options)
        export = {o.name: options.pop(o.name, o.default) for o in EXPORT_OPTIONS}
        return options, export

    def stage_label(self, stage):
        """The stage in plain words: the method's own (:attr:`stages`), a job's or the pipeline's
        (:data:`STAGE_LABELS`), else the name made readable ("final_fit" -> "Final fit").

        >>> METHODS["twoshot"].stage_label("transport")
        'Matching the two photos'
        >>> METHODS["oneshot"].stage_label("checks")
        'Checking the photos'
        """
        stage = str(stage)
        return self.stages.get(stage) or STAGE_LABELS.get(stage) or stage.replace("_", " ").capitalize()

    def check_options(self, options):
        """Validate options against the schema.

        Parameters
        ----------
        options : dict or None
            Option name -> value.

        Returns
        -------
        dict
            The given options (a copy; defaults not filled in).

        Raises
        ------
        OptionError
            Not a mapping of names, an unknown name or a value the schema
            does not allow; the message names the option and what it accepts.
        """
        if options is None:
            return {}
        if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
            raise OptionError("options", "options must be an object of option names and values")
        return {name: self.option(name).check(value) for name, value in options.items()}

    def resolve(self, options):
        """The defaults updated with the checked ``options`` (:meth:`check_options`)."""
        return dict(self.defaults(), **self.check_options(options))

    def json_schema(self):
        """The user's options (:attr:`user_options`) as one JSON Schema object (no other properties allowed)."""
        return {"type": "object", "additionalProperties": False,
                "properties": {o.name: o.json_schema() for o in self.user_options}}

    def load(self):
        """The method's module (imported now; ImportError where it cannot load here)."""
        return importlib.import_module(self.module)


def _int(low=None, high=None, *, nullable=False):
    schema = {"type": ["integer", "null"] if nullable else "integer"}
    if low is not None:
        schema["minimum"] = low
    if high is not None:
        schema["maximum"] = high
    return schema


def _number(low=None, high=None, *, above=None, nullable=False):
    schema = {"type": ["number", "null"] if nullable else "number"}
    if low is not None:
        schema["minimum"] = low
    if above is not None:
        schema["exclusiveMinimum"] = above
    if high is not None:
        schema["maximum"] = high
    return schema


def _pair(item, *, nullable=False):
    pair = {"type": "array", "items": item, "minItems": 2, "maxItems": 2}
    return {"anyOf": [pair, {"type": "null"}]} if nullable else pair


_BOOL = {"type": "boolean"}
_SEED = _int(0, 2**32 - 1)
_STAGES = {"type": "array", "minItems": 1, "maxItems": 8,
           "items": {"type": "array", "minItems": 2, "maxItems": 2,
                     "prefixItems": [_int(1, 64, nullable=True), _int(0, 400)]}}

TWOSHOT_OPTIONS = (
    Option("tile_px", _int(16, 4096, nullable=True), None, "tile side at the working resolution (px); default: "
           "measured from the guide, at least 192 and two repeats of the texture", flag="--tile"),
    Option("working_side", _int(64, 8192), 1024, "long side the photos are processed at (px); maps come out at "
           "the photo size"),
    Option("master", _pair(_int(0), nullable=True), None, "grid (row, col) of the master tile (default: the "
           "tile whose colours and structure best cover the photo's)", syntax="json"),
    Option("model", {"enum": ["ggx", "model_a", "blinn_phong"]}, "ggx", "BRDF model of the fit: anisotropic GGX, "
           "the paper's Model A lobe or Blinn-Phong (both converted to GGX on export)"),
    Option("anisotropic", _BOOL, True, "fit anisotropy"),
    Option("model_a_exponent", _number(above=0, high=16), 2.0, "kurtosis exponent of the model_a lobe"),
    Option("refine", _BOOL, True, "run the Heeger-Bergen refinement step"),
    Option("priors", _number(0, 100), 1.0, "scale of the smoothness, curl and pointwise prior weights (0 = none)"),
    Option("initial_iterations", _int(0, 200), 10, "Levenberg-Marquardt iterations of the initial fit"),
    Option("final_iterations", _int(0, 200), 6, "Levenberg-Marquardt iterations of the final fit"),
    Option("initial_binning", _int(1, 8), 2, "binning factor of the initial fit's stack"),
    Option("match_iterations", _int(0, 32), 4, "PatchMatch iterations of both transports"),
    Option("refine_iterations", _int(0, 32), 4, "Heeger-Bergen refinement rounds"),
    Option("screen", _number(above=0, high=100), 0.05, "screened Poisson weight of the reverse transport"),
    Option("clip_level", _number(above=0, high=1), 0.98, "flash values at or above this (linear) count as clipped"),
    Option("rng", _SEED, 0, "random seed of the matching and of the BRIEF pattern", flag="--seed"),
    Option("flash_position", {"enum": ["fit", "lens"]}, "fit", "where the flash was: 'fit' (its offset from the "
           "lens fitted to the highlight and fall-off) or 'lens' (at the camera)"),
    Option("photometric", _BOOL, True, "refine the maps per pixel against both photos at the photo's resolution"),
    Option("photometric_iterations", _int(1, 100), 4, "Levenberg-Marquardt iterations of the photometric "
           "refinement's first round (later rounds take half)"),
    Option("fit_pixels", _int(4096, 40_000_000), 1_050_000, "most pixels the photometric refinement fits at (the "
           "photo's own resolution up to this; larger maps are upsampled from it)"),
)
"""Options of :func:`server.twoshot.fit`."""

ONESHOT_OPTIONS = (
    Option("preset", {"enum": ["default", "quick"]}, "default", "named option set: 'quick' uses 9 tiles and "
           "a 40 s optimisation budget (under a minute on 2 cores); explicit options win"),
    Option("n_tiles", _int(1, 64), 15, "number of photo tiles around the highlight", flag="--tiles"),
    Option("tile", _int(16, 1024, nullable=True), None, "tile side at the working resolution (px), a multiple "
           "of 16 at every level; default: from the texture's scale in the photo (two repeats, 64 to 128 px)"),
    Option("working_side", _int(16, 4096, nullable=True), None, "long side the photo is reduced to (px); "
           "default: 256, smaller for a pattern too large for a 128 px tile, adjusted so that a tile holds whole repeats "
           "of a periodic pattern"),
    Option("spacing", _number(above=0, high=4), 0.75, "least distance between tile centres, in tiles"),
    Option("levels", _int(1, 4), 2, "coarse-to-fine scales, each halving the tile"),
    Option("iterations", {"anyOf": [_int(0, 5000), {"type": "array", "items": _int(0, 5000), "minItems": 1,
                                                    "maxItems": 4}]},
           (300, 300), "most L-BFGS iterations per level, coarse to fine, or one number for all (the fit "
           "stops earlier on a loss plateau or at max_seconds)", syntax="integers"),
    Option("model", {"enum": ["ggx", "blinn_phong"]}, "ggx", "BRDF model of the fit: isotropic GGX or the "
           "paper's Blinn-Phong (converted to GGX on export)"),
    Option("specular", {"enum": ["auto", "grey", "rgb"]}, "auto", "specular albedo: grey (dielectrics), RGB "
           "(coloured metals), or auto: RGB where the photo's highlight is coloured"),
    Option("highlight", {"anyOf": [{"enum": ["fit", "centre"]}, _pair(_number())]}, "fit",
           "the flash highlight: 'fit' (found by a homogeneous fit), 'centre', or a (row, col) pixel",
           syntax="pixel"),
    Option("preconditioner", {"enum": ["fourier", "none", "pyramid"]}, "fourier",
           "variables of the optimiser (the others than fourier are ablations)"),
    Option("descriptor", {"enum": ["gram", "spectrum"]}, "gram",
           "texture descriptor: VGG Gram matrices, or the power spectrum (an ablation)"),
    Option("prior_weight", _number(0, 100), 0.05, "weight of the stationarity prior (0 = none)", flag="--prior"),
    Option("colour_weight", _number(0, 100), 0.2, "weight of the colour-distribution and low-frequency terms "
           "(0 = texture statistics only)"),
    Option("prior_terms", {"type": ["object", "null"], "additionalProperties": _number(0, 100),
                           "propertyNames": {"enum": ["mean", "variance", "skewness", "kurtosis", "correlation"]}}, None,
           "weights of the stationarity prior's terms", syntax="json"),
    Option("prior_cutoff", _number(above=0, high=64), 2.0, "cut-off of the stationarity prior (cycles per tile)"),
    Option("low_cut", _number(above=0, high=64), 2.0, "low cut of the texture loss (cycles per tile)"),
    Option("spectrum_power", _number(0, 4), 1.0, "photo spectrum weighting power (0 = none)"),
    Option("step_scales", {"type": ["object", "null"], "additionalProperties": _number(above=0, high=10),
                           "propertyNames": {"enum": ["diffuse", "specular", "roughness", "height"]}}, None,
           "per-group optimiser step scales", syntax="json"),
    Option("init_noise", _number(above=0, high=10), 0.5, "amplitude of the starting noise"),
    Option("patience", _int(1, 1000), 15, "iterations over which the loss must fall by rel_tol to go on"),
    Option("rel_tol", _number(above=0, high=100), 1e-3, "early stop: least relative loss decrease per iteration"),
    Option("max_seconds", _number(above=0, high=86400, nullable=True), 240.0, "time limit of the optimisation "
           "(s; null = none), shared between the levels by their cost"),
    Option("expand", _pair(_int(1, 16384), nullable=True), (2048, 2048), "(rows, cols) of the tiled maps in "
           "expanded/ (null: the working photo's size)", syntax="size"),
    Option("rng", _SEED, 0, "random seed of the starting noise", flag="--seed"),
)
"""Options of :func:`server.oneshot.fit`."""

FOURIER_OPTIONS = (
    Option("coarse_size", _int(4, 4096), 32, "largest side of the coarsest pyramid level (texels)"),
    Option("stages", _STAGES, ((4, 20), (10, 20), (None, 40)), "frequency stages of the coarsest level: "
           "[max |omega| (null = all), LM iteration budget]", syntax="json"),
    Option("fine_stages", _STAGES, ((None, 60),), "frequency stages of the intermediate levels", syntax="json"),
    Option("final_stages", _STAGES, ((None, 200),), "frequency stages of the finest level", syntax="json"),
    Option("fit_kurtosis", _BOOL, False, "fit the lobe kurtosis per texel"),
    Option("model_error", _number(0, 1), 0.02, "relative accuracy assumed for the model"),
    Option("max_saturated", _number(0, 1), 0.25, "largest tolerated fraction of saturated measurements"),
)
"""Options of :func:`server.fourier.fit`."""

EXPORT_OPTIONS = (
    Option("full_resolution", _BOOL, False, "also export the maps at the photo's full resolution, as "
           "result_full.zip (the result folder and result.zip hold them at 2048 px on the long side)"),
    Option("exr", _BOOL, False, "also write float EXR maps (linear)"),
)
"""Options of the export (:func:`server.export.export_result`), the same for every method."""

STAGE_LABELS = {
    "queued": "Waiting for a free worker",
    "starting": "Starting",
    "checks": "Checking the photos",
    "export": "Writing the maps",
    "done": "Done",
    "failed": "Stopped",
}
"""Stages of every job in plain words: the queue's, the pipeline's (:func:`server.reconstruct.reconstruct`)
and the end; a method's own are its :attr:`Method.stages`."""

TWOSHOT_STAGES = {
    "align": "Aligning the two photos",
    "transport": "Matching the two photos",
    "initial_fit": "Fitting the material",
    "refine": "Refining the texture",
    "final_fit": "Fitting the material in detail",
    "reverse": "Spreading the material over the photo",
    "photometric": "Refining the maps pixel by pixel",
    "output": "Finishing the maps",
}
"""Stages of :func:`server.twoshot.fit`, in order."""

ONESHOT_STAGES = {
    "setup": "Finding the highlight and the texture's scale",
    "fit": "Fitting the material",
    "result": "Finishing the tile",
}
"""Stages of :func:`server.oneshot.fit`, in order."""

FOURIER_STAGES = {"solve": "Solving the rig's measurements"}
"""Stages of :func:`server.fourier.fit`."""

METHODS = {
    "twoshot": Method("twoshot", "server.twoshot", inputs="photos", needs_noflash=True, kind="pixel",
                      description="two-shot capture (flash + no-flash guide, stationary material; Publication II)",
                      options=TWOSHOT_OPTIONS, stages=TWOSHOT_STAGES),
    "oneshot": Method("oneshot", "server.oneshot", inputs="photos", needs_noflash=False, kind="tile",
                      description="one-shot capture (one flash photo, neural texture descriptor, tileable tile; "
                                  "Publication III)", options=ONESHOT_OPTIONS, stages=ONESHOT_STAGES),
    "fourier": Method("fourier", "server.fourier", inputs="session", needs_noflash=False, kind="pixel",
                      description="monitor rig (a session of Fourier-pattern photos, any flat sample; "
                                  "Publication I)", options=FOURIER_OPTIONS, stages=FOURIER_STAGES),
}
"""Reconstruction methods by name."""
