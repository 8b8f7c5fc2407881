"""The thresholds of the capture checks: ``/api/v1/checks``.

The phone page checks a photo before uploading it with the same thresholds as
the server's :mod:`server.capture` checks, which have the last word. They are
served from :data:`server.capture.DEFAULT_LIMITS` (one home), in its units:
linear values (``dark_level``, ``clip_level``), area fractions, blur-effect
values and pixels. A client working on 8-bit sRGB pixels converts them: a
code ``c`` is saturated when ``srgb_to_linear(c / 255) >= clip_level`` (253 and
up for 0.98).
"""

from __future__ import annotations

import dataclasses

from flask import Blueprint

from server.capture import DEFAULT_LIMITS

bp = Blueprint("checks", __name__, url_prefix="/api/v1")


@bp.get("/checks")
def checks():
    """The input-check thresholds, as the fields of :class:`server.capture.CheckLimits`."""
    return {"limits": dataclasses.asdict(DEFAULT_LIMITS)}
