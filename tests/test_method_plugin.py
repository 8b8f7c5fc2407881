"""A method added from outside the product: a throwaway package and an entry point, no product file changed.

The package lives in a temporary folder with a ``.dist-info`` beside it that
declares it in the ``svbrdf.methods`` entry-point group, as an installed
distribution would. The registry then lists it in ``GET /api/v1/methods``,
``svbrdf throwaway --help`` shows its generated options, and the benchmark
runs it through the product's pipeline in its own process.
"""

import json
import textwrap
from pathlib import Path

import pytest

from server.methods import METHODS

OPTIONS = '''
from server.methods import Option, PhotoNeeds, number

INPUTS = "photos"
PHOTOS = PhotoNeeds(flash_min=1, flash_max=3, guide="optional")
KIND = "pixel"
DESCRIPTION = "throwaway: constant maps shaped like the first flash photo"
OPTIONS = (Option("roughness", number(0, 1), 0.5, "roughness of the constant maps"),)
STAGES = {"fit": "Making constant maps"}
'''

METHOD = '''
from server.material import SVBRDF
from server.methods import FitResult


def fit(capture, *, progress=None, roughness=0.5):
    if progress is not None:
        progress("fit", 0.5)
    photo = capture.photo
    maps = SVBRDF.constant((photo.height, photo.width), diffuse=0.4, specular=0.04, roughness=roughness)
    cameras = None if capture.geometry is None else [list(p.camera_m) for p in capture.geometry.photos]
    return FitResult(maps, info={"flash_photos": len(capture.flash), "guide": capture.guide is not None,
                                 "cameras": cameras})
'''

COMMAND = '''
from server.command_line import photo_method_command


def _summary(result, written, output):
    return f"{len(written)} files in {output}"


register = photo_method_command("throwaway", help="constant maps (a throwaway method)",
                                description="A method from a temporary package.", summary=_summary)
'''


@pytest.fixture
def throwaway(tmp_path_factory, monkeypatch):
    """The throwaway package and its entry point on ``sys.path``; the registry read again before and after."""
    root = tmp_path_factory.mktemp("plugin")
    package = root / "throwaway_method"
    package.mkdir()
    (package / "__init__.py").write_text('"""A throwaway reconstruction method."""\n')
    for name, text in (("options", OPTIONS), ("method", METHOD), ("command", COMMAND)):
        (package / f"{name}.py").write_text(textwrap.dedent(text).lstrip())
    info = root / "throwaway_method-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: throwaway-method\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[svbrdf.methods]\nthrowaway = throwaway_method\n")
    monkeypatch.syspath_prepend(str(root))
    METHODS.refresh()
    yield root
    monkeypatch.undo()
    METHODS.refresh()


def test_the_registry_reads_the_packages_options(throwaway):
    spec = METHODS["throwaway"]
    assert spec.module == "throwaway_method.method" and spec.command == "throwaway_method.command"
    assert spec.photos.as_dict() == {"flash": {"min": 1, "max": 3}, "guide": "optional"}
    assert spec.defaults() == {"roughness": 0.5} and spec.stage_label("fit") == "Making constant maps"


def test_the_api_lists_it(throwaway, tmp_path):
    from server.web import create_app

    app = create_app({"DATA_DIR": str(tmp_path / "data"), "BACKGROUND": False})
    methods = {m["name"]: m for m in app.test_client().get("/api/v1/methods").get_json()["methods"]}
    entry = methods["throwaway"]
    assert entry["photos"] == {"flash": {"min": 1, "max": 3}, "guide": "optional"} and "unavailable" not in entry
    assert entry["options"]["properties"]["roughness"]["default"] == 0.5
    app.extensions["svbrdf.jobs"].close()


def test_the_command_line_has_its_verb(throwaway, capsys):
    from server.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["throwaway", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert "--roughness" in text and "--guide" in text and "flash [flash ...]" in text


def test_the_command_line_runs_it_on_several_photos(throwaway, tmp_path, capsys):
    from server.cli import main
    from server.synth import MATERIALS, synth_capture, write_capture

    capture = synth_capture(MATERIALS["leather"]((384, 512), rng=1), rng=1, n_heldout=0)
    folder = Path(write_capture(capture, tmp_path / "capture"))
    flash = [str(next(folder.glob("flash.*")))]
    assert main(["throwaway", *flash, *flash, "-o", str(tmp_path / "out"), "--roughness", "0.3",
                 "--no-progress"]) == 0
    manifest = json.loads((tmp_path / "out" / "svbrdf.json").read_text())
    assert manifest["method"]["name"] == "throwaway" and manifest["method"]["flash_photos"] == 2
    assert len(manifest["capture"]["flash"]) == 2
    assert main(["throwaway", *flash * 4, "-o", str(tmp_path / "more")]) == 2
    assert "takes 1 to 3 flash photos (and optionally a no-flash photo); got 4 flash photos" in capsys.readouterr().err
    shots = tmp_path / "shots"
    shots.mkdir()
    for name in ("b.JPG", "a.jpg", "notes.txt"):
        (shots / name).write_bytes(Path(flash[0]).read_bytes())
    assert main(["throwaway", str(shots), "-o", str(tmp_path / "folder"), "--no-progress"]) == 0
    names = [photo["name"] for photo in json.loads((tmp_path / "folder" / "svbrdf.json").read_text())["capture"]["flash"]]
    assert [Path(name).name for name in names] == ["a.jpg", "b.JPG"]      # every photo, in name order
    geometry = {"photos": [{"file": name, "camera_m": [0.05 * i, 0, 0.3], "light_m": [0.05 * i, 0.01, 0.3]}
                           for i, name in enumerate(("b.JPG", "a.jpg"))]}
    (shots / "capture.json").write_text(json.dumps(geometry))
    assert main(["throwaway", str(shots), "-o", str(tmp_path / "known"), "--no-progress"]) == 0
    manifest = json.loads((tmp_path / "known" / "svbrdf.json").read_text())
    assert manifest["method"]["cameras"] == [[0.05, 0, 0.3], [0, 0, 0.3]]      # matched to a.jpg, b.JPG by name
    (shots / "capture.json").write_text(json.dumps({"photos": geometry["photos"][:1]}))
    assert main(["throwaway", str(shots), "-o", str(tmp_path / "bad")]) == 2
    assert "capture.json does not list a.jpg" in capsys.readouterr().err and not (tmp_path / "bad").exists()
    (tmp_path / "empty").mkdir()
    assert main(["throwaway", str(tmp_path / "empty"), "-o", str(tmp_path / "none")]) == 2
    assert "holds no photo" in capsys.readouterr().err


def test_the_benchmark_runs_it_through_the_pipeline(throwaway, tmp_path):
    import tools.bench as bench

    report = bench.run_bench(tmp_path, methods=["throwaway"], materials=["plastic_red"], size=(384, 512),
                             real_dir=None, progress=False)
    (run,) = report["runs"]
    assert run["status"] == "ok", run.get("traceback")
    assert run["method"] == "throwaway" and run["info"]["flash_photos"] == 1 and run["info"]["guide"] is True
    assert report["methods"]["throwaway"]["photos"]["guide"] == "optional"
    assert "relighting" in run["metrics"]
