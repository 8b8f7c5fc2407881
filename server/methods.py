"""The method contract: what a reconstruction method takes, accepts and returns, and the registry.

A leaf module (it imports nothing of :mod:`server`): the pipeline
(:mod:`server.reconstruct`), the command line, the jobs, the web layer and
the benchmark all read it, and the methods import :class:`FitResult`,
:class:`Option` and the schema helpers from it.

Every method is a package with the same skeleton:

- ``options.py``: what the method accepts, as module constants: ``INPUTS``
  ("photos" or "session"), ``PHOTOS`` (a :class:`PhotoNeeds`, photo methods
  only), ``KIND`` ("pixel" or "tile"), ``DESCRIPTION``, ``OPTIONS`` (a tuple
  of :class:`Option`, JSON Schema) and ``STAGES`` (the stage names its ``fit``
  reports, in order, with their words for people);
- ``method.py``: ``fit``, the one entry point. Photo methods::

      fit(capture, *, progress, **options) -> FitResult

  with ``capture`` a :class:`server.capture.Capture` (the flash photos in
  order, the optional no-flash guide, optional known geometry, the camera
  and what the checks found). Session methods (the monitor rig)::

      fit(session, *, progress, **options) -> FitResult

  with ``session`` what the ``load_session`` of ``method.py`` returns.
  ``progress(stage, fraction, **details)`` reports the fraction of the
  method's own work done, in [0, 1];
- ``command.py``: its ``svbrdf`` verb (``register(subparsers)``), generated
  from ``options.py`` by :mod:`server.cli`;
- private ``_step.py`` modules, one step each.

The registry (:data:`METHODS`) maps a method's name to its package: the
built-in methods (:data:`BUILTIN_METHODS`) and those that installed
distributions declare in the entry-point group :data:`ENTRY_POINT_GROUP`
(``name = "package"``). It reads each package's ``options.py`` on first use
(:meth:`Method.from_package`), never its ``method.py``, so listing the
methods costs no heavy import and a method whose dependencies are missing is
still listed (:meth:`Method.load` raises ImportError).

Besides its own options, every method takes the export's
(:data:`EXPORT_OPTIONS`: ``full_resolution``, ``exr``), which
:func:`server.reconstruct.reconstruct` splits off
(:meth:`Method.split_options`) and hands to the export.

The option schema is an allowlist: a name that is not declared, or a value
outside its type, range or choices, raises :class:`OptionError` naming the
option and what it accepts. Settings that only the operator may choose
(threads, model or data paths) are never options; they are keyword
parameters of the method's own ``fit``.

>>> METHODS["twoshot"].check_options({"tile_px": 256})
{'tile_px': 256}
>>> try:
...     METHODS["twoshot"].check_options({"tile_px": 8})
... except OptionError as error:
...     print(error)
option 'tile_px': 8 is less than the minimum of 16 (allowed: an integer from 16 to 4096 or null)
>>> METHODS["twoshot"].photos.as_dict()
{'flash': {'min': 1, 'max': 1}, 'guide': 'required'}
"""

from __future__ import annotations

import collections.abc
import dataclasses
import importlib
import importlib.metadata
import numbers

import jsonschema

__all__ = ["FitResult", "Option", "OptionError", "PhotoNeeds", "PhotoCountError", "Method", "METHODS",
           "BUILTIN_METHODS", "ENTRY_POINT_GROUP", "INPUTS", "KINDS", "GUIDE", "EXPORT_OPTIONS", "STAGE_LABELS",
           "integer", "number", "pair", "BOOLEAN", "SEED"]

INPUTS = ("photos", "session")
"""What a method reconstructs from: flash photos (and a no-flash guide), or a rig session folder."""

KINDS = ("pixel", "tile")
"""What a method's maps are: aligned with the input ("pixel") or a stationary, tileable tile ("tile")."""

GUIDE = ("required", "optional", "unused")
"""Whether a photo method needs the no-flash guide photo."""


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


class PhotoCountError(ValueError):
    """Photos a method cannot take: too few or too many flash photos, or a missing guide.

    Attributes
    ----------
    field : {"flash", "noflash"}
        The upload field at fault (the API's names: ``noflash`` is the guide).
    """

    def __init__(self, field, message):
        super().__init__(message)
        self.field = field


@dataclasses.dataclass(frozen=True)
class PhotoNeeds:
    """The photos a photo method takes.

    Parameters
    ----------
    flash_min, flash_max : int
        How many flash photos, at least and at most (1 <= min <= max).
    guide : {"required", "optional", "unused"}
        Whether it needs the no-flash guide photo (:data:`GUIDE`).

    Examples
    --------
    >>> PhotoNeeds(1, 1, "required").check(1, True)
    []
    >>> PhotoNeeds(1, 1, "unused").check(1, True)[0]["code"]
    'noflash_ignored'
    """

    flash_min: int = 1
    flash_max: int = 1
    guide: str = "unused"

    def __post_init__(self):
        if not 1 <= self.flash_min <= self.flash_max:
            raise ValueError(f"flash photo counts must satisfy 1 <= min <= max, got {self.flash_min}, "
                             f"{self.flash_max}")
        if self.guide not in GUIDE:
            raise ValueError(f"guide must be one of {GUIDE}, got {self.guide!r}")

    def as_dict(self):
        """``{"flash": {"min", "max"}, "guide"}``, the API's form."""
        return {"flash": {"min": self.flash_min, "max": self.flash_max}, "guide": self.guide}

    def describe(self):
        """The photos in a few words, e.g. ``"one flash photo and a no-flash photo"``."""
        low, high = self.flash_min, self.flash_max
        count = ("one flash photo" if high == 1 else f"{low} flash photos" if low == high
                 else f"{low} to {high} flash photos")
        guide = {"required": " and a no-flash photo", "optional": " (and optionally a no-flash photo)",
                 "unused": ""}[self.guide]
        return count + guide

    def check(self, n_flash, has_guide, *, method="this method"):
        """Check the photo counts of a capture.

        Parameters
        ----------
        n_flash : int
            Number of flash photos.
        has_guide : bool
            Whether a no-flash guide photo came with them.
        method : str
            The method's name, for the messages.

        Returns
        -------
        list of dict
            Warnings ``{"code", "severity", "message"}``: a guide the method
            does not use (``noflash_ignored``; the caller drops it).

        Raises
        ------
        PhotoCountError
            Too few or too many flash photos, or no guide where one is required.
        """
        if n_flash < self.flash_min:
            raise PhotoCountError("flash", f"Method {method!r} takes {self.describe()}; got {n_flash} flash "
                                           f"photo{'s' if n_flash != 1 else ''}: upload each as a 'flash' part.")
        if n_flash > self.flash_max:
            raise PhotoCountError("flash", f"Method {method!r} takes {self.describe()}; got {n_flash} flash "
                                           "photos: leave out the extra ones.")
        if self.guide == "required" and not has_guide:
            raise PhotoCountError("noflash", f"Method {method!r} needs the no-flash photo too: without moving, "
                                             "take a second photo with the flash off and upload it as 'noflash'.")
        if self.guide == "unused" and has_guide:
            return [{"code": "noflash_ignored", "severity": "warning",
                     "message": f"Method {method!r} uses flash photos only; the no-flash photo was not used."}]
        return []


@dataclasses.dataclass(frozen=True)
class Method:
    """A registered reconstruction method.

    Parameters
    ----------
    name : str
        Its key in :data:`METHODS`, the API's ``method`` and the manifest's.
    module : str
        Importable module with ``fit`` (imported on first use, :meth:`load`;
        session methods also have ``load_session``): the package's ``method``.
    inputs : {"photos", "session"}
        What it reconstructs from (:data:`INPUTS`).
    kind : {"pixel", "tile"}
        :data:`KINDS`.
    description : str
        One line for users.
    photos : PhotoNeeds or None
        The photos a photo method takes (None for session methods).
    options : tuple of Option
        The keyword options of the method's ``fit``. A user may also set
        the :data:`EXPORT_OPTIONS` (:attr:`user_options`).
    stages : dict
        The stage names the method's ``fit`` reports through ``progress``,
        in order, -> the stage in plain words for a person
        (:meth:`stage_label`).
    command : str or None
        Module whose ``register(subparsers)`` adds the method's ``svbrdf``
        verb (the package's ``command``); None: no verb.
    """

    name: str
    module: str
    inputs: str
    kind: str
    description: str
    photos: PhotoNeeds | None = None
    options: tuple = ()
    stages: dict = dataclasses.field(default_factory=dict)
    command: str | None = None

    def __post_init__(self):
        if self.inputs not in INPUTS:
            raise ValueError(f"inputs must be one of {INPUTS}, got {self.inputs!r}")
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if (self.inputs == "photos") != isinstance(self.photos, PhotoNeeds):
            raise ValueError("photos must be a PhotoNeeds for a photo method and None for a session method, "
                             f"got {self.photos!r} for inputs {self.inputs!r}")

    @classmethod
    def from_package(cls, name, package):
        """The method declared by ``package.options`` (module docstring), with ``package.method`` and
        ``package.command``.

        Raises
        ------
        ValueError
            If ``options.py`` lacks one of the constants or declares bad values.
        """
        declared = importlib.import_module(f"{package}.options")
        missing = [k for k in ("INPUTS", "KIND", "DESCRIPTION", "OPTIONS", "STAGES") if not hasattr(declared, k)]
        if missing:
            raise ValueError(f"{package}.options must declare {', '.join(missing)}")
        return cls(name, f"{package}.method", inputs=declared.INPUTS, kind=declared.KIND,
                   description=declared.DESCRIPTION, photos=getattr(declared, "PHOTOS", None),
                   options=tuple(declared.OPTIONS), stages=dict(declared.STAGES), command=f"{package}.command")

    def catalogue_entry(self):
        """The method as the API lists it: ``name``, ``description``, ``inputs``, ``kind``, ``photos``
        (:meth:`PhotoNeeds.as_dict`, None for session methods) and ``options`` (:meth:`json_schema`)."""
        return {"name": self.name, "description": self.description, "inputs": self.inputs, "kind": self.kind,
                "photos": self.photos.as_dict() if self.photos is not None else None,
                "options": self.json_schema()}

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



def integer(low=None, high=None, *, nullable=False):
    """JSON Schema of an integer in [low, high] (either bound optional), or null with ``nullable``."""
    schema = {"type": ["integer", "null"] if nullable else "integer"}
    if low is not None:
        schema["minimum"] = low
    if high is not None:
        schema["maximum"] = high
    return schema


def number(low=None, high=None, *, above=None, nullable=False):
    """JSON Schema of a number in [low, high] (or above ``above``, exclusive), or null with ``nullable``."""
    schema = {"type": ["number", "null"] if nullable else "number"}
    if low is not None:
        schema["minimum"] = low
    if above is not None:
        schema["exclusiveMinimum"] = above
    if high is not None:
        schema["maximum"] = high
    return schema


def pair(item, *, nullable=False):
    """JSON Schema of a list of two ``item`` values, or null with ``nullable``."""
    two = {"type": "array", "items": item, "minItems": 2, "maxItems": 2}
    return {"anyOf": [two, {"type": "null"}]} if nullable else two


BOOLEAN = {"type": "boolean"}
"""JSON Schema of true or false."""

SEED = integer(0, 2**32 - 1)
"""JSON Schema of a random seed."""

EXPORT_OPTIONS = (
    Option("full_resolution", BOOLEAN, False, "also export the maps at the photo's full resolution, as "
           "result_full.zip (the result folder and result.zip hold them at 2048 px on the long side)"),
    Option("exr", BOOLEAN, False, "also write float EXR maps (linear)"),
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



BUILTIN_METHODS = {"twoshot": "server.twoshot", "oneshot": "server.oneshot", "multiflash": "server.multiflash",
                   "fourier": "server.fourier"}
"""The methods of this package: name -> package (with ``options.py``, ``method.py``, ``command.py``)."""

ENTRY_POINT_GROUP = "svbrdf.methods"
"""Entry-point group of the methods other distributions add: ``name = "package"``."""


class _Registry(collections.abc.MutableMapping):
    """Method name -> :class:`Method`: :data:`BUILTIN_METHODS` and the :data:`ENTRY_POINT_GROUP` entry points,
    read on first use; ``registry[name] = method`` adds one in this process (tests, embedding), and
    :meth:`refresh` reads the entry points again (dropping such additions)."""

    def __init__(self):
        self._methods = None

    def _loaded(self):
        if self._methods is None:
            packages = dict(BUILTIN_METHODS)
            for entry in sorted(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
                if packages.get(entry.name, entry.value) != entry.value:
                    raise ValueError(f"method {entry.name!r} of entry point {entry.value!r} is already "
                                     f"registered as {packages[entry.name]!r}")
                packages[entry.name] = entry.value
            self._methods = {name: Method.from_package(name, package) for name, package in packages.items()}
        return self._methods

    def refresh(self):
        """Read the built-in methods and the entry points again on next use."""
        self._methods = None

    def __getitem__(self, name):
        return self._loaded()[name]

    def __setitem__(self, name, method):
        if not isinstance(method, Method) or method.name != name:
            raise ValueError(f"registry[{name!r}] must be a Method named {name!r}")
        self._loaded()[name] = method

    def __delitem__(self, name):
        del self._loaded()[name]

    def __iter__(self):
        return iter(self._loaded())

    def __len__(self):
        return len(self._loaded())

    def __repr__(self):
        return f"<methods {', '.join(self)}>"


METHODS = _Registry()
"""Reconstruction methods by name (:class:`_Registry`)."""
