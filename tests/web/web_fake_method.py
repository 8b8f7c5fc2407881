"""A test-only reconstruction method: constant maps, fast, with switches for delays and failures.

Registered by the web tests (``web_launch.py`` in server processes, a
monkeypatch in-process) under the names ``fake_pair`` (needs the no-flash
photo) and ``fake_flash`` (flash only).
"""

import time

import numpy as np

from server.material import SVBRDF
from server.methods import FitResult


def fit(capture, *, progress, steps=4, delay=0.0, fail=None, roughness=0.4):
    """Report ``steps`` iterations ``delay`` seconds apart, then return maps shaped like the photo.

    ``fail``: None, ``"value"`` (a bad option: ValueError) or ``"crash"`` (an unexpected RuntimeError).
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
    progress("fit", 1.0, iteration=steps)
    return FitResult(maps, info={"steps": steps})
