"""Rectified rig measurements: the solver's input, with its checks and file format.

Conventions, stated once here:

- ``z[row, col, j, k]`` is the complex measurement of texel (row, col) under
  frequency ``frequencies[j]`` in colour channel k: the four part photos
  recombined, :math:`z = (I_1 - I_2) - i (I_3 - I_4)` (see
  :mod:`server.fourier.patterns`), i.e. a sample of the continuous Fourier
  transform of the projected BRDF slice (:mod:`server.fourier`).
- ``sigma[row, col, k]``: standard deviation of the noise of Re z and of Im z
  (each), the same for every frequency (the part photos' noise); None means 1.
- ``valid[row, col, j]``: False where a part photo was saturated (or is
  otherwise unusable); the solver ignores those measurements.
- ``points``: world positions of the texels (:func:`server.fourier.rig.sample_points`).

A dataset is stored as one ``.npz`` file with these arrays (:meth:`Measurements.save`).
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np


class RigDataError(ValueError):
    """Unusable rig input; ``code`` names the problem (``missing_frequencies``,
    ``saturated``, ``bad_array``, ``missing_file``, ``calibration``, ...)."""

    def __init__(self, code, message):
        super().__init__(message)
        self.code = code
        self.message = message

    def as_dict(self):
        return {"code": self.code, "message": self.message}


@dataclasses.dataclass
class Measurements:
    """Complex RGB measurements of a rectified texel grid.

    Parameters
    ----------
    z : (H, W, J, 3) complex ndarray
    frequencies : (J, 2) ndarray
    points : (H, W, 3) ndarray
    sigma : (H, W, 3) ndarray, optional
    valid : (H, W, J) bool ndarray, optional
    """

    z: np.ndarray
    frequencies: np.ndarray
    points: np.ndarray
    sigma: np.ndarray | None = None
    valid: np.ndarray | None = None

    def __post_init__(self):
        z = np.asarray(self.z)
        if z.ndim != 4 or z.shape[3] != 3:
            raise RigDataError("bad_array", f"z must have shape (H, W, J, 3), got {z.shape}")
        if not np.all(np.isfinite(z)):
            raise RigDataError("bad_array", "z contains NaN or infinite values")
        self.z = z.astype(np.complex64)
        rows, cols, n_freq, _ = z.shape
        freq = np.asarray(self.frequencies, np.float64)
        if freq.shape != (n_freq, 2) or not np.all(np.isfinite(freq)):
            raise RigDataError("bad_array", f"frequencies must have shape ({n_freq}, 2), got {freq.shape}")
        if len({tuple(f) for f in freq}) != n_freq:
            raise RigDataError("bad_array", "frequencies contain duplicates")
        self.frequencies = freq
        pts = np.asarray(self.points, np.float32)
        if pts.shape != (rows, cols, 3) or not np.all(np.isfinite(pts)):
            raise RigDataError("bad_array", f"points must have shape {(rows, cols, 3)}, got {pts.shape}")
        self.points = pts
        if self.sigma is not None:
            sig = np.broadcast_to(np.asarray(self.sigma, np.float32), (rows, cols, 3)).copy()
            if not np.all(np.isfinite(sig)) or np.any(sig <= 0):
                raise RigDataError("bad_array", "sigma must be positive and finite")
            self.sigma = sig
        if self.valid is not None:
            val = np.asarray(self.valid)
            if val.shape != (rows, cols, n_freq) or val.dtype != bool:
                raise RigDataError("bad_array", f"valid must be a bool array of shape {(rows, cols, n_freq)}")
            self.valid = val

    @property
    def shape(self):
        """(H, W) of the texel grid."""
        return self.z.shape[:2]

    def index(self, frequency):
        """Index j of a frequency, or None."""
        hits = np.flatnonzero(np.all(self.frequencies == np.asarray(frequency, np.float64), axis=1))
        return int(hits[0]) if hits.size else None

    def crop(self, rows, cols):
        """The measurements of a window (two slices)."""
        return Measurements(self.z[rows, cols], self.frequencies, self.points[rows, cols],
                            None if self.sigma is None else self.sigma[rows, cols],
                            None if self.valid is None else self.valid[rows, cols])

    def select(self, indices):
        """The measurements of some frequencies (indices into ``frequencies``)."""
        idx = np.asarray(indices, int)
        return Measurements(self.z[:, :, idx], self.frequencies[idx], self.points, self.sigma,
                            None if self.valid is None else self.valid[:, :, idx])

    def save(self, path):
        """Write one ``.npz`` file (atomically: a temporary name, then renamed)."""
        path = pathlib.Path(path)
        tmp = path.with_name(path.name + ".part")
        arrays = {"z": self.z, "frequencies": self.frequencies, "points": self.points}
        if self.sigma is not None:
            arrays["sigma"] = self.sigma
        if self.valid is not None:
            arrays["valid"] = self.valid
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path):
        """Read a file written by :meth:`save`."""
        path = pathlib.Path(path)
        if not path.is_file():
            raise RigDataError("missing_file", f"measurement file {path} does not exist")
        try:
            with np.load(path, allow_pickle=False) as data:
                return cls(**{k: data[k] for k in ("z", "frequencies", "points", "sigma", "valid") if k in data})
        except (OSError, ValueError, KeyError) as exc:
            if isinstance(exc, RigDataError):
                raise
            raise RigDataError("bad_file", f"{path} is not a rig measurement file: {exc}") from None


def check_frequencies(measurements, *, required=None):
    """Raise :class:`RigDataError` ``missing_frequencies`` if DC or any ``required`` frequency is absent.

    Parameters
    ----------
    measurements : Measurements
    required : (K, 2) array_like, optional
        Frequencies that must be present (e.g. :data:`~server.fourier.patterns.FREQUENCIES`).
    """
    need = np.zeros((1, 2)) if required is None else np.asarray(required, np.float64).reshape(-1, 2)
    if measurements.index((0, 0)) is None and not np.any(np.all(need == 0, axis=1)):
        need = np.vstack([need, [[0.0, 0.0]]])
    missing = [tuple(int(v) if float(v).is_integer() else float(v) for v in f)
               for f in need if measurements.index(f) is None]
    if missing:
        raise RigDataError("missing_frequencies",
                           f"{len(missing)} frequencies are missing from the measurements: "
                           + ", ".join(str(m) for m in missing[:8]) + (" ..." if len(missing) > 8 else ""))


def check_saturation(measurements, *, max_fraction=0.25):
    """Raise ``saturated`` when more than ``max_fraction`` of all measurements are invalid.

    Returns
    -------
    float
        The invalid fraction (0 when ``valid`` is None).
    """
    if measurements.valid is None:
        return 0.0
    fraction = float(1.0 - measurements.valid.mean())
    if fraction > max_fraction:
        raise RigDataError("saturated",
                           f"{100 * fraction:.0f}% of the measurements come from saturated photos "
                           f"(at most {100 * max_fraction:.0f}% allowed): shorten the exposure or dim the monitor")
    return fraction
