"""The multi-flash benchmark: hand-held captures of every material family, reconstructed and scored.

Run ``python -m tools.bench.multiflash --help`` from the repository root.
Outputs, in ``-o`` (default ``bench_out/multiflash/``): ``multiflash.json``,
``multiflash.md``, ``contact_sheet.png`` (:mod:`.report`) and every case's
capture folder under ``captures/``.

One module per concern:

- :mod:`.cases` -- the cases (one material per family, K, seed) and their captures
  (:func:`server.synth.synth_handheld`);
- :mod:`.mapping` -- a result's maps on the truth grid through its reported homographies, and the registration figures;
- :mod:`.scoring` -- the figures under the held-out lights (LPIPS, relative RMSE full and low-pass) and of the maps;
- :mod:`.trivial` -- the truth-rectified photos, the mean photo as albedo and the best homogeneous material;
- :mod:`.oracle` -- the truth reported as a method would report it, the scoring's check;
- :mod:`.runner` -- :func:`run_multiflash`, the whole run (the method and two-shot in child processes);
- :mod:`.report` -- the JSON, the markdown tables and the contact sheet;
- :mod:`.cli` -- the command line.
"""

from tools.bench.multiflash.cases import FAMILIES, Case, cases, make_capture, truth_side
from tools.bench.multiflash.cli import build_parser, main
from tools.bench.multiflash.mapping import in_plane_rotation, onto_truth, registration_figures, truth_to_result
from tools.bench.multiflash.oracle import oracle_grid, oracle_result
from tools.bench.multiflash.report import SheetRow, contact_sheet, markdown, sheet_tiles, write_report
from tools.bench.multiflash.runner import METHOD, ORACLE, TRIVIAL, run_case, run_multiflash
from tools.bench.multiflash.scoring import FIGURES, score
from tools.bench.multiflash.trivial import best_homogeneous, mean_photo, rectify

__all__ = [
    "FAMILIES", "FIGURES", "METHOD", "ORACLE", "TRIVIAL", "Case", "SheetRow", "best_homogeneous", "build_parser",
    "cases", "contact_sheet", "in_plane_rotation", "make_capture", "main", "markdown", "mean_photo", "onto_truth",
    "oracle_grid", "oracle_result", "rectify", "registration_figures", "run_case", "run_multiflash", "score",
    "sheet_tiles", "truth_side", "truth_to_result", "write_report",
]
