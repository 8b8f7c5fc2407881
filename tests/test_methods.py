"""server.methods: the method contract, its option schemas and the registry."""

import inspect
import json

import jsonschema
import numpy as np
import pytest

from server.methods import INPUTS, KINDS, METHODS, FitResult, Method, Option, OptionError, PhotoNeeds


def test_every_method_is_registered_under_its_name_and_loads():
    assert set(METHODS) == {"twoshot", "oneshot", "multiflash", "fourier"}
    for name, spec in METHODS.items():
        assert spec.name == name and spec.inputs in INPUTS and spec.kind in KINDS
        module = spec.load()
        assert callable(module.fit)
        if spec.inputs == "session":
            assert callable(module.load_session)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_defaults_satisfy_their_own_schema_and_the_schema_is_valid(name):
    spec = METHODS[name]
    schema = spec.json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    defaults = spec.defaults()
    assert spec.check_options(defaults) == defaults
    jsonschema.validate(json.loads(json.dumps({k: list(v) if isinstance(v, tuple) else v
                                               for k, v in defaults.items()})), schema)
    assert all(o.help and o.json_schema()["description"] == o.help for o in spec.options)
    assert len(set(spec.option_names)) == len(spec.options)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_takes_the_contracts_arguments(name):
    parameters = inspect.signature(METHODS[name].load().fit).parameters
    assert list(parameters)[0] == ("capture" if METHODS[name].inputs == "photos" else "session")
    assert parameters["progress"].kind is inspect.Parameter.KEYWORD_ONLY


def test_check_options_returns_the_given_options_and_resolve_fills_defaults():
    spec = METHODS["oneshot"]
    assert spec.check_options(None) == {}
    assert spec.check_options({"iterations": (3, 2), "rng": np.int64(4)}) == {"iterations": (3, 2), "rng": 4}
    resolved = spec.resolve({"tile": 128})
    assert resolved["tile"] == 128 and resolved["n_tiles"] == spec.option("n_tiles").default


@pytest.mark.parametrize("options, option, words", [
    ({"threads": 64}, "threads", "unknown option 'threads' for method 'oneshot'; it accepts: preset, n_tiles"),
    ({"tile": 8}, "tile", "option 'tile': 8 is less than the minimum of 16 (allowed: an integer from 16 to 1024 or null)"),
    ({"tile": True}, "tile", "True is not of type 'integer'"),
    ({"specular": "gold"}, "specular", "allowed: one of 'auto', 'grey', 'rgb'"),
    ({"iterations": [1, "a"]}, "iterations", "option 'iterations'[1]"),
    ({"expand": [0, 4]}, "expand", "allowed: a list of 2 items, each an integer from 1 to 16384 or null"),
    ({"prior_terms": {"colour": 1}}, "prior_terms", "'colour' is not one of"),
    ([("tile", 64)], "options", "options must be an object"),
])
def test_a_bad_option_names_itself_and_what_is_allowed(options, option, words):
    with pytest.raises(OptionError) as info:
        METHODS["oneshot"].check_options(options)
    assert info.value.option == option and words in str(info.value)
    assert isinstance(info.value, ValueError)


def test_option_json_schema_carries_default_and_description():
    option = Option("steps", {"type": "integer", "minimum": 0}, (1, 2), "how many")
    assert option.json_schema() == {"type": "integer", "minimum": 0, "default": [1, 2], "description": "how many"}
    assert option.allowed() == "an integer of at least 0"
    assert Option("x", {"type": "number", "exclusiveMinimum": 0}, 1.0, "h").allowed() == "a number above 0"
    assert Option("x", {"type": "boolean"}, True, "h").allowed() == "true or false"


def test_method_rejects_unknown_inputs_and_kinds():
    with pytest.raises(ValueError, match="inputs"):
        Method("m", "mod", inputs="video", kind="pixel", description="d")
    with pytest.raises(ValueError, match="kind"):
        Method("m", "mod", inputs="photos", photos=PhotoNeeds(), kind="voxel", description="d")
    with pytest.raises(ValueError, match="photos must be a PhotoNeeds"):
        Method("m", "mod", inputs="photos", kind="pixel", description="d")


def test_fit_result_defaults_are_independent():
    a, b = FitResult(None), FitResult(None)
    a.info["x"] = 1
    assert b.info == {} and a.extra_images == {} and a.extra_results == {}


def test_the_module_examples_hold():
    import doctest

    import server.methods

    assert doctest.testmod(server.methods).failed == 0


def test_the_schemas_choices_are_the_methods_own():
    """The leaf contract cannot import the methods, so their tables and the schema's choices must agree."""
    from server.material import BRDF_MODELS
    from server.oneshot import PRESETS, STEP_SCALES
    from server.oneshot._data import DESCRIPTORS
    from server.oneshot._specular_colour import SPECULAR_CHOICES
    from server.oneshot._precondition import PRECONDITIONERS
    from server.oneshot._priors import PRIOR_TERMS

    one = {o.name: o.schema for o in METHODS["oneshot"].options}
    assert set(one["preset"]["enum"]) == set(PRESETS)
    assert set(one["specular"]["enum"]) == set(SPECULAR_CHOICES)
    assert set(one["preconditioner"]["enum"]) == set(PRECONDITIONERS)
    assert set(one["descriptor"]["enum"]) == set(DESCRIPTORS)
    assert set(one["prior_terms"]["propertyNames"]["enum"]) == set(PRIOR_TERMS)
    assert set(one["step_scales"]["propertyNames"]["enum"]) == set(STEP_SCALES)
    assert set(one["model"]["enum"]) <= set(BRDF_MODELS)
    assert set(METHODS["twoshot"].option("model").schema["enum"]) == set(BRDF_MODELS)


# ---------------------------------------------------------------- one suite over every registered method

REPO = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_package_has_the_skeleton(name):
    """options.py (read by the registry), method.py (fit) and command.py (register) in the method's package."""
    import importlib

    spec = METHODS[name]
    package = spec.module.rsplit(".", 1)[0]
    assert spec.module == f"{package}.method" and spec.command == f"{package}.command"
    assert Method.from_package(name, package) == spec
    assert callable(importlib.import_module(spec.command).register)
    folder = REPO.joinpath(*package.split("."))
    assert {"options.py", "method.py", "command.py"} <= {p.name for p in folder.glob("*.py")}


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_says_what_photos_it_takes(name):
    spec = METHODS[name]
    entry = spec.catalogue_entry()
    assert {"name", "description", "inputs", "kind", "photos", "options"} == set(entry)
    if spec.inputs == "photos":
        assert entry["photos"]["flash"]["min"] >= 1 and entry["photos"]["guide"] in ("required", "optional", "unused")
    else:
        assert entry["photos"] is None and callable(spec.load().load_session)


def test_photo_needs_check_counts_and_guides():
    from server.methods import PhotoCountError

    pair, many = PhotoNeeds(1, 1, "required"), PhotoNeeds(2, 12, "optional")
    assert pair.check(1, True) == [] and many.check(5, False) == [] and many.check(12, True) == []
    for needs, count, guide, field in ((pair, 1, False, "noflash"), (pair, 2, True, "flash"), (many, 1, False, "flash"),
                                       (many, 13, False, "flash"), (pair, 0, True, "flash")):
        with pytest.raises(PhotoCountError) as info:
            needs.check(count, guide, method="m")
        assert info.value.field == field and "'m'" in str(info.value)
    assert PhotoNeeds(1, 1, "unused").check(1, True)[0]["code"] == "noflash_ignored"
    assert many.describe() == "2 to 12 flash photos (and optionally a no-flash photo)"
    with pytest.raises(ValueError, match="min <= max"):
        PhotoNeeds(3, 2)
    with pytest.raises(ValueError, match="guide"):
        PhotoNeeds(1, 1, "sometimes")


def test_the_registry_refuses_a_method_under_another_name():
    spec = METHODS["oneshot"]
    with pytest.raises(ValueError, match="must be a Method named"):
        METHODS["other"] = spec


def test_no_module_is_over_600_lines_and_no_docstring_tells_history():
    """One concept per file, and code that says what it does, not which issue added it."""
    import re

    long = [str(p.relative_to(REPO)) for p in (REPO / "server").rglob("*.py")
            if len(p.read_text().splitlines()) > 600]
    assert long == []
    history = re.compile(r"\bissue #?\d+", re.IGNORECASE)
    told = [str(p.relative_to(REPO)) for folder in ("server", "tools") for p in (REPO / folder).rglob("*.py")
            if history.search(p.read_text())]
    assert told == []
