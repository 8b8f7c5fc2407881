"""The multi-flash benchmark's cases: one material per family, hand-held captures of it for every K and seed.

A case is a family of :data:`server.synth.MATERIALS` (its first material in
:func:`server.synth.standard_benchmark_set`, whose feature sizes are scaled
to the truth's side), a number of flash photos K and a seed. Its capture is
:func:`server.synth.synth_handheld` of the truth, a square of
:data:`TRUTH_FRACTION` of the photos' long side (rounded to 16 texels)
covering :data:`SAMPLE_SIZE_M` and lying on a table (:func:`server.synth.on_table`,
:data:`TABLE_SCALE`; only the sample is scored, :func:`server.synth.sample_truth`), with the default poses, flash
offset and
phone degradations, a guide and the held-out shots; its generator is seeded
by ``(material seed, seed)``, so photo 0 (the reference and two-shot's
photo) is taken from the same place for every K.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.synth import MATERIALS, on_table, sample_truth, standard_benchmark_set, synth_handheld

SAMPLE_SIZE_M = 0.15
"""Side of the truth square (metres)."""
TRUTH_FRACTION = 0.375
"""Truth side over the photos' long side: the 0.15 m sample seen by the reference (10 degrees off the normal, 20 to
40 cm away, 26 mm) spans 0.27 to 0.54 of the long side, so a truth of 0.375 of it has about the reference's
pixel there, and a result at the reference's resolution can match the truth texel for texel; finer photo detail is
low-passed by the renderer's texel pyramid (:mod:`server.synth._perspective`)."""
TABLE_SCALE = 4
"""The sample lies on a table this many times its side (:func:`server.synth.on_table`): the photos see the
sample and the table around it, as a phone 20 to 40 cm from a swatch does."""
FAMILIES = tuple(MATERIALS)
"""The families, in the order of :data:`server.synth.MATERIALS`."""


@dataclasses.dataclass(frozen=True)
class Case:
    """One benchmark case: a family's material, K flash photos and a seed."""

    family: str
    material: str
    k: int
    seed: int

    @property
    def name(self):
        """``<material>_k<K>_s<seed>``, the case's folder name."""
        return f"{self.material}_k{self.k}_s{self.seed}"


def truth_side(photo_size):
    """Side (texels) of the truth square for photos of ``photo_size`` (width, height): a multiple of 16."""
    return max(16, int(round(TRUTH_FRACTION * max(photo_size) / 16)) * 16)


def family_materials(side=None):
    """Family -> its first :class:`server.synth.BenchmarkCase` of the standard set at (side, side) (default size
    where None: the names are the same, the feature sizes the reference ones)."""
    found = {}
    for case in (standard_benchmark_set() if side is None else standard_benchmark_set((side, side))):
        family = case.material_fn.__name__
        found.setdefault(family, case)
    return {family: found[family] for family in FAMILIES if family in found}


def cases(families=None, ks=(2, 3, 5, 9), seeds=(0, 1, 2)):
    """Every (family, K, seed) case, families outermost.

    Raises
    ------
    ValueError
        An unknown family, a K below 1 or a negative seed.
    """
    materials = family_materials()
    families = list(materials) if families is None else list(families)
    unknown = [f for f in families if f not in materials]
    if unknown:
        raise ValueError(f"unknown families {unknown}; known: {', '.join(materials)}")
    if any(int(k) < 1 for k in ks) or any(int(s) < 0 for s in seeds):
        raise ValueError(f"K must be at least 1 and seeds non-negative, got {list(ks)} and {list(seeds)}")
    return [Case(f, materials[f].name, int(k), int(s)) for f in families for k in ks for s in seeds]


def make_capture(case, photo_size):
    """The hand-held capture of ``case`` with photos of ``photo_size`` (width, height) (module notes)."""
    side = truth_side(photo_size)
    spec = family_materials(side)[case.family]
    material = spec.material_fn((side, side), rng=spec.seed, **spec.params)
    scene = on_table(material, scale=TABLE_SCALE, rng=spec.seed)
    capture = synth_handheld(scene, n_photos=case.k, rng=np.random.default_rng([spec.seed, case.seed]),
                             sample_size_m=TABLE_SCALE * SAMPLE_SIZE_M, photo_size=tuple(photo_size))
    return sample_truth(capture, side)
