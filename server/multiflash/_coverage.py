"""Step 3: what the photos covered, for the user deciding on a retake.

Two panels side by side, one picture (:func:`coverage_picture`):

- **photos per texel**: how many photos saw each texel of the maps
  (``seen > 0``), one colour per count, with its legend; near the edges
  fewer photos see the sample, and the maps there lean on the priors;
- **half-vectors**: for a grid of texels of each photo, the direction of
  the half-vector ``h = (w_i + w_o) / |w_i + w_o|`` (the normal a facet
  needs to mirror that photo's flash into its camera), on a polar plot of
  its angle from the plane's normal (rings every 10 degrees) and its
  azimuth (x to the right of the maps, y up), one colour per photo. A
  highlight samples the specular lobe around those normals: spread-out dots
  constrain roughness and normals, one clump does not.

The picture's values are display-encoded (sRGB) in [0, 1].
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["coverage_counts", "half_vector_angles", "coverage_picture", "coverage_report"]

PANEL = 384
"""Side (pixels) of each panel."""
MAX_ANGLE_DEG = 50.0
"""Angle from the normal at the polar plot's rim."""
_SAMPLES = 12
"""Texels per side of the grid the half-vectors are drawn for."""
_PHOTO_COLOURS = [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180),
                  (70, 240, 240), (240, 50, 230), (210, 245, 60), (250, 190, 212), (0, 128, 128), (170, 110, 40)]
"""RGB of each photo's dots (12 distinct colours)."""


def coverage_counts(seen):
    """Photos that saw each texel: (H, W) int of ``seen`` (N, H, W) > 0."""
    return np.count_nonzero(np.asarray(seen) > 0, axis=0)


def half_vector_angles(points, eyes, lights, seen, samples=_SAMPLES):
    """Half-vector directions of a grid of texels of every photo that sees them.

    Parameters
    ----------
    points : (H, W, 3) ndarray
        Texel positions (world).
    eyes, lights : (N, 3) ndarray
        Camera and flash positions.
    seen : (N, H, W) ndarray
        Observation weights.
    samples : int
        Texels per side of the grid.

    Returns
    -------
    list of (M_i, 2) ndarray
        Per photo, (angle from the normal in degrees, azimuth in radians) of the texels it sees.
    """
    rows, cols = points.shape[:2]
    r = np.linspace(0, rows - 1, samples).round().astype(int)
    c = np.linspace(0, cols - 1, samples).round().astype(int)
    grid = points[np.ix_(r, c)].reshape(-1, 3).astype(np.float64)
    out = []
    for eye, light, weight in zip(eyes, lights, seen):
        wo = eye - grid
        wi = light - grid
        h = wo / np.linalg.norm(wo, axis=1, keepdims=True) + wi / np.linalg.norm(wi, axis=1, keepdims=True)
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        keep = np.asarray(weight)[np.ix_(r, c)].ravel() > 0
        angle = np.degrees(np.arccos(np.clip(h[keep, 2], -1.0, 1.0)))
        out.append(np.column_stack([angle, np.arctan2(h[keep, 1], h[keep, 0])]))
    return out


def _text(image, text, origin, scale=0.45):
    cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, (235, 235, 235), 1, cv2.LINE_AA)


def _count_panel(counts, n_photos):
    """The photos-per-texel panel (PANEL x PANEL RGB uint8), the map fitted inside, with its legend."""
    panel = np.full((PANEL, PANEL, 3), 32, np.uint8)
    rows, cols = counts.shape
    scale = (PANEL - 70) / max(rows, cols)
    size = (max(1, round(cols * scale)), max(1, round(rows * scale)))
    palette = cv2.applyColorMap(np.linspace(0, 255, n_photos + 1).astype(np.uint8)[:, None], cv2.COLORMAP_VIRIDIS)
    palette = palette[:, 0, ::-1]
    palette[0] = (0, 0, 0)
    small = cv2.resize(counts.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST)
    top, left = 30, (PANEL - size[0]) // 2
    panel[top:top + size[1], left:left + size[0]] = palette[np.clip(small, 0, n_photos)]
    _text(panel, "photos per texel", (10, 20))
    width = (PANEL - 20) // (n_photos + 1)
    for count in range(n_photos + 1):
        x = 10 + count * width
        panel[PANEL - 30:PANEL - 18, x:x + width - 4] = palette[count]
        _text(panel, str(count), (x, PANEL - 4), 0.4)
    return panel


def _polar_panel(angles):
    """The half-vector panel (PANEL x PANEL RGB uint8): rings every 10 degrees, one colour per photo."""
    panel = np.full((PANEL, PANEL, 3), 32, np.uint8)
    centre, radius = (PANEL // 2, PANEL // 2 + 8), PANEL // 2 - 30
    for ring in range(10, int(MAX_ANGLE_DEG) + 1, 10):
        cv2.circle(panel, centre, round(radius * ring / MAX_ANGLE_DEG), (90, 90, 90), 1, cv2.LINE_AA)
        _text(panel, f"{ring}", (centre[0] + round(radius * ring / MAX_ANGLE_DEG) - 14, centre[1] - 3), 0.35)
    cv2.line(panel, (centre[0] - radius, centre[1]), (centre[0] + radius, centre[1]), (70, 70, 70), 1)
    cv2.line(panel, (centre[0], centre[1] - radius), (centre[0], centre[1] + radius), (70, 70, 70), 1)
    for index, photo in enumerate(angles):
        colour = _PHOTO_COLOURS[index % len(_PHOTO_COLOURS)]
        r = radius * np.minimum(photo[:, 0], MAX_ANGLE_DEG) / MAX_ANGLE_DEG
        xs = np.round(centre[0] + r * np.cos(photo[:, 1])).astype(int)
        ys = np.round(centre[1] - r * np.sin(photo[:, 1])).astype(int)
        for x, y in zip(xs, ys):
            cv2.circle(panel, (int(x), int(y)), 2, colour, -1, cv2.LINE_AA)
        _text(panel, str(index + 1), (10 + 22 * index, PANEL - 6), 0.4)
        panel[PANEL - 24:PANEL - 18, 10 + 22 * index:26 + 22 * index] = colour
    _text(panel, "half-vectors (deg from normal)", (10, 20))
    return panel


def coverage_picture(seen, points, eyes, lights):
    """The coverage picture (PANEL, 2 PANEL, 3) float32, display values in [0, 1] (module docstring).

    Parameters
    ----------
    seen : (N, H, W) ndarray
    points : (H, W, 3) ndarray
    eyes, lights : (N, 3) ndarray
    """
    counts = coverage_counts(seen)
    picture = np.concatenate([_count_panel(counts, len(seen)),
                              _polar_panel(half_vector_angles(points, eyes, lights, seen))], axis=1)
    return picture.astype(np.float32) / 255.0


def coverage_report(seen, points, eyes, lights):
    """``info["coverage"]``: share of texels seen by at least 1, 2 and 3 photos, and the half-vectors' spread (degrees).

    The spread is the largest angle between the mean half-vector directions
    of two photos at the map's centre region; small means the highlights
    all sampled the same part of the lobe.
    """
    counts = coverage_counts(seen)
    angles = half_vector_angles(points, eyes, lights, seen, samples=3)
    centres = []
    for photo in angles:
        if len(photo):
            theta, phi = np.radians(photo[:, 0]), photo[:, 1]
            v = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)]).mean(axis=0)
            centres.append(v / np.linalg.norm(v))
    spread = 0.0
    for i in range(len(centres)):
        for j in range(i):
            spread = max(spread, float(np.degrees(np.arccos(np.clip(centres[i] @ centres[j], -1.0, 1.0)))))
    return {"seen_by_at_least": {str(k): round(float((counts >= k).mean()), 4) for k in (1, 2, 3)},
            "mean_photos_per_texel": round(float(counts.mean()), 3),
            "half_vector_spread_deg": round(spread, 2)}
