"""The built wheel holds only the project's own packages and, installed (not editable) into a fresh
virtual environment, runs every ``svbrdf`` verb.

The wheel is built offline (``pip wheel --no-build-isolation --no-index``, with this environment's
setuptools) from a copy of the package sources, so no ``build/`` or egg-info is left in the repository.
Its top-level packages are ``server`` and ``svbrdf_rig`` (tools/rig under its installed name), never a
``tools`` that would collide with another distribution's. The fresh environment sees this one's
installed dependencies through a ``.pth`` file (nothing is downloaded) and gets the wheel with
``--no-deps``; the commands run from an empty working directory, so the source tree is not importable
and only what the wheel ships can answer.
"""

import configparser
import json
import os
import pathlib
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile

import pytest

from server.cli import build_parser

pytestmark = pytest.mark.slow

ROOT = pathlib.Path(__file__).resolve().parents[1]

SOURCES = ("pyproject.toml", "README.md", "server", "tools")
"""What the wheel is built from (paths relative to the repository)."""

TOP_LEVEL = {"server": ROOT / "server", "svbrdf_rig": ROOT / "tools" / "rig"}
"""The wheel's top-level packages and the folder each is built from."""

VERBS = '''
import argparse


def verbs(parser, path=()):
    """Every subcommand of ``parser`` as its path of names, e.g. ("rig", "app"), parents first."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield path + (name,)
                yield from verbs(sub, path + (name,))
'''
"""Source of ``verbs(parser)``, run here on the repository's parser and in the fresh environment on its own."""

HELP_ALL = VERBS + '''
import contextlib, io, json
from server.cli import build_parser, main

helps = {}
for verb in verbs(build_parser()):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        try:
            main([*verb, "--help"])
        except SystemExit as exit:
            helps[" ".join(verb)] = [exit.code, out.getvalue()]
print(json.dumps(helps))
'''
"""Runs ``svbrdf VERB --help`` for every verb of the installed parser in one process: verb -> [exit code, text]."""

APP_ARGS = ["--camera", "simulated", "--auto", "--windowed", "--size", "16", "--frames", "2",
            "--monitor", "320x180", "--pitch-mm", "1.66"]


PIP = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input", "-q"]


def _run(command, cwd, env, timeout=120):
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{command} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    return done.stdout


def _environment():
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The wheel built from a copy of :data:`SOURCES`."""
    tmp = tmp_path_factory.mktemp("wheel")
    env = _environment()
    src = tmp / "src"
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    _run(PIP + ["wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(tmp / "dist"), str(src)],
         tmp, env, timeout=300)
    built, = (tmp / "dist").glob("svbrdf_capture-*.whl")
    return built


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory):
    """A fresh virtual environment with the wheel installed: (its bin folder, its site-packages, an
    empty working directory, the environment variables to run it with)."""
    tmp = tmp_path_factory.mktemp("install")
    env = _environment()
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, env)
    python = venv / "bin" / "python"
    purelib = pathlib.Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                                tmp, env).strip())
    outer = [sysconfig.get_path("purelib"), sysconfig.get_path("platlib"), *site.getsitepackages()]
    (purelib / "outer_environment.pth").write_text("\n".join(dict.fromkeys(outer)) + "\n")
    _run(PIP + ["--python", str(python), "install", "--no-deps", "--no-index", str(wheel)], tmp, env, timeout=300)

    cwd = tmp / "elsewhere"
    cwd.mkdir()
    return venv / "bin", purelib, cwd, env


def test_the_wheel_holds_only_the_projects_own_packages(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        dist_info, = {name.split("/")[0] for name in names if name.split("/")[0].endswith(".dist-info")}
        entry_points = configparser.ConfigParser(delimiters="=")
        entry_points.read_string(zf.read(f"{dist_info}/entry_points.txt").decode())
    assert {name.split("/")[0] for name in names} - {dist_info} == set(TOP_LEVEL)
    shipped = {name for name in names if name.endswith(".py")}
    for package, folder in TOP_LEVEL.items():
        sources = {f"{package}/{path.relative_to(folder).as_posix()}" for path in folder.rglob("*.py")
                   if "__pycache__" not in path.parts}
        assert sources and sources <= shipped, sorted(sources - shipped)  # pyproject.toml lists every package
    for group in ("console_scripts", "svbrdf.commands", "svbrdf.rig_commands"):
        for name, target in entry_points[group].items():
            assert target.split(".")[0] in TOP_LEVEL, (group, name, target)
    assert set(entry_points["svbrdf.rig_commands"]) == {"app", "upload"}


def test_the_installed_packages_come_from_the_wheel(installed):
    bin_dir, purelib, cwd, env = installed
    found = json.loads(_run([str(bin_dir / "python"), "-c",
                             "import importlib.util, json, server, svbrdf_rig.app, svbrdf_rig.upload; "
                             "print(json.dumps([server.__file__, svbrdf_rig.app.__file__, "
                             "svbrdf_rig.upload.__file__, importlib.util.find_spec('tools') is None]))"], cwd, env))
    for module_file in found[:3]:
        assert pathlib.Path(module_file).resolve().is_relative_to(purelib.resolve()), module_file
        assert not pathlib.Path(module_file).resolve().is_relative_to(ROOT), module_file
    assert found[3], "a package named tools is importable; the wheel installs tools/rig as svbrdf_rig"
    assert not (purelib / "tools").exists()


def test_every_verb_answers_help(installed):
    bin_dir, _, cwd, env = installed
    assert "usage: svbrdf" in _run([str(bin_dir / "svbrdf"), "--help"], cwd, env)
    helps = json.loads(_run([str(bin_dir / "python"), "-c", HELP_ALL], cwd, env))
    here = {}
    exec(VERBS, here)
    assert set(helps) == {" ".join(verb) for verb in here["verbs"](build_parser())}
    assert {"rig", "rig app", "rig simulate", "rig upload", "serve"} <= set(helps)
    for verb, (code, text) in helps.items():
        assert code == 0 and text.startswith(f"usage: svbrdf {verb}"), (verb, code, text)


def test_the_rig_app_runs_a_simulated_session(installed):
    pytest.importorskip("pygame")
    bin_dir, _, cwd, env = installed
    out = cwd / "run"
    report = json.loads(_run([str(bin_dir / "svbrdf"), "rig", "app", "-o", str(out)] + APP_ARGS, cwd,
                             {**env, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}, timeout=300))
    assert report["result"] == str(out / "result")
    manifest = json.loads((out / "session" / "session.json").read_text())
    assert len(manifest["photos"]) == 37 and manifest["camera"]["backend"] == "simulated"
    assert (out / "result" / "material.gltf").is_file()
