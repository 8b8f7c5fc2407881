"""Texture layouts: how each SVBRDF map becomes image channels, and back.

Conventions (docs/conventions.md), stated once here and shared by the PNG, EXR
and glTF writers (the files they go to: :mod:`server.export._files`):

- **Colour maps** (``diffuse``, ``specular``): RGB. Integer images are
  sRGB-encoded (the curve of :mod:`server.capture`); float images are linear.
- **Roughness**: one grey channel, linear perceptual roughness r (GGX
  alpha = r**2).
- **Normal**: tangent-space unit vector n stored as ``0.5 * (n + 1)``.
  ``"opengl"`` (the default; glTF, Blender, Unity, Godot): +X right, +Y up the
  image, +Z out of the surface. ``"directx"`` (Unreal): the Y channel is
  flipped, ``0.5 * (1 - n_y)``.
- **Anisotropy** (glTF ``KHR_materials_anisotropy`` layout): R, G = the
  tangent direction ``(cos phi, sin phi)`` mapped from [-1, 1] to [0, 1], in
  the tangent/bitangent frame (counter-clockwise from +X toward +Y up the
  image), B = strength s in [0, 1].
- **Metallic-roughness** (the glTF ``metallicRoughnessTexture``): R = 1 (unused
  by glTF's metallic-roughness; 1 means "no occlusion" should the texture ever
  be reused as a packed occlusion map), G = roughness, B = metalness = 0.

Images handed to the file writers are float32 in [0, 1] (values outside are
clipped when quantised); decoders take what the readers return.

Examples
--------
>>> import numpy as np
>>> n = np.array([[[0.6, 0.0, 0.8]]], np.float32)
>>> print(encode_normal(n, "opengl")[0, 0].round(3), encode_normal(n, "directx")[0, 0].round(3))
[0.8 0.5 0.9] [0.8 0.5 0.9]
>>> n = np.array([[[0.0, 0.6, 0.8]]], np.float32)
>>> print(encode_normal(n, "opengl")[0, 0].round(3), encode_normal(n, "directx")[0, 0].round(3))
[0.5 0.8 0.9] [0.5 0.2 0.9]
>>> rgb = encode_anisotropy(np.full((1, 1), 0.7), np.full((1, 1), np.pi / 2))
>>> print(rgb[0, 0].round(3))
[0.5 1.  0.7]
"""

from __future__ import annotations

import numpy as np

from server.capture import linear_to_srgb, srgb_to_linear

NORMAL_CONVENTIONS = ("opengl", "directx")
"""Tangent-space normal conventions: +Y up (OpenGL) or +Y down (DirectX)."""

def check_convention(normal_convention):
    """Return ``normal_convention`` if it is one of :data:`NORMAL_CONVENTIONS`, else raise ValueError."""
    if normal_convention not in NORMAL_CONVENTIONS:
        raise ValueError(f"normal_convention must be one of {NORMAL_CONVENTIONS}, got {normal_convention!r}")
    return normal_convention


def encode_color(linear, *, srgb):
    """Colour map -> image values in [0, 1]: sRGB-encoded if ``srgb`` else linear (clipped)."""
    linear = np.asarray(linear, np.float32)
    return linear_to_srgb(linear) if srgb else np.clip(linear, 0.0, 1.0)


def decode_color(values, *, srgb):
    """Inverse of :func:`encode_color`; integer ``values`` are code values (exact sRGB table)."""
    if srgb:
        return srgb_to_linear(values)
    return unit_float(values)


def encode_normal(normal, normal_convention="opengl"):
    """(H, W, 3) unit normals (OpenGL tangent space) -> ``0.5 * (n + 1)`` in ``normal_convention``."""
    check_convention(normal_convention)
    n = np.asarray(normal, np.float32).copy()
    if normal_convention == "directx":
        n[..., 1] = -n[..., 1]
    return np.clip(0.5 * (n + 1.0), 0.0, 1.0)


def decode_normal(values, normal_convention="opengl"):
    """Inverse of :func:`encode_normal`: image values -> unit OpenGL normals (H, W, 3) float32."""
    check_convention(normal_convention)
    n = 2.0 * unit_float(values).astype(np.float64) - 1.0
    if normal_convention == "directx":
        n[..., 1] = -n[..., 1]
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    flat = np.zeros_like(n)
    flat[..., 2] = 1.0
    n = np.where(norm > 1e-6, n / np.maximum(norm, 1e-12), flat)
    return n.astype(np.float32)


def encode_anisotropy(strength, rotation):
    """Strength (H, W) and rotation (H, W, radians) -> (H, W, 3) KHR_materials_anisotropy layout."""
    phi = np.asarray(rotation, np.float64)
    rgb = np.stack([0.5 + 0.5 * np.cos(phi), 0.5 + 0.5 * np.sin(phi),
                    np.asarray(strength, np.float64)], axis=-1)
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)


def decode_anisotropy(values):
    """Inverse of :func:`encode_anisotropy`: -> (strength, rotation in (-pi, pi]) float32 (H, W) each."""
    rgb = unit_float(values).astype(np.float64)
    rotation = np.arctan2(2.0 * rgb[..., 1] - 1.0, 2.0 * rgb[..., 0] - 1.0)
    return rgb[..., 2].astype(np.float32), rotation.astype(np.float32)


def encode_metallic_roughness(roughness):
    """Roughness (H, W) -> (H, W, 3) glTF metallic-roughness texture: R = 1, G = roughness, B = 0."""
    r = np.clip(np.asarray(roughness, np.float32), 0.0, 1.0)
    return np.stack([np.ones_like(r), r, np.zeros_like(r)], axis=-1)


def unit_float(values):
    """Image values as float32 in [0, 1]: uint8 / uint16 codes are divided by their maximum."""
    values = np.asarray(values)
    if values.dtype in (np.uint8, np.uint16):
        return values.astype(np.float32) / np.float32(np.iinfo(values.dtype).max)
    return values.astype(np.float32, copy=False)
