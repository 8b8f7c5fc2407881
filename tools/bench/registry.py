"""The methods the benchmark runs: name -> :class:`Method`, in :data:`METHODS`.

Plugging in a method: add one entry to :data:`METHODS`, a :class:`Method`
whose ``run`` takes an :class:`~tools.bench.inputs.Inputs` and returns an
``SVBRDF`` or ``(SVBRDF, info)`` (``info`` a JSON-serialisable dict),
declaring its ``kind`` ("pixel": maps aligned with the flash photo, same
size; "tile": a stationary tile of any size) and the photos it ``needs``
("flash", "noflash"). Each run happens in a fresh child process that looks the
method up here by name, so ``run`` needs no pickling.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from server.methods import KINDS
from server.oneshot import bench_run as oneshot_run
from server.twoshot import bench_run as twoshot_run

from tools.bench.baselines import best_homogeneous, flash_as_albedo, flash_crop_tile, photo_as_albedo
from tools.bench.inputs import PHOTOS

@dataclasses.dataclass(frozen=True)
class Method:
    """A registered reconstruction method (see the module docstring).

    Raises
    ------
    ValueError
        If ``kind`` is not in :data:`server.methods.KINDS` or ``needs`` is not a non-empty
        subset of :data:`~tools.bench.inputs.PHOTOS`.
    """

    run: Callable
    kind: str
    needs: tuple
    description: str

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if not self.needs or set(self.needs) - set(PHOTOS):
            raise ValueError(f"needs must be a non-empty subset of {PHOTOS}, got {self.needs!r}")


METHODS = {
    "photo-as-albedo": Method(photo_as_albedo, "pixel", ("flash", "noflash"),
                              "aligned no-flash photo, scaled to explain the flash photo, as diffuse; "
                              "specular 0.04, roughness 0.5, flat normals"),
    "flash-as-albedo": Method(flash_as_albedo, "pixel", ("flash",),
                              "flash photo divided by the flash shading as diffuse; "
                              "specular 0.04, roughness 0.5, flat normals"),
    "flash-crop-tile": Method(flash_crop_tile, "tile", ("flash",),
                              "centre crop of flash-as-albedo as the tile"),
    "best-homogeneous": Method(best_homogeneous, "pixel", ("flash",),
                               "the best single homogeneous GGX material for the flash photo (constant diffuse RGB, "
                               "F0 grey or RGB, roughness; flat normals), least squares on a 64 px copy"),
    "twoshot": Method(twoshot_run, "pixel", ("flash", "noflash"), "two-shot capture (server.twoshot), default settings"),
    "twoshot-norefine": Method(lambda inputs: twoshot_run(inputs, refine=False), "pixel", ("flash", "noflash"), "two-shot without the Heeger-Bergen refinement"),
    "twoshot-nopriors": Method(lambda inputs: twoshot_run(inputs, priors=0.0), "pixel", ("flash", "noflash"), "two-shot without priors (data term only)"),
    "twoshot-nophotometric": Method(lambda inputs: twoshot_run(inputs, photometric=False), "pixel",
                                    ("flash", "noflash"), "two-shot without the per-pixel photometric refinement"),
    "twoshot-lensflash": Method(lambda inputs: twoshot_run(inputs, flash_position="lens"), "pixel", ("flash", "noflash"),
                                "two-shot with the flash at the lens (no fitted offset)"),
    "twoshot-tile192": Method(lambda inputs: twoshot_run(inputs, tile_px=192), "pixel", ("flash", "noflash"),
                              "two-shot with the fixed 192 px tile (no scale-aware tile size)"),
    "oneshot": Method(oneshot_run, "tile", ("flash",), "one-shot capture (server.oneshot), default settings"),
    "oneshot-noprior": Method(lambda inputs: oneshot_run(inputs, prior_weight=0.0), "tile", ("flash",), "one-shot without the stationarity prior"),
    "oneshot-noprecond": Method(lambda inputs: oneshot_run(inputs, preconditioner="none"), "tile", ("flash",), "one-shot with pixel variables (no preconditioner)"),
    "oneshot-pyramid": Method(lambda inputs: oneshot_run(inputs, preconditioner="pyramid"), "tile", ("flash",), "one-shot with a Laplacian-pyramid preconditioner"),
    "oneshot-spectrum": Method(lambda inputs: oneshot_run(inputs, descriptor="spectrum"), "tile", ("flash",), "one-shot with a power-spectrum descriptor in place of VGG"),
    "oneshot-greyspec": Method(lambda inputs: oneshot_run(inputs, specular="grey"), "tile", ("flash",), "one-shot with a grey specular (no metal decision)"),
    "oneshot-tile64": Method(lambda inputs: oneshot_run(inputs, tile=64), "tile", ("flash",), "one-shot with the fixed 64 px tile (no scale from the photo)"),
    "oneshot-nocolour": Method(lambda inputs: oneshot_run(inputs, colour_weight=0.0), "tile", ("flash",), "one-shot without the colour-distribution and low-frequency terms"),
}
"""The registry: method name -> :class:`Method`. Later methods add one line each."""
