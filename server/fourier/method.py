"""The monitor rig as a reconstruction method of :mod:`server.methods`.

:func:`load_session` reads and checks a session (a session folder, or
measurements with their rig) the way the solver will; :func:`fit` checks the
options against the method's schema and solves it (:func:`server.fourier.solve`),
which returns a :class:`server.methods.FitResult` like every other method: the
maps, the confidence map (and the kurtosis map when it was fitted) as extra
images, and the solver's report as ``info``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from server.methods import METHODS

from .data import Measurements, check_saturation
from .rig import Rig
from .session import read_session
from .solve import solve

__all__ = ["Session", "load_session", "fit"]


@dataclasses.dataclass(frozen=True)
class Session:
    """Rectified rig measurements with the rig that took them.

    Attributes
    ----------
    measurements : Measurements
    rig : Rig
    name : str
        Where it came from (a folder or file name), for the manifest.
    """

    measurements: Measurements
    rig: Rig
    name: str = "session"

    def record(self):
        """The manifest's ``capture`` entry: the rig and the session's size."""
        meas = self.measurements
        return {"rig": self.rig.to_dict(),
                "session": {"name": self.name, "texels": list(meas.shape), "frequencies": len(meas.frequencies)}}


def load_session(source, *, max_saturated=None, max_texels=None, max_pixels=None):
    """Read a rig session and check it the way the solver will.

    Parameters
    ----------
    source : str, Path or Session
        A session folder (``session.json`` and ``photos/``,
        :func:`server.fourier.session.read_session`), or a :class:`Session`.
    max_saturated : float, optional
        Largest tolerated fraction of saturated measurements (default: the
        ``max_saturated`` option's default).
    max_texels, max_pixels : int, optional
        Limits of :func:`server.fourier.session.read_session`.

    Returns
    -------
    session : Session
    warnings : list of dict
        ``{"code", "severity", "message"}``: saturated measurements that will be ignored.

    Raises
    ------
    server.fourier.RigDataError
        Whatever makes the session unusable, with its ``code``.
    """
    if isinstance(source, Session):
        session = source
    else:
        meas, rig = read_session(source, max_texels=max_texels, max_pixels=max_pixels)
        session = Session(meas, rig, Path(source).name)
    if max_saturated is None:
        max_saturated = METHODS["fourier"].option("max_saturated").default
    fraction = check_saturation(session.measurements, max_fraction=max_saturated)
    warnings = []
    if fraction > 0:
        warnings.append({"code": "saturated_measurements", "severity": "warning",
                         "message": f"{100 * fraction:.1f}% of the measurements come from saturated photos and "
                                    "are ignored; a shorter exposure keeps them"})
    return session, warnings


def fit(session, *, progress=None, priors=None, chunk=4096, **options):
    """Solve a rig session (the ``fourier`` method).

    Parameters
    ----------
    session : Session
        From :func:`load_session`.
    progress : callable, optional
        ``progress(stage, fraction, message=...)`` with stage ``"solve"``
        after every LM iteration; ``fraction`` in [0, 1].
    priors : server.fourier.Priors, optional
        Prior weights (not a user option: no JSON form).
    chunk : int
        Texels per vectorised Jacobian block (memory, not a user option).
    **options
        :data:`server.fourier.options.OPTIONS`.

    Returns
    -------
    server.methods.FitResult
        What :func:`server.fourier.solve` returns.

    Raises
    ------
    server.methods.OptionError
        Bad options.
    server.fourier.RigDataError
        Missing DC, too many saturated measurements.
    """
    if not isinstance(session, Session):
        raise ValueError(f"session must be a server.fourier.Session, got {type(session).__name__}")
    settings = METHODS["fourier"].resolve(options)
    report = progress or (lambda stage, fraction, **details: None)
    return solve(session.measurements, session.rig, priors=priors, chunk=chunk,
                 progress=lambda fraction, text: report("solve", fraction, message=text), **settings)
