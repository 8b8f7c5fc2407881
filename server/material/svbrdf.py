"""The SVBRDF container: named parameter maps of one material sample.

Conventions (docs/conventions.md), stated once here:

- Maps are float32 arrays indexed ``[row, col]``; row 0 is the top of the
  image (world +y), col 0 the left (world -x).
- ``diffuse`` (H, W, 3): linear diffuse albedo rho_d in [0, 1]; the diffuse
  lobe is rho_d / pi.
- ``specular`` (H, W, 3): linear specular albedo, the Fresnel F0 colour of the
  GGX model, in [0, 1].
- ``roughness`` (H, W): perceptual roughness r in [0, 1]; GGX alpha = r**2.
- ``anisotropy`` (H, W), optional: strength s in [0, 1] as in glTF
  KHR_materials_anisotropy: alpha_t = alpha + (1 - alpha) * s**2 along the
  tangent, alpha_b = alpha along the bitangent.
- ``anisotropy_rotation`` (H, W), optional: angle of the tangent direction in
  radians, counter-clockwise from tangent-space +X (world +x, image right)
  toward +Y (world +y, image up).
- ``normal`` (H, W, 3): unit tangent-space normals, OpenGL convention
  (+X right, +Y up, +Z out of the surface); flat is (0, 0, 1).

The same maps drive every BRDF model; ``model`` names the one the maps were
fitted for (see :data:`server.material.BRDF_MODELS`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

COLOR_MAPS = ("diffuse", "specular")
"""Maps holding RGB albedos (sRGB-encoded when written as 8/16-bit images)."""

SCALAR_MAPS = ("roughness", "anisotropy", "anisotropy_rotation")
"""Maps holding one linear value per pixel."""

MAP_NAMES = ("diffuse", "specular", "roughness", "anisotropy", "anisotropy_rotation", "normal")
"""All map names, in the canonical order used by Jacobians and exports."""

MAP_CHANNELS = {
    "diffuse": 3,
    "specular": 3,
    "roughness": 1,
    "anisotropy": 1,
    "anisotropy_rotation": 1,
    "normal": 3,
}
"""Number of channels of each map (scalar maps are stored as (H, W))."""

ALBEDO_PERCENTILE = 99.5
"""Percentile of the albedo maps that :func:`plausible_albedo` brings to at most 1."""


def plausible_albedo(albedo, *more, percentile=ALBEDO_PERCENTILE):
    """Albedo maps scaled down by one common factor to a plausible range, then clipped to [0, 1].

    For estimates known only up to a scale (a fit's light intensity, a
    baseline's exposure): the factor brings the largest of the maps'
    ``percentile``-th percentiles down to 1, so that the few brightest texels
    are clipped instead of the whole map being dimmed for them. Maps already
    in range are only clipped (the factor is never above 1).

    Parameters
    ----------
    albedo, *more : ndarray
        Non-negative albedo maps of any shapes (e.g. diffuse, then specular),
        scaled together.
    percentile : float, optional
        The percentile (0-100) brought to at most 1.

    Returns
    -------
    scaled... : ndarray
        Each map times the factor, clipped to [0, 1], in the order given (one
        array per map, dtype kept).
    factor : float
        ``min(1, 1 / max_k P_k)`` with ``P_k`` the ``percentile``-th percentile
        of map k (1 for all-zero maps).

    Examples
    --------
    >>> diffuse, specular, factor = plausible_albedo(np.array([1.0, 2.0, 8.0]), np.array([0.2, 0.2, 0.2]),
    ...                                              percentile=50)
    >>> diffuse, specular, factor
    (array([0.5, 1. , 1. ]), array([0.1, 0.1, 0.1]), 0.5)
    """
    maps = (albedo, *more)
    top = max(max(float(np.percentile(a, percentile)) for a in maps), 1e-12)
    factor = min(1.0, 1.0 / top)
    return (*(np.clip(a * factor, 0.0, 1.0) for a in maps), factor)


@dataclasses.dataclass
class SVBRDF:
    """Spatially varying BRDF parameter maps of a flat sample.

    Parameters
    ----------
    diffuse : (H, W, 3) ndarray
        Linear diffuse albedo.
    specular : (H, W, 3) ndarray
        Linear specular F0 colour.
    roughness : (H, W) ndarray
        Perceptual roughness; GGX alpha = roughness**2.
    normal : (H, W, 3) ndarray, optional
        Unit tangent-space normals (OpenGL). Default: flat.
    anisotropy : (H, W) ndarray, optional
        Anisotropy strength in [0, 1]; None for an isotropic material.
    anisotropy_rotation : (H, W) ndarray, optional
        Tangent direction in radians; None means 0 wherever ``anisotropy`` is set.
    model : str
        The BRDF model the maps are meant for (a key of ``BRDF_MODELS``).
    metadata : dict
        Free-form provenance (method, capture, scale convention); JSON-serialisable.

    Examples
    --------
    >>> m = SVBRDF.constant((4, 6), diffuse=0.5, specular=0.04, roughness=0.3)
    >>> m.shape, m.diffuse.dtype, m.is_anisotropic
    ((4, 6), dtype('float32'), False)
    """

    diffuse: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray
    normal: np.ndarray | None = None
    anisotropy: np.ndarray | None = None
    anisotropy_rotation: np.ndarray | None = None
    model: str = "ggx"
    metadata: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        self.diffuse = _as_map("diffuse", self.diffuse, 3)
        shape = self.diffuse.shape[:2]
        self.specular = _as_map("specular", self.specular, 3, shape)
        self.roughness = _as_map("roughness", self.roughness, 1, shape)
        if self.normal is None:
            self.normal = np.zeros(shape + (3,), np.float32)
            self.normal[..., 2] = 1.0
        self.normal = _as_map("normal", self.normal, 3, shape)
        if self.anisotropy is not None:
            self.anisotropy = _as_map("anisotropy", self.anisotropy, 1, shape)
            if self.anisotropy_rotation is None:
                self.anisotropy_rotation = np.zeros(shape, np.float32)
        if self.anisotropy_rotation is not None:
            if self.anisotropy is None:
                raise ValueError("anisotropy_rotation given without anisotropy")
            self.anisotropy_rotation = _as_map("anisotropy_rotation", self.anisotropy_rotation, 1, shape)
        if not isinstance(self.model, str):
            raise ValueError(f"model must be a string, got {type(self.model).__name__}")

    @classmethod
    def constant(cls, shape, *, diffuse=0.5, specular=0.04, roughness=0.5,
                 anisotropy=None, anisotropy_rotation=0.0, model="ggx"):
        """A spatially uniform material of the given (H, W) ``shape``.

        Colour arguments take a scalar or an RGB triple.
        """
        rows, cols = shape
        full = lambda value, ch: np.broadcast_to(np.asarray(value, np.float32), (rows, cols, ch)).copy()
        aniso = None if anisotropy is None else full(anisotropy, 1)[..., 0]
        rot = None if anisotropy is None else full(anisotropy_rotation, 1)[..., 0]
        return cls(diffuse=full(diffuse, 3), specular=full(specular, 3),
                   roughness=full(roughness, 1)[..., 0], anisotropy=aniso,
                   anisotropy_rotation=rot, model=model)

    @property
    def shape(self):
        """(H, W) of every map."""
        return self.diffuse.shape[:2]

    @property
    def is_anisotropic(self):
        return self.anisotropy is not None

    def maps(self):
        """Dict of the present maps, by name, in canonical order."""
        return {name: getattr(self, name) for name in MAP_NAMES if getattr(self, name) is not None}

    def replace(self, **changes):
        """A copy with some maps or fields replaced (arrays are not copied)."""
        return dataclasses.replace(self, **changes)

    def copy(self):
        """A deep copy."""
        return dataclasses.replace(
            self, **{k: v.copy() for k, v in self.maps().items()},
            metadata=dict(self.metadata))

    def crop(self, rows, cols):
        """The maps of a window, given as two slices."""
        return dataclasses.replace(
            self, **{k: v[rows, cols].copy() for k, v in self.maps().items()},
            metadata=dict(self.metadata))


def _as_map(name, value, channels, shape=None):
    """Validate one map: float32, (H, W) for scalars or (H, W, channels), finite."""
    arr = np.asarray(value, dtype=np.float32)
    if channels == 1 and arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    expected_ndim = 2 if channels == 1 else 3
    if arr.ndim != expected_ndim or (channels > 1 and arr.shape[2] != channels):
        want = "(H, W)" if channels == 1 else f"(H, W, {channels})"
        raise ValueError(f"{name} map must have shape {want}, got {arr.shape}")
    if shape is not None and arr.shape[:2] != tuple(shape):
        raise ValueError(f"{name} map is {arr.shape[:2]}, other maps are {tuple(shape)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} map contains NaN or infinite values")
    return np.ascontiguousarray(arr)
