"""What the benchmark runs: the product's methods, their ablations and the trivial answers.

Three tables, one name space (:func:`names`):

- every photo method of :data:`server.methods.METHODS` that takes one flash
  photo (:func:`single_photo`; the inputs here are one flash photo and its
  guide, the multi-photo methods have their own benchmark,
  :mod:`tools.bench.multiflash`), under its own name and with its default
  options, a method another distribution registers included;
- :data:`ABLATIONS`: name -> ``(method, options)``, a method with some options set;
- :data:`BASELINES`: the trivial answers a method must beat, name ->
  :class:`Baseline`, whose function has the signature of a method's ``fit``.

A method or an ablation runs exactly as the command line and the jobs run it,
through :func:`server.reconstruct.reconstruct` (checks, camera, the
method's own option checks; no export); a baseline gets the
:class:`server.capture.Capture` that :func:`server.capture.read_capture`
makes of the same photos (:func:`run`).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from server.capture import read_capture
from server.methods import METHODS, PhotoNeeds
from server.reconstruct import reconstruct

from tools.bench.baselines import best_homogeneous, flash_as_albedo, flash_crop_tile, photo_as_albedo

__all__ = ["ABLATIONS", "BASELINES", "Baseline", "names", "single_photo", "describe", "add_ablation", "run"]


@dataclasses.dataclass(frozen=True)
class Baseline:
    """A trivial answer: ``function(capture, *, progress=None) -> FitResult``, its kind, photos and words."""

    function: Callable
    kind: str
    photos: PhotoNeeds
    description: str


ABLATIONS = {
    "twoshot-norefine": ("twoshot", {"refine": False}),
    "twoshot-nopriors": ("twoshot", {"priors": 0.0}),
    "twoshot-nophotometric": ("twoshot", {"photometric": False}),
    "twoshot-lensflash": ("twoshot", {"flash_position": "lens"}),
    "twoshot-tile192": ("twoshot", {"tile_px": 192}),
    "oneshot-quick": ("oneshot", {"preset": "quick"}),
    "oneshot-noprior": ("oneshot", {"prior_weight": 0.0}),
    "oneshot-noprecond": ("oneshot", {"preconditioner": "none"}),
    "oneshot-pyramid": ("oneshot", {"preconditioner": "pyramid"}),
    "oneshot-spectrum": ("oneshot", {"descriptor": "spectrum"}),
    "oneshot-greyspec": ("oneshot", {"specular": "grey"}),
    "oneshot-tile64": ("oneshot", {"tile": 64}),
    "oneshot-nocolour": ("oneshot", {"colour_weight": 0.0}),
}
"""Ablations: name -> (method, options over its defaults)."""

_PAIR, _FLASH = PhotoNeeds(1, 1, "required"), PhotoNeeds(1, 1, "unused")

BASELINES = {
    "photo-as-albedo": Baseline(photo_as_albedo, "pixel", _PAIR,
                                "aligned no-flash photo, scaled to explain the flash photo, as diffuse; "
                                "specular 0.04, roughness 0.5, flat normals"),
    "flash-as-albedo": Baseline(flash_as_albedo, "pixel", _FLASH,
                                "flash photo divided by the flash shading as diffuse; "
                                "specular 0.04, roughness 0.5, flat normals"),
    "flash-crop-tile": Baseline(flash_crop_tile, "tile", _FLASH, "centre crop of flash-as-albedo as the tile"),
    "best-homogeneous": Baseline(best_homogeneous, "pixel", _FLASH,
                                 "the best single homogeneous GGX material for the flash photo (constant diffuse "
                                 "RGB, F0 grey or RGB, roughness; flat normals), least squares on a 64 px copy"),
}
"""The trivial answers: name -> :class:`Baseline`."""


def single_photo(spec):
    """Whether a method (:class:`server.methods.Method`) reconstructs from one flash photo (and its guide)."""
    return spec.inputs == "photos" and spec.photos.flash_min == 1


def names():
    """Every name the benchmark can run: the baselines, the single-photo methods, then the ablations."""
    methods = [name for name, spec in METHODS.items() if single_photo(spec)]
    return list(BASELINES) + methods + [name for name in ABLATIONS if ABLATIONS[name][0] in METHODS]


def add_ablation(name, method, options):
    """Add an ablation (e.g. from the command line): ``name`` runs ``method`` with ``options``.

    Raises
    ------
    ValueError
        A name already taken, an unknown photo method;
        :class:`server.methods.OptionError` for options the method does not accept.
    """
    if name in BASELINES or name in METHODS or name in ABLATIONS:
        raise ValueError(f"benchmark name {name!r} is taken")
    if method not in METHODS or not single_photo(METHODS[method]):
        raise ValueError(f"unknown single-photo method {method!r}; known: "
                         f"{', '.join(n for n, s in METHODS.items() if single_photo(s))}")
    ABLATIONS[name] = (method, METHODS[method].check_options(options))


def _method_and_options(name, ablation=None):
    if ablation is not None or name in ABLATIONS:
        method, options = ablation if ablation is not None else ABLATIONS[name]
        return method, dict(options)
    if name in METHODS and single_photo(METHODS[name]):
        return name, {}
    raise ValueError(f"unknown benchmark method {name!r}; known: {', '.join(names())}")


def describe(name):
    """``{"kind", "photos", "description"}`` of a benchmark name (``photos``: :meth:`PhotoNeeds.as_dict`).

    Raises
    ------
    ValueError
        If ``name`` is not one of :func:`names`.
    """
    if name in BASELINES:
        baseline = BASELINES[name]
        return {"kind": baseline.kind, "photos": baseline.photos.as_dict(), "description": baseline.description}
    method, options = _method_and_options(name)
    spec = METHODS[method]
    words = spec.description if not options else f"{method} with {options}"
    return {"kind": spec.kind, "photos": spec.photos.as_dict(), "description": words}


def run(name, inputs, *, ablation=None):
    """Run a benchmark name on an :class:`~tools.bench.inputs.Inputs`; returns its :class:`server.methods.FitResult`.

    ``ablation`` is ``(method, options)`` where the name is an ablation this
    process does not know (one added in the parent, :func:`add_ablation`).
    The photos go in as decoded :class:`server.capture.Photo` objects with
    the input camera's 35 mm-equivalent focal length; a method's guide is
    the no-flash photo where it takes one.
    """
    camera = inputs.camera
    reading = {"focal_35mm": camera.focal_px * 36.0 / max(camera.width, camera.height)}
    if name in BASELINES:
        baseline = BASELINES[name]
        return baseline.function(read_capture([inputs.flash], _guide(inputs, baseline.photos), **reading))
    method, options = _method_and_options(name, ablation)
    result, _ = reconstruct(method, [inputs.flash], guide=_guide(inputs, METHODS[method].photos), options=options,
                            **reading)
    return result


def _guide(inputs, photos):
    """The input's no-flash photo where ``photos`` (:class:`PhotoNeeds`) takes a guide, else None."""
    return inputs.noflash if photos.guide != "unused" else None
