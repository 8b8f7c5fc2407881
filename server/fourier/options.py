"""What the monitor-rig method accepts: a rig session, and its options (JSON Schema).

Read by the registry (:mod:`server.methods`), the command line
(:mod:`server.fourier.command`) and the API's method list.
"""

from server.methods import BOOLEAN, Option, integer, number

INPUTS = "session"
KIND = "pixel"
DESCRIPTION = "monitor rig (a session of Fourier-pattern photos, any flat sample; Publication I)"

_STAGE_LIST = {"type": "array", "minItems": 1, "maxItems": 8,
               "items": {"type": "array", "minItems": 2, "maxItems": 2,
                         "prefixItems": [integer(1, 64, nullable=True), integer(0, 400)]}}
"""JSON Schema of a list of frequency stages ``[max |omega| or null, LM iteration budget]``."""

OPTIONS = (
    Option("coarse_size", integer(4, 4096), 32, "largest side of the coarsest pyramid level (texels)"),
    Option("stages", _STAGE_LIST, ((4, 20), (10, 20), (None, 40)), "frequency stages of the coarsest level: "
           "[max |omega| (null = all), LM iteration budget]", syntax="json"),
    Option("fine_stages", _STAGE_LIST, ((None, 60),), "frequency stages of the intermediate levels", syntax="json"),
    Option("final_stages", _STAGE_LIST, ((None, 200),), "frequency stages of the finest level", syntax="json"),
    Option("fit_kurtosis", BOOLEAN, False, "fit the lobe kurtosis per texel"),
    Option("model_error", number(0, 1), 0.02, "relative accuracy assumed for the model"),
    Option("max_saturated", number(0, 1), 0.25, "largest tolerated fraction of saturated measurements"),
)
"""Options of :func:`server.fourier.method.fit`."""

STAGES = {"solve": "Solving the rig's measurements"}
"""Stages of :func:`server.fourier.method.fit`."""
