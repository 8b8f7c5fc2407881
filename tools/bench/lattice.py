"""Benchmark of :func:`server.capture.measure_lattice` on a seeded set of synthetic flash photos.

Run ``python -m tools.bench.lattice [--out bench_out/lattice] [--seed 0]``:
it writes ``lattice.json`` (every case) and ``lattice.md`` (the summary) to
``--out``.

The set, generated in code: periodic textures (square, rectangular,
hexagonal, running bond, fish scale; discs, tiles with grout, bricks, scales,
two colours per cell), their shortest lattice vector 1/12 to 1/3 of the
short side, at 0 and 27 degrees, and the diffuse maps of ``server.synth``'s
ceramic tiles (grid, running bond) and mosaic; flash photos of
``server.synth`` mosaics (fish scales, square tesserae; three materials, the
gold foil's glint changing across the frame) rendered by
:func:`server.synth.synth_capture`, whose material lattice (the whole
appearance's period, not the finer one of the tesserae's shape) is the
truth; and stochastic ones that have no lattice (filtered noise of four
correlation lengths, terrazzo-like Voronoi chips, concrete-like noise with
pores, wood-like grain, and ``server.synth``'s leather, wood, paint and
bumpy plastic). Every case but the rendered flash photos is photographed
the same way: a mild perspective (2-4 % scale change across the frame), a
flash fall-off with a clipped highlight, noise, sRGB 8-bit JPEG at quality
75-90. Every case is measured on :func:`server.capture.scale_structure`
with the clipped highlight and its halo left out
(:func:`server.capture.clear_of_highlight`). The true lattice is the one at
the frame's centre (the perspective is about it). A periodic case passes
when the measured lattice equals the truth (each reduced basis vector of
one is within 5 % of its length of a small combination of the other's,
both ways); a stochastic one when no lattice is reported.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import cv2
import numpy as np
from scipy.spatial import cKDTree

from server.capture import clear_of_highlight, linear_to_srgb, measure_lattice, reduce_basis, scale_structure, srgb_to_linear

__all__ = ["SHAPE", "TOLERANCE", "LatticeCase", "lattice_cases", "render_case", "same_lattice", "run_case",
           "run_lattice_bench", "main"]

SHAPE = (384, 512)
"""(rows, cols) of every photo."""
TOLERANCE = 0.05
"""Relative error of a basis vector that still passes."""
PROCEDURAL = ("square_discs", "square_tiles", "rect_tiles", "hex_discs", "running_bond", "fish_scale")
SYNTH_PERIODIC = ("synth_ceramic_grid", "synth_ceramic_bond", "synth_mosaic_scales")
"""The diffuse maps of ``server.synth.materials``' periodic materials (axis-aligned)."""
FLASH_PERIODIC = ("flash_mosaic_scales", "flash_mosaic_squares")
"""Flash photos of ``server.synth``'s mosaic rendered by ``synth_capture`` (axis-aligned)."""
FLASH_PERIODS_PX = (64.0, 96.0)
PERIODIC = PROCEDURAL + SYNTH_PERIODIC + FLASH_PERIODIC
SYNTH_STOCHASTIC = ("synth_leather", "synth_wood_grain", "synth_paint", "synth_bumpy_plastic")
STOCHASTIC = ("filtered_noise", "terrazzo", "concrete", "wood") + SYNTH_STOCHASTIC
CELL_FRACTIONS = (1 / 12, 1 / 8, 1 / 5, 1 / 3)
ANGLES_DEG = (0.0, 27.0)


@dataclasses.dataclass(frozen=True)
class LatticeCase:
    """One photo of the set: ``family`` (one of PERIODIC or STOCHASTIC), its size and angle, its seed."""

    family: str
    cell_px: float
    angle_deg: float
    seed: int

    @property
    def name(self):
        return f"{self.family}_{self.cell_px:.0f}px_{self.angle_deg:.0f}deg_s{self.seed}"

    @property
    def periodic(self):
        return self.family in PERIODIC


def lattice_cases(seed=0):
    """The benchmark set, seeded by ``seed``: 58 periodic cases and 20 stochastic ones.

    48 procedural periodic cases (6 families, 4 sizes, 2 angles), 6 of the
    synthetic materials (3 families, 2 sizes, 0 degrees), 4 rendered flash
    photos (2 families, 2 periods, 0 degrees), 16 procedural
    stochastic cases (4 families, 4 feature sizes) and 4 synthetic
    stochastic materials.
    """
    short = min(SHAPE)
    cases = [LatticeCase(family, short * fraction, angle, seed + k)
             for k, (family, fraction, angle) in enumerate(
                 (f, c, a) for f in PROCEDURAL for c in CELL_FRACTIONS for a in ANGLES_DEG)]
    cases += [LatticeCase(family, size, 0.0, seed + 60 + k)
              for k, (family, size) in enumerate((f, n) for f in SYNTH_PERIODIC for n in (40.0, 72.0))]
    cases += [LatticeCase(family, size, 0.0, seed + 80 + k)
              for k, (family, size) in enumerate((f, n) for f in FLASH_PERIODIC for n in FLASH_PERIODS_PX)]
    lengths = (3.0, 8.0, 16.0, 30.0)
    cases += [LatticeCase(family, length, 0.0, seed + 100 + k)
              for k, (family, length) in enumerate((f, n) for f in STOCHASTIC[:4] for n in lengths)]
    cases += [LatticeCase(family, 0.0, 0.0, seed + 200 + k) for k, family in enumerate(SYNTH_STOCHASTIC)]
    return cases


def _synth_albedo(family, size, rng):
    """The diffuse map of a ``server.synth`` material and its lattice basis (None for a stochastic one)."""
    from server.synth import materials

    seed = int(rng.integers(2 ** 31))
    if family == "synth_ceramic_grid":
        material, basis = materials.ceramic_tiles(SHAPE, rng=seed, feature_px=size), [[size, 0], [0, size]]
    elif family == "synth_ceramic_bond":
        material = materials.ceramic_tiles(SHAPE, rng=seed, feature_px=size, bond="running")
        basis = [[size, 0], [size / 2, size]]
    elif family == "synth_mosaic_scales":
        material, basis = materials.periodic_mosaic(SHAPE, rng=seed, period_px=size), [[size, 0], [0, size]]
    else:
        material, basis = getattr(materials, family[len("synth_"):])(SHAPE, rng=seed), None
    return np.asarray(material.diffuse, np.float32), None if basis is None else reduce_basis(basis)


def _flash_mosaic(family, period_px, seed):
    """A flash photo (linear RGB, :data:`SHAPE`) of a ``server.synth`` mosaic, by ``synth_capture``; its lattice basis.

    Three materials (teal card, gold foil, grey card), the default layout:
    the appearance repeats every ``period_px`` along rows and columns, the
    tesserae's shape at a half or a quarter of it.
    """
    from server.synth import materials, synth_capture

    if family == "flash_mosaic_scales":
        params = {"pattern": "scales", "relief": 3.0, "bevel_px": 3.0, "anisotropy": (0.0, 0.4, 0.0)}
    else:
        params = {"pattern": "squares", "relief": 3.0, "bevel_px": 2.0, "grout_px": 3.0}
    material = materials.periodic_mosaic(SHAPE, rng=seed, period_px=period_px, **params)
    flash = np.asarray(synth_capture(material, rng=seed, n_heldout=0).flash, np.float32)
    return flash, reduce_basis([[period_px, 0.0], [0.0, period_px]])


def _unit_basis(family):
    """Basis (rows: vectors (x, y)) of a family's lattice with the shortest vector of length 1."""
    bases = {"square_discs": [[1, 0], [0, 1]], "square_tiles": [[1, 0], [0, 1]], "rect_tiles": [[1.5, 0], [0, 1]],
             "hex_discs": [[1, 0], [0.5, np.sqrt(3) / 2]], "running_bond": [[3, 0], [1.5, 1]],
             "fish_scale": [[1, 0], [0.5, 0.6]]}
    basis = np.array(bases[family], np.float64)
    return basis / np.hypot(*reduce_basis(basis)[0])


def _smooth_step(edge, width, x):
    return np.clip(0.5 + (x - edge) / width, 0.0, 1.0)


def _periodic_albedo(family, basis, x, y, rng):
    """Linear RGB albedo at texture coordinates (x, y) (pixels) of a lattice with this basis."""
    coeffs = np.linalg.solve(basis.T, np.stack([x.ravel(), y.ravel()]))
    frac = (coeffs - np.floor(coeffs)).reshape(2, *x.shape)
    s = np.hypot(*reduce_basis(basis)[0])
    colours = rng.uniform(0.1, 0.8, (3, 3))
    # offset to the nearest lattice point, among the four corners of the cell
    corners = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float64)
    offsets = (frac[None] - corners[:, :, None, None]).transpose(0, 2, 3, 1) @ basis
    d = np.min(np.hypot(offsets[..., 0], offsets[..., 1]), axis=0)
    if family in ("square_discs", "hex_discs"):
        disc = _smooth_step(0.3 * s, 1.5, d)
        mid = np.hypot(*np.moveaxis(np.moveaxis(frac - 0.5, 0, -1) @ basis, -1, 0))
        dot = _smooth_step(0.08 * s, 1.5, mid)
        a = colours[0] * (1 - disc)[..., None] + colours[1] * disc[..., None]
        return a * dot[..., None] + colours[2] * (1 - dot)[..., None]
    if family in ("square_tiles", "rect_tiles"):
        grout_px = max(1.5, 0.06 * s)
        lengths = np.hypot(*basis.T)
        edge = np.minimum.reduce([frac[0] * lengths[0], (1 - frac[0]) * lengths[0],
                                  frac[1] * lengths[1], (1 - frac[1]) * lengths[1]])
        tile = _smooth_step(grout_px, 1.5, edge)
        mottle = 0.85 + 0.15 * np.sin(2 * np.pi * frac[0] + 1.0) * np.cos(2 * np.pi * frac[1])
        a = colours[0] * (tile * mottle)[..., None] + 0.3 * colours[1] * (1 - tile)[..., None]
        return a
    if family == "running_bond":
        width, height = basis[0, 0], basis[1, 1]
        yy = frac[1] * height
        u = np.mod((coeffs[0].reshape(x.shape) + 0.5 * frac[1]) * width, width)
        edge = np.minimum.reduce([u, width - u, yy, height - yy])
        brick = _smooth_step(max(1.5, 0.07 * height), 1.5, edge)
        shade = 0.8 + 0.2 * np.cos(2 * np.pi * u / width)
        return colours[0] * (brick * shade)[..., None] + colours[1] * 0.4 * (1 - brick)[..., None]
    # fish scale: rings of the distance to the nearest lattice point, a dark rim
    rim = 1 - np.exp(-((d - 0.5 * s) / (0.06 * s)) ** 2)
    body = 0.6 + 0.4 * np.cos(np.pi * d / (0.6 * s))
    return colours[0] * (body * rim)[..., None] + colours[1] * 0.2 * (1 - rim)[..., None]


def _stochastic_albedo(family, length, shape, rng):
    """Linear RGB albedo of a texture with no lattice; ``length`` its feature size (pixels)."""
    rows, cols = shape

    def noise(sigma, sigma_y=None):
        field = cv2.GaussianBlur(rng.normal(size=shape).astype(np.float32), (0, 0), sigma, sigmaY=sigma_y or sigma)
        return (field - field.mean()) / (field.std() + 1e-12)

    tint = rng.uniform(0.2, 0.7, 3)
    if family == "filtered_noise":
        return tint * np.clip(1 + 0.35 * noise(length), 0.05, None)[..., None]
    if family == "terrazzo":
        n = int(rows * cols / length ** 2)
        points = rng.uniform(0, 1, (n, 2)) * [cols, rows]
        yy, xx = np.mgrid[0:rows, 0:cols]
        dist, index = cKDTree(points).query(np.stack([xx.ravel(), yy.ravel()], 1), k=2)
        chips = rng.uniform(0.05, 0.9, (n, 3))[index[:, 0]].reshape(rows, cols, 3)
        border = _smooth_step(1.0, 1.0, (dist[:, 1] - dist[:, 0]).reshape(rows, cols))
        matrix = np.clip(0.5 + 0.1 * noise(1.5), 0, 1)[..., None] * tint
        return chips * border[..., None] + matrix * (1 - border[..., None])
    if family == "concrete":
        grey = 0.45 + 0.12 * noise(length) + 0.06 * noise(length / 4 + 0.5) + 0.03 * noise(0.8)
        pores = cv2.GaussianBlur((rng.uniform(size=shape) < 0.6 / length ** 2).astype(np.float32), (0, 0),
                                 0.3 * length + 0.5)
        grey = grey * (1 - np.clip(pores / (pores.max() + 1e-12) * 3, 0, 0.9))
        return np.clip(grey, 0.02, 1)[..., None] * (0.6 + 0.4 * tint)
    # wood: grain stretched along a random direction, rings of irregular spacing
    angle = rng.uniform(0, 180)
    yy, xx = np.mgrid[0:rows, 0:cols].astype(np.float32)
    across = -np.sin(np.radians(angle)) * xx + np.cos(np.radians(angle)) * yy
    warped = across + 3 * length * noise(6 * length)
    phase = np.cumsum(rng.uniform(0.5, 1.5, 400))
    rings = np.interp(warped, np.arange(-200, 200) * length, phase)
    grain = noise(length / 4)
    grain = cv2.warpAffine(grain, cv2.getRotationMatrix2D((cols / 2, rows / 2), -angle, 1.0), (cols, rows),
                           borderMode=cv2.BORDER_REFLECT)
    grain = cv2.GaussianBlur(grain, (0, 0), 0.5)
    value = 0.45 + 0.12 * np.cos(2 * np.pi * rings) + 0.05 * grain
    return np.clip(value, 0.02, 1)[..., None] * np.array([0.75, 0.5, 0.3])


def _photograph(albedo, rng):
    """A flash photo of ``albedo`` (linear RGB, the frame's size): perspective, fall-off, highlight, noise, JPEG."""
    rows, cols = albedo.shape[:2]
    strength = rng.uniform(0.02, 0.04)
    g, h = strength / cols * np.cos(rng.uniform(0, 2 * np.pi)), strength / rows * np.sin(rng.uniform(0, 2 * np.pi))
    centre = np.array([[1, 0, (cols - 1) / 2], [0, 1, (rows - 1) / 2], [0, 0, 1]])
    homography = centre @ np.array([[1, 0, 0], [0, 1, 0], [g, h, 1]]) @ np.linalg.inv(centre)
    warped = cv2.warpPerspective(albedo.astype(np.float32), homography, (cols, rows), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REFLECT)
    yy, xx = np.mgrid[0:rows, 0:cols]
    cy, cx = rows / 2 + rng.uniform(-0.1, 0.1) * rows, cols / 2 + rng.uniform(-0.1, 0.1) * cols
    r2 = ((yy - cy) ** 2 + (xx - cx) ** 2) / (0.8 * max(rows, cols)) ** 2
    falloff = (1 + r2) ** -1.5
    highlight = 1.2 * np.exp(-0.5 * ((yy - cy) ** 2 + (xx - cx) ** 2) / (0.04 * max(rows, cols)) ** 2)
    linear = warped * (1.3 * falloff)[..., None] + highlight[..., None]
    linear = np.clip(linear + rng.normal(0, 0.01, linear.shape), 0, 1)
    encoded = np.round(linear_to_srgb(linear.astype(np.float32)) * 255).astype(np.uint8)
    quality = int(rng.integers(75, 91))
    ok, jpeg = cv2.imencode(".jpg", encoded[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    decoded = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)[..., ::-1]
    return srgb_to_linear(decoded.astype(np.float32) / 255.0)


def render_case(case):
    """The photo (linear RGB, :data:`SHAPE`) of ``case`` and its true reduced basis at the centre (None if stochastic)."""
    rng = np.random.default_rng(case.seed)
    rows, cols = SHAPE
    if case.family.startswith("flash_"):
        return _flash_mosaic(case.family, case.cell_px, case.seed)
    if case.family.startswith("synth_"):
        albedo, truth = _synth_albedo(case.family, case.cell_px, rng)
        return _photograph(albedo, rng), truth
    if not case.periodic:
        return _photograph(_stochastic_albedo(case.family, case.cell_px, SHAPE, rng), rng), None
    theta = np.radians(case.angle_deg)
    rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    basis = _unit_basis(case.family) * case.cell_px
    truth = reduce_basis(basis @ rotation.T)
    factor = 2                                              # rendered at twice the size, area-averaged down
    yy, xx = np.mgrid[0:rows * factor, 0:cols * factor].astype(np.float64)
    px, py = (xx + 0.5) / factor - cols / 2, (yy + 0.5) / factor - rows / 2
    tx = np.cos(theta) * px + np.sin(theta) * py + rng.uniform(0, case.cell_px)
    ty = -np.sin(theta) * px + np.cos(theta) * py + rng.uniform(0, case.cell_px)
    albedo = _periodic_albedo(case.family, basis, tx, ty, rng)
    albedo = cv2.resize(albedo.astype(np.float32), (cols, rows), interpolation=cv2.INTER_AREA)
    return _photograph(albedo, rng), truth


def _combinations(basis):
    i, j = np.mgrid[-2:3, -2:3]
    return np.stack([i.ravel(), j.ravel()], 1) @ basis


def same_lattice(measured, truth, tolerance=TOLERANCE):
    """Whether two bases span the same lattice, within ``tolerance``: (bool, worst relative error).

    Each reduced vector of either is compared with the nearest small
    combination (coefficients up to 2) of the other's.
    """
    measured, truth = reduce_basis(measured), reduce_basis(truth)
    errors = []
    for a, b in ((truth, measured), (measured, truth)):
        points = _combinations(b)
        for vector in a:
            errors.append(np.min(np.hypot(*(points - vector).T)) / np.hypot(*vector))
    worst = float(max(errors))
    return worst <= tolerance, worst


def run_case(case):
    """Measure one case: a JSON-ready dict with the truth, the measurement, the error, whether it passed, the time."""
    image, truth = render_case(case)
    valid = clear_of_highlight(image)
    structure = scale_structure(image)
    start = time.perf_counter()
    lattice = measure_lattice(structure, valid)
    seconds = time.perf_counter() - start
    result = {"name": case.name, "family": case.family, "periodic": case.periodic, "cell_px": case.cell_px,
              "angle_deg": case.angle_deg, "seed": case.seed, "seconds": seconds,
              "truth_px": None if truth is None else truth.tolist(),
              "lattice": None if lattice is None else {**lattice.as_dict(), "noise_floor": lattice.noise_floor}}
    if truth is None:
        result.update(passed=lattice is None, error=None)
    elif lattice is None:
        result.update(passed=False, error=None)
    else:
        passed, error = same_lattice(lattice.basis_px, truth)
        result.update(passed=bool(passed), error=error)
    return result


def _markdown(results):
    periodic = [r for r in results if r["periodic"]]
    stochastic = [r for r in results if not r["periodic"]]
    lines = ["# measure_lattice benchmark", "",
             f"{len(results)} cases, {SHAPE[1]} x {SHAPE[0]} px; tolerance {TOLERANCE:.0%} per basis vector.", "",
             f"- periodic found within tolerance: {sum(r['passed'] for r in periodic)} / {len(periodic)} "
             f"({np.mean([r['passed'] for r in periodic]):.0%})",
             f"- false lattices on stochastic cases: {sum(not r['passed'] for r in stochastic)} / {len(stochastic)}",
             f"- median time of measure_lattice: {1000 * np.median([r['seconds'] for r in results]):.0f} ms", "",
             "| family | cases | passed | missed (None) | wrong lattice |", "|---|---|---|---|---|"]
    for family in PERIODIC + STOCHASTIC:
        group = [r for r in results if r["family"] == family]
        if group:
            missed = sum(r["periodic"] and r["lattice"] is None for r in group)
            wrong = sum((not r["passed"]) and r["lattice"] is not None for r in group)
            lines.append(f"| {family} | {len(group)} | {sum(r['passed'] for r in group)} | {missed} | {wrong} |")
    lines += ["", "| case | passed | worst error | strength | noise floor |", "|---|---|---|---|---|"]
    for r in results:
        error = "" if r["error"] is None else f"{r['error']:.3f}"
        strength = "" if r["lattice"] is None else f"{r['lattice']['strength']:.2f}"
        floor = "" if r["lattice"] is None else f"{r['lattice']['noise_floor']:.3f}"
        lines.append(f"| {r['name']} | {'yes' if r['passed'] else 'no'} | {error} | {strength} | {floor} |")
    return "\n".join(lines) + "\n"


def run_lattice_bench(out, seed=0):
    """Run every case of :func:`lattice_cases`, write ``lattice.json`` and ``lattice.md`` to ``out``; the results."""
    results = [run_case(case) for case in lattice_cases(seed)]
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "lattice.json").write_text(json.dumps({"shape": SHAPE, "tolerance": TOLERANCE, "seed": seed,
                                                  "cases": results}, indent=1))
    (out / "lattice.md").write_text(_markdown(results))
    return results


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m tools.bench.lattice", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench_out/lattice", help="output folder (default bench_out/lattice)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the set (default 0)")
    args = parser.parse_args(argv)
    results = run_lattice_bench(args.out, args.seed)
    sys.stdout.write(_markdown(results).split("\n\n| case")[0] + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
