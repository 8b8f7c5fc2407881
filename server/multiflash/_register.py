"""Step 1: the photos registered on one fronto-parallel texel grid (:class:`Observations`).

Without geometry (hand-held, no marker):

1. every photo is placed on the reference photo (the first) by
   :func:`server.capture.match_plane` (masked features, robust homographies);
2. the cameras' poses over the one plane follow from the homographies and
   the focal lengths (EXIF, or ``--focal-35mm``), refined jointly
   (:mod:`server.multiflash._poses`);
3. the maps cover the part of the plane that enough photos see
   (:func:`_map_rectangle`: the bounding box of the plane cells at least
   half of the photos see, at least two), at the reference's resolution
   there, at most ``size`` texels on the long side; the world frame is
   re-centred on the map and scaled so the reference camera is 1 from its
   centre;
4. on that grid every photo is refined against the reference to sub-pixel
   precision (:func:`server.multiflash._rectify.refine_to_reference`) and
   resampled (:mod:`server.multiflash._rectify`).

With geometry (``capture.json``, :class:`server.capture.CaptureGeometry`):
``rectified`` photos already are the grid (the sample square), their
cameras and flashes are the document's; the photos are still refined to
the first one. Perspective photos are registered as above and the
document's camera positions fix the frame's scale, rotation and origin
(:func:`_align_to_geometry`, a least-squares similarity about the plane's
normal), which brings in its flash positions, in metres.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np

from server.capture import NoOverlap, clipped_mask, exposure_scale, feature_mask, focal_px, match_plane
from server.material.geometry import DEFAULT_FOCAL_35MM

from . import _poses, _rectify
from ._observations import Observations

__all__ = ["Placement", "place", "observe", "registration_report", "SAME_PLACE_DEG"]

SAME_PLACE_DEG = 3.0
"""Two photos whose cameras are less than this apart (as seen from the map's centre) add no lighting."""
_PLANE_CELLS = 96
"""Cells along the long side of the plane grid the covered region is found on."""


def _focal(photo, focal_35mm):
    if focal_35mm is not None:
        return focal_35mm / 36.0 * max(photo.width, photo.height)
    found = focal_px(photo)
    return found.px if found is not None else DEFAULT_FOCAL_35MM / 36.0 * max(photo.width, photo.height)


def _texel_to_plane(shape, texel_size, centre):
    rows, cols = shape
    return np.array([[texel_size, 0.0, centre[0] - (cols - 1) / 2.0 * texel_size],
                     [0.0, -texel_size, centre[1] + (rows - 1) / 2.0 * texel_size], [0.0, 0.0, 1.0]])


def _footprints(poses, photos, bounds, cells):
    """How many photos see each cell of a plane grid over ``bounds`` (xmin, xmax, ymin, ymax)."""
    xmin, xmax, ymin, ymax = bounds
    step = max(xmax - xmin, ymax - ymin) / cells
    xs, ys = np.arange(xmin, xmax, step) + step / 2, np.arange(ymax, ymin, -step) - step / 2
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    count = np.zeros(len(grid), int)
    for pose, photo in zip(poses, photos):
        uvw = np.column_stack([grid, np.ones(len(grid))]) @ pose.plane_homography().T
        uv = uvw[:, :2] / np.maximum(uvw[:, 2:], 1e-12)
        margin = 0.02 * max(photo.width, photo.height)
        count += ((uvw[:, 2] > 0) & (uv[:, 0] >= margin) & (uv[:, 0] <= photo.width - 1 - margin)
                  & (uv[:, 1] >= margin) & (uv[:, 1] <= photo.height - 1 - margin))
    return grid, count


def _map_rectangle(poses, photos):
    """(centre (X, Y), width, height) of the plane rectangle the maps cover (module docstring)."""
    reference = poses[0]
    corners = np.float64([[0, 0], [photos[0].width - 1, 0], [photos[0].width - 1, photos[0].height - 1],
                          [0, photos[0].height - 1]])
    xyw = np.column_stack([corners, np.ones(4)]) @ np.linalg.inv(reference.plane_homography()).T
    plane = xyw[:, :2] / xyw[:, 2:]
    span = np.ptp(plane, axis=0).max()
    lo, hi = plane.min(axis=0) - span, plane.max(axis=0) + span
    grid, count = _footprints(poses, photos, (lo[0], hi[0], lo[1], hi[1]), _PLANE_CELLS * 3)
    need = max(2, math.ceil(len(poses) / 2))
    chosen = grid[count >= need]
    if len(chosen) == 0:
        raise NoOverlap("The photos do not show a common part of the sample. Keep the same part of the sample in "
                        "view in every shot.")
    low, high = chosen.min(axis=0), chosen.max(axis=0)
    return (low + high) / 2.0, high[0] - low[0], high[1] - low[1]


def _place_all(photos, masks, progress):
    """Every photo but the reference placed on it (:class:`server.capture.PlaneMatch`, photo -> reference).

    A photo that does not match the reference directly (a view too far from
    it) is matched to the photos already placed, and its homography and
    points chained through the one it matched best.
    """
    placed, failed = {}, {}
    name = lambda index: f"flash photo {index + 1} of {len(photos)}"
    for index in range(1, len(photos)):
        try:
            placed[index] = match_plane(photos[0].linear, photos[index].linear, reference_mask=masks[0],
                                        photo_mask=masks[index], name=name(index))
        except NoOverlap as error:
            failed[index] = error
        progress(0.4 * index / (len(photos) - 1))
    for index, error in failed.items():
        best = None
        for other in sorted(placed):
            try:
                match = match_plane(photos[other].linear, photos[index].linear, reference_mask=masks[other],
                                    photo_mask=masks[index], name=name(index))
            except NoOverlap:
                continue
            if best is None or match.inliers > best[1].inliers:
                best = (other, match)
        if best is None:
            raise error
        other, match = best
        via = placed[other].homography
        chained = via @ match.homography
        to_reference = cv2.perspectiveTransform(match.reference_points.reshape(-1, 1, 2), via).reshape(-1, 2)
        placed[index] = dataclasses.replace(match, homography=chained / chained[2, 2],
                                            reference_points=to_reference)
    progress(0.5)
    return [placed[index] for index in range(1, len(photos))]


def _hand_held(capture, masks, focal_35mm, size, progress):
    """Poses, the map rectangle's homographies and the per-photo figures of a capture without geometry."""
    photos = capture.flash
    ks = [_poses.intrinsics(p.width, p.height, _focal(p, focal_35mm)) for p in photos]
    found = _place_all(photos, masks, progress)
    tilt, _ = _poses.plane_tilt([m.homography for m in found], ks[1:], ks[0])
    reference_rotation = _poses.reference_rotation(*tilt)
    g0 = _poses.plane_homography(reference_rotation, -reference_rotation.T @ [0.0, 0.0, 1.0], ks[0])
    starts = []
    for match, k in zip(found, ks[1:]):
        rotation, centre = _poses.pose_from_plane_homography(np.linalg.solve(match.homography, g0), k)
        starts.append(_poses.Pose(rotation, centre, k))
    tilt, others, rms = _poses.refine_poses(tilt, starts, [(m.photo_points, m.reference_points) for m in found], ks[0])
    reference_rotation = _poses.reference_rotation(*tilt)
    poses = [_poses.Pose(reference_rotation, -reference_rotation.T @ [0.0, 0.0, 1.0], ks[0])] + others
    for index, pose in enumerate(poses):
        if pose.centre[2] <= 0:
            raise NoOverlap(f"Flash photo {index + 1} of {len(photos)} could not be placed: it would look at the "
                            f"sample from below. Take it again from above the sample.")
    centre, width, height = _map_rectangle(poses, photos)
    # the frame re-centred on the map and scaled so the reference camera is 1 from its centre
    unit = float(np.linalg.norm(poses[0].centre - [centre[0], centre[1], 0.0]))
    poses = [_poses.Pose(p.rotation, (p.centre - [centre[0], centre[1], 0.0]) / unit, p.intrinsics) for p in poses]
    width, height = width / unit, height / unit
    figures = [{"inliers": None, "matches": None, "reprojection_rms_px": 0.0}] + [
        {"inliers": m.inliers, "matches": m.matches, "reprojection_rms_px": round(r, 3)} for m, r in zip(found, rms)]
    # texel size: the reference's pixel footprint at the map's centre, at most `size` texels on the long side
    texel = max(1.0 / ks[0][0, 0], max(width, height) / size)
    shape = (max(8, round(height / texel)), max(8, round(width / texel)))
    return poses, shape, texel, figures, "reference distance"


def _look_at_rotation(eye):
    """World-to-camera rotation of a camera at ``eye`` looking at the origin, image x as near world x as can be."""
    forward = -np.asarray(eye, np.float64) / np.linalg.norm(eye)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
    down = np.cross(forward, right)
    return np.stack([right, down, forward])


def _align_to_geometry(poses, geometry):
    """Scale s, rotation about z and shift taking the recovered camera centres onto the document's (metres)."""
    ours = np.array([p.centre for p in poses])
    theirs = np.array([g.camera_m for g in geometry.photos], np.float64)
    scale = float(np.sum(ours[:, 2] * theirs[:, 2]) / np.sum(ours[:, 2] ** 2))
    a, b = ours[:, :2] * scale, theirs[:, :2]
    a0, b0 = a - a.mean(axis=0), b - b.mean(axis=0)
    angle = math.atan2(float(np.sum(a0[:, 0] * b0[:, 1] - a0[:, 1] * b0[:, 0])), float(np.sum(a0 * b0)))
    rz = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    shift = b.mean(axis=0) - a.mean(axis=0) @ rz.T
    return scale, rz, shift


@dataclasses.dataclass
class Placement:
    """Where every photo lands on the texel grid, and its camera and flash.

    Attributes
    ----------
    shape : (int, int)
        (H, W) of the texel grid.
    texel_size : float
        World units per texel.
    mappings : list of (3, 3) ndarray
        ``texel_to_photo`` of every photo: texel ``(col, row, 1)`` to pixel ``(x, y, 1)``.
    eyes, lights : (N, 3) ndarray
        Camera centres and flash positions (nominal: at the lens, unless given).
    rotations : (N, 3, 3) ndarray
        World-to-camera rotations.
    units : str
        ``"m"`` or ``"reference distance"``.
    lights_known : bool
        The flash positions come from the geometry document.
    rectified : bool
        The photos are fronto-parallel views of the sample square (no poses were estimated).
    figures : list of dict
        Per-photo registration figures (matches, reprojection RMS, masked share, dense correction).
    """

    shape: tuple
    texel_size: float
    mappings: list
    eyes: np.ndarray
    lights: np.ndarray
    rotations: np.ndarray
    units: str
    lights_known: bool
    rectified: bool
    figures: list


def place(capture, *, size=2048, focal_35mm=None, progress=None):
    """Where the capture's photos land on one texel grid (module docstring, steps 1 to 4).

    Parameters
    ----------
    capture : server.capture.Capture
        Two or more flash photos (the first is the reference), optional guide and geometry.
    size : int
        Most texels on the map's long side.
    focal_35mm : float, optional
        Overrides the photos' EXIF focal length.
    progress : callable, optional
        ``progress(fraction)``.

    Returns
    -------
    Placement

    Raises
    ------
    server.capture.NoOverlap
        A photo that cannot be placed, or photos without a common part.
    """
    progress = progress or (lambda fraction: None)
    photos = capture.flash
    geometry = capture.geometry
    rectified = geometry is not None and geometry.rectified
    masks = [feature_mask(p.linear) for p in photos]
    if rectified:
        long_side = max(photos[0].width, photos[0].height)
        scale = min(1.0, size / long_side)
        shape = (max(8, round(photos[0].height * scale)), max(8, round(photos[0].width * scale)))
        texel = geometry.sample_size_m / max(shape)
        mappings = [_resize_mapping(p, shape) for p in photos]
        eyes = np.array([g.camera_m for g in geometry.photos], np.float64)
        lights = np.array([g.light_m for g in geometry.photos], np.float64)
        rotations = np.stack([_look_at_rotation(e) for e in eyes])
        figures = [{"inliers": None, "matches": None, "reprojection_rms_px": 0.0} for _ in photos]
        units = "m"
    else:
        poses, shape, texel, figures, units = _hand_held(capture, masks, focal_35mm, size, progress)
        to_plane = _texel_to_plane(shape, texel, (0.0, 0.0))
        mappings = [pose.plane_homography() @ to_plane for pose in poses]
        eyes = np.array([p.centre for p in poses])
        rotations = np.stack([p.rotation for p in poses])
        lights = eyes.copy()
        if geometry is not None:
            scale, rz, shift = _align_to_geometry(poses, geometry)
            # the document's frame: X_doc = s Rz X + shift; ours in metres keeps our axes and origin
            lights = np.array([np.concatenate([(np.asarray(g.light_m[:2]) - shift) @ rz, [g.light_m[2]]])
                               for g in geometry.photos], np.float64)
            eyes, texel, units = eyes * scale, texel * scale, "m"
    for index in range(1, len(photos)):
        mappings[index], moved = _rectify.refine_to_reference(photos[0].linear, photos[index].linear, mappings[0],
                                                             mappings[index], shape, reference_mask=masks[0],
                                                             photo_mask=masks[index])
        figures[index]["dense_correction_px"] = round(moved, 3)
        progress(0.5 + 0.5 * index / max(1, len(photos) - 1))
    for figure, mask in zip(figures, masks):
        figure["masked_fraction"] = round(float(1.0 - mask.mean()), 4)
    return Placement(shape=tuple(shape), texel_size=float(texel), mappings=mappings, eyes=eyes, lights=lights,
                     rotations=rotations, units=units, lights_known=geometry is not None, rectified=rectified,
                     figures=figures)


def observe(capture, placement, *, clip_level=0.98):
    """The photos resampled on the placement's grid: the :class:`Observations` the fit reads.

    Parameters
    ----------
    capture : server.capture.Capture
    placement : Placement
    clip_level : float
        Linear value at or above which a channel is clipped.

    Returns
    -------
    Observations
    """
    photos, shape = capture.flash, placement.shape
    images, seen, clipped, radii = [], [], [], []
    for photo, mapping in zip(photos, placement.mappings):
        images.append(_rectify.warp_to_grid(photo.linear, mapping, shape))
        seen.append(_rectify.seen_weight(photo.linear.shape, mapping, shape))
        clipped.append(_rectify.warp_to_grid(clipped_mask(photo.linear, clip_level, axis=-1).astype(np.float32),
                                             mapping, shape, interpolation=cv2.INTER_NEAREST) > 0)
        radii.append(_rectify.photo_radius(photo.linear.shape, mapping, shape))
    exposures = [exposure_scale(p) for p in photos]
    relative = (np.array(exposures) / exposures[0]) if all(e for e in exposures) else np.ones(len(photos))
    guide = guide_seen = None
    if capture.guide is not None:
        guide, guide_seen = _guide_on_grid(capture, placement.mappings[0], shape, placement.rectified)
    return Observations(images=np.stack(images), seen=np.stack(seen), clipped=np.stack(clipped),
                        texel_size=placement.texel_size, eyes=placement.eyes, lights=placement.lights,
                        rotations=placement.rotations, lights_known=placement.lights_known, exposures=relative,
                        names=tuple(Path(p.source_name).name for p in photos), units=placement.units, guide=guide,
                        guide_seen=guide_seen, radii=np.stack(radii))


def _resize_mapping(image, shape):
    """``texel_to_photo`` of an image that covers exactly the grid (a resize)."""
    sx, sy = image.width / shape[1], image.height / shape[0]
    return np.array([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5], [0, 0, 1.0]])


def _guide_on_grid(capture, reference_mapping, shape, rectified):
    """The no-flash guide on the grid: placed on the reference photo (or, rectified, taken as it is)."""
    guide = capture.guide
    if rectified:
        mapping = _resize_mapping(guide, shape)
    else:
        try:
            found = match_plane(capture.flash[0].linear, guide.linear, name="the no-flash photo")
        except NoOverlap:
            return None, None
        mapping = np.linalg.inv(found.homography) @ reference_mapping
    return (_rectify.warp_to_grid(guide.linear, mapping, shape),
            _rectify.seen_weight(guide.linear.shape, mapping, shape))


def registration_report(observations, placement):
    """``info["registration"]`` of the method: the mappings, the frame, the per-photo figures and warnings.

    Returns
    -------
    dict
        ``reference``, ``texel_to_photo``, ``texel_size``, ``units``, ``shape``,
        ``photos`` (per photo: name, viewing angle, distance ratio to the
        reference's, reprojection RMS, masked share, camera and light
        positions, seen share, dense correction) and ``warnings``
        (``same_place``).
    """
    mappings, figures = placement.mappings, placement.figures
    centre = np.zeros(3)
    distances = np.linalg.norm(observations.eyes - centre, axis=1)
    directions = observations.eyes / distances[:, None]
    photos, warnings = [], []
    for index, (name, figure) in enumerate(zip(observations.names, figures)):
        angle = math.degrees(math.acos(float(np.clip(directions[index, 2], -1.0, 1.0))))
        photos.append({"name": name, "viewing_angle_deg": round(angle, 2),
                       "distance_ratio": round(float(distances[index] / distances[0]), 4),
                       "camera_position": [round(float(v), 5) for v in observations.eyes[index]],
                       "light_position": [round(float(v), 5) for v in observations.lights[index]],
                       "seen_fraction": round(float((observations.seen[index] > 0).mean()), 4), **figure})
    for i in range(len(photos)):
        for j in range(i):
            apart = math.degrees(math.acos(float(np.clip(directions[i] @ directions[j], -1.0, 1.0))))
            if apart < SAME_PLACE_DEG:
                warnings.append({"code": "same_place", "severity": "warning", "photos": [j, i],
                                 "message": f"Flash photos {j + 1} and {i + 1} were taken from nearly the same place "
                                            f"({apart:.1f} degrees apart): the second adds no new lighting. Take "
                                            f"the shots from around the sample."})
    return {"reference": 0, "texel_to_photo": [[[float(v) for v in row] for row in m] for m in mappings],
            "texel_size": float(observations.texel_size), "units": observations.units,
            "shape": list(observations.shape), "photos": photos, "warnings": warnings}

