"""Every command checks its arguments, output path included, before it loads or computes anything.

Bad input ends with one line on stderr and exit status 2, and nothing is
written. "Before it computes" is checked by replacing the command's work
functions with ones that fail the test when called (no timing).
"""

import argparse
import importlib

import pytest

import server.cli
import server.texsynth.command
from server.command_line import CommandError, check_input_file, check_output_file, check_output_folder, run_command

SUBCOMMAND_MODULES = {"texture-synth": "server.texsynth.command", "export-models": "server.descriptor.command",
                      "rig": "server.fourier.command"}


def _run(argv):
    """Exit status of ``svbrdf ARGV``, with the subcommand's module registered directly."""
    if argv[0] not in SUBCOMMAND_MODULES:
        return server.cli.main(argv)
    parser = argparse.ArgumentParser(prog="svbrdf")
    sub = parser.add_subparsers(dest="command")
    importlib.import_module(SUBCOMMAND_MODULES[argv[0]]).register(sub)
    args = parser.parse_args(argv)
    return run_command(args.run, args, name=f"svbrdf {argv[0]}")


def _forbid(monkeypatch, target, name):
    def called(*args, **kwargs):
        pytest.fail(f"{name} ran although the arguments were bad")

    monkeypatch.setattr(target, name, called)


WORK = [("server.synth", "synth_capture"), ("server.synth", "write_capture"), ("server.commands", "_load_maps"),
        ("server.export", "export_result"), ("server.texsynth.command", "_load"), ("server.texsynth.command", "synthesize"),
        ("server.descriptor._export", "export_models"), ("server.fourier.simulate", "simulate"),
        ("server.fourier.simulate", "simulate_measurements"), ("server.fourier.bench", "round_trip"),
        ("server.fourier.session", "pack_session"), ("svbrdf_rig.upload", "_request")]
"""(module, function) of the commands' work: loading, computing, writing, uploading (the rig's verbs by the
installed name, ``svbrdf_rig``, the one their entry points load)."""


@pytest.fixture
def no_compute(monkeypatch):
    """Make every command's work (:data:`WORK`) fail the test if it starts."""
    for module, name in WORK:
        _forbid(monkeypatch, importlib.import_module(module), name)


@pytest.fixture
def inputs(tmp_path):
    """Valid inputs (a maps folder, an exemplar file, a session folder) and a plain file ``blocker``."""
    maps = tmp_path / "maps"
    maps.mkdir()
    exemplar = tmp_path / "exemplar.png"
    exemplar.write_bytes(b"not read")
    session = tmp_path / "session"
    session.mkdir()
    blocker = tmp_path / "blocker.txt"
    blocker.write_text("a file")
    return {"maps": maps, "exemplar": exemplar, "session": session, "blocker": blocker}


def _bad_output_cases():
    # (argv with {maps}, {exemplar}, {session}, {blocker} and {tmp} placeholders, expected text in the message)
    folder_commands = [["synth", "leather", "-o"], ["export", "{maps}", "-o"], ["demo", "-o"],
                       ["rig", "bench", "-o"], ["export-models", "-o"]]
    cases = []
    for argv in folder_commands:
        cases.append((argv + ["{blocker}"], "is a file, not a folder"))
        cases.append((argv + ["{blocker}/sub"], "is a file, not a folder"))
    file_commands = [(["render", "{maps}", "-o"], ".png"), (["texture-synth", "{exemplar}", "-o"], ".png"),
                     (["rig", "simulate"], ".npz"),
                     (["rig", "upload", "{session}", "--server", "http://x", "-o"], ".zip")]
    for argv, suffix in file_commands:
        cases.append((argv + ["{tmp}/out"], "unknown file extension ''"))
        cases.append((argv + ["{tmp}/out.txt"], f"expected {suffix}"))
        cases.append((argv + ["{blocker}/out" + suffix], "is a file, not a folder"))
        cases.append((argv + ["{maps}"], "unknown file extension"))
        cases.append((argv + ["{tmp}/folder" + suffix], "is a folder, not a file"))
    cases.append((["rig", "simulate", "{session}", "--session"], "already exists"))
    cases.append((["rig", "simulate", "{tmp}/m.npz", "--truth", "{blocker}"], "is a file, not a folder"))
    return cases


@pytest.mark.parametrize("argv, message", _bad_output_cases())
def test_a_bad_output_path_fails_before_any_work(argv, message, inputs, tmp_path, no_compute, capsys):
    (tmp_path / "folder.png").mkdir()
    (tmp_path / "folder.npz").mkdir()
    (tmp_path / "folder.zip").mkdir()
    argv = [a.format(tmp=tmp_path, **inputs) for a in argv]
    before = sorted(tmp_path.rglob("*"))
    assert _run(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"svbrdf {argv[0]}: ")
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.parametrize("argv, message", [
    (["texture-synth", "{tmp}/missing.png", "-o", "{tmp}/t.png"], "does not exist"),
    (["texture-synth", "{exemplar}", "-o", "{tmp}/t.png", "--exemplar-scale", "9"], "--exemplar-scale"),
    (["texture-synth", "{exemplar}", "-o", "{tmp}/t.png", "--iterations", "0"], "--iterations"),
    (["texture-synth", "{exemplar}", "-o", "{tmp}/t.png", "--threads", "0"], "--threads"),
    (["render", "{tmp}/missing", "-o", "{tmp}/r.png"], "not a folder of maps"),
    (["render", "{maps}", "-o", "{tmp}/r.png", "--exposure", "0"], "--exposure"),
    (["render", "{maps}", "-o", "{tmp}/r.png", "--intensity", "-1"], "--intensity"),
    (["render", "{maps}", "-o", "{tmp}/r.png", "--focal35", "0"], "--focal35"),
    (["export", "{tmp}/missing", "-o", "{tmp}/e"], "not a folder of maps"),
    (["synth", "leather", "-o", "{tmp}/s", "--heldout", "-1"], "--heldout"),
    (["demo", "-o", "{tmp}/d", "--family", "velvet"], "unknown material family"),
    (["export-models", "-o", "{tmp}/m", "--weights", "{tmp}/none.pth"], "no such weights file"),
    (["export-models", "-o", "{tmp}/m", "--weights-archive", "{tmp}/none.tar.gz"], "no such weights archive"),
    (["rig", "simulate", "{tmp}/m.npz", "--sample", "velvet"], "unknown sample"),
    (["rig", "bench", "-o", "{tmp}/b", "--sample", "velvet"], "unknown sample"),
    (["rig", "bench", "-o", "{tmp}/b", "--size", "4"], "--size"),
    (["rig", "upload", "{tmp}/missing", "--server", "http://x"], "does not exist"),
    (["rig", "upload", "{session}", "--server", "http://x", "--options", "[1]"], "JSON object"),
])
def test_bad_inputs_fail_before_any_work(argv, message, inputs, tmp_path, no_compute, capsys):
    argv = [a.format(tmp=tmp_path, **inputs) for a in argv]
    before = sorted(tmp_path.rglob("*"))
    assert _run(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert sorted(tmp_path.rglob("*")) == before


def test_texture_synth_standalone_front_reports_a_bad_output(inputs, tmp_path, no_compute, capsys):
    assert server.texsynth.command.main([str(inputs["exemplar"]), "-o", str(tmp_path / "texture")]) == 2
    assert capsys.readouterr().err.strip() == (f"texture-synth: -o/--output {tmp_path / 'texture'}: "
                                               "unknown file extension '' (expected .png)")


def test_check_output_file_accepts_new_and_existing_files(tmp_path):
    assert check_output_file(tmp_path / "a" / "b" / "x.PNG", (".png",)) == tmp_path / "a" / "b" / "x.PNG"
    existing = tmp_path / "x.jpg"
    existing.write_bytes(b"")
    assert check_output_file(str(existing), (".png", ".jpg")) == existing
    assert not (tmp_path / "a").exists()


def test_check_output_folder_accepts_new_and_existing_folders(tmp_path):
    assert check_output_folder(tmp_path) == tmp_path
    assert check_output_folder(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()
    with pytest.raises(CommandError, match="already exists"):
        check_output_folder(tmp_path, exist_ok=False)


def test_check_messages_name_the_argument(tmp_path):
    expected = r"^--report .*: unknown file extension '\.txt' \(expected \.png or \.jpg\)$"
    with pytest.raises(CommandError, match=expected):
        check_output_file(tmp_path / "x.txt", (".png", ".jpg"), name="--report")
    with pytest.raises(CommandError, match="^--weights .* is a folder, not a file$"):
        check_input_file(tmp_path, name="--weights")
    assert issubclass(CommandError, ValueError)
