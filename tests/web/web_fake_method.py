"""A test-only reconstruction method: constant maps, fast, with switches for delays and failures.

Registered by the web tests (``web_launch.py`` in server processes, a
monkeypatch in-process) under the names ``fake_pair`` (needs the no-flash
photo), ``fake_flash`` (flash only) and ``fake_multi`` (one to three flash
photos); :mod:`web_fake_multiflash` adds the coverage picture.
"""

import time

import numpy as np

from server.material import SVBRDF
from server.methods import FitResult


def fit(capture, *, progress, steps=4, delay=0.0, fail=None, roughness=0.4, coverage=False):
    """Report ``steps`` iterations ``delay`` seconds apart, then return maps shaped like the photo.

    ``fail``: None, ``"value"`` (a bad option: ValueError) or ``"crash"`` (an unexpected RuntimeError).
    ``coverage``: also the extra image ``coverage`` (written as ``coverage.png``): a grey level that
    rises with the number of flash photos, brighter towards each photo's place in the series.
    """
    flash = capture.photo
    if not 0 <= roughness <= 1:
        raise ValueError(f"roughness must be in [0, 1], got {roughness}")
    for i in range(steps):
        progress("fit", i / steps, iteration=i, loss=1.0 / (i + 1))
        time.sleep(delay)
    if fail == "value":
        raise ValueError("the fake method refuses this option")
    if fail == "crash":
        raise RuntimeError("simulated bug")
    diffuse = np.clip(flash.linear.astype(np.float32) * 0.8, 0.0, 1.0)
    maps = SVBRDF.constant((flash.height, flash.width), diffuse=0.5, specular=0.04, roughness=roughness)
    maps.diffuse[...] = diffuse
    extra = {"coverage": _coverage(flash.height, flash.width, len(capture.flash))} if coverage else {}
    progress("fit", 1.0, iteration=steps)
    return FitResult(maps, extra_images=extra, info={"steps": steps})


def _coverage(rows, cols, count):
    """(rows, cols, 3) in [0, 1]: ``count`` / 12 in the middle, brighter towards the left edge."""
    ramp = np.linspace(1.0, 0.5, cols, dtype=np.float32)[None, :, None]
    return np.broadcast_to(ramp * min(count, 12) / 12, (rows, cols, 3)).copy()
