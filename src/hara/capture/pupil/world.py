"""Pupil's camera-frame gaze and hara's world-frame gaze rays, both ways.

Forward, exactly as the Pupil importer does (:mod:`hara.importers.pupil`): the rays of
:func:`hara.importers.pupil_export.gaze_rays_in_camera` (origin at the mean eye centre, towards
``gaze_point_3d``, far point ``far_distance_m`` along it) carried into the world by
``p_world = world_from_headset(t) * eye_in_headset * p_camera``. Backward, for the stand-in
Pupil Capture: a world ray and the headset pose at its time give the camera-frame eye centre(s)
and gaze point that the forward way turns back into the same ray.

Batches of datums are :class:`~hara.importers.pupil_export.PupilGaze` (arrays, mm, camera
frame), so live gaze and Pupil Player exports take one path to the world.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.capture.pupil.protocol import BaseDatum, GazeDatum, topic_for_eyes
from hara.errors import HaraInputError
from hara.geometry import inverse_transform_points, transform_points
from hara.importers.pupil import HEADSET_MAX_GAP_FRAMES
from hara.importers.pupil_export import DEFAULT_FAR_DISTANCE_M, PupilGaze, gaze_rays_in_camera
from hara.recording import GazeStream, Recording
from hara.timing import poses_at_times

#: The stand-in's distance between the eye centres of a binocular datum, metres.
DEFAULT_EYE_SEPARATION_M = 0.064
#: A nominal Pupil world camera (1280 x 720 pixels, focal length in pixels) for ``norm_pos``.
_IMAGE_SIZE_PX, _FOCAL_PX = (1280.0, 720.0), 800.0
IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def pupil_gaze_from_datums(
    datums: Sequence[GazeDatum],
    *,
    times_s: npt.ArrayLike | None = None,
    source: str = "pupil-capture",
) -> PupilGaze:
    """A batch of gaze datums as arrays, in the order given.

    Parameters
    ----------
    datums : sequence of GazeDatum
    times_s : array_like, shape (G,), optional
        The batch's timestamps, seconds; by default the datums' Pupil timestamps
        (pass ``[d.host_time_s for d in datums]`` for the host clock).
    source : str
        What the batch came from.

    Returns
    -------
    PupilGaze
        Camera frame, mm; NaN eye centres and normals for an eye a datum does not use.
    """
    count = len(datums)
    centers = np.full((count, 2, 3), np.nan)
    normals = np.full((count, 2, 3), np.nan)
    for row, datum in enumerate(datums):  # datums arrive one by one; the arithmetic below is vectorized
        for eye in datum.eyes:
            centers[row, eye] = datum.eye_centers_3d_mm[eye]
            normals[row, eye] = datum.gaze_normals_3d[eye]
    times = (np.array([d.timestamp_s for d in datums], dtype=np.float64) if times_s is None
             else np.asarray(times_s, dtype=np.float64).reshape(count))
    return PupilGaze(
        source=source,
        timestamps_s=times,
        confidence=np.array([d.confidence for d in datums], dtype=np.float64).reshape(count),
        gaze_points_mm=np.array([d.gaze_point_3d_mm for d in datums], dtype=np.float64).reshape(count, 3),
        eye_centers_mm=centers,
        gaze_normals=normals,
        norm_pos=np.array([d.norm_pos for d in datums], dtype=np.float64).reshape(count, 2),
        world_index=np.full(count, -1, dtype=np.int64),
    )


def datums_from_pupil_gaze(gaze: PupilGaze, *, pupil_clock_offset_s: float = 0.0) -> list[GazeDatum]:
    """Gaze datums of a batch, binocular where both eyes have 3D data, else monocular.

    Rows without any 3D eye data or gaze point make no datum. Each datum's ``base_data`` has
    one pupil datum per eye with the datum's timestamp and confidence.

    Parameters
    ----------
    gaze : PupilGaze
    pupil_clock_offset_s : float
        Added to the batch's timestamps: Pupil time = batch time + offset, seconds.
    """
    has_eye = np.asarray(np.isfinite(gaze.eye_centers_mm).all(axis=2) & np.isfinite(gaze.gaze_normals).all(axis=2))
    usable = has_eye.any(axis=1) & np.isfinite(gaze.gaze_points_mm).all(axis=1) & np.isfinite(gaze.timestamps_s)
    norm_pos = np.where(np.isfinite(gaze.norm_pos), gaze.norm_pos, 0.5)
    times = gaze.timestamps_s + pupil_clock_offset_s
    out = []
    for row in np.flatnonzero(usable):
        eyes = tuple(int(e) for e in np.flatnonzero(has_eye[row]))
        centers = [tuple(float(v) for v in gaze.eye_centers_mm[row, e]) if has_eye[row, e] else None for e in (0, 1)]
        normals = [tuple(float(v) for v in gaze.gaze_normals[row, e]) if has_eye[row, e] else None for e in (0, 1)]
        time, confidence = float(times[row]), float(gaze.confidence[row])
        x, y, z = (float(v) for v in gaze.gaze_points_mm[row])
        out.append(GazeDatum(
            topic=topic_for_eyes(eyes),
            timestamp_s=time,
            confidence=confidence,
            norm_pos=(float(norm_pos[row, 0]), float(norm_pos[row, 1])),
            gaze_point_3d_mm=(x, y, z),
            eye_centers_3d_mm=(_vector3(centers[0]), _vector3(centers[1])),
            gaze_normals_3d=(_vector3(normals[0]), _vector3(normals[1])),
            base_data=tuple(BaseDatum(eye, time, confidence) for eye in eyes),
        ))
    return out


def _vector3(values: tuple[float, ...] | None) -> tuple[float, float, float] | None:
    return None if values is None else (values[0], values[1], values[2])


def shift_datum(datum: GazeDatum, offset_s: float) -> GazeDatum:
    """The datum with its timestamps (and those of its base data) moved by ``offset_s`` seconds."""
    return dataclasses.replace(
        datum, timestamp_s=datum.timestamp_s + offset_s,
        base_data=tuple(dataclasses.replace(b, timestamp_s=b.timestamp_s + offset_s) for b in datum.base_data))


def world_gaze_rays(
    gaze: PupilGaze,
    headset_poses: npt.ArrayLike,
    eye_in_headset: npt.ArrayLike,
    *,
    far_distance_m: float = DEFAULT_FAR_DISTANCE_M,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World gaze rays of camera-frame gaze, as the Pupil importer makes them.

    Parameters
    ----------
    gaze : PupilGaze
        Camera frame, mm.
    headset_poses : array_like, shape (G, 7)
        ``world_from_headset`` at each sample's time: position (m), quaternion (x, y, z, w);
        NaN where the headset was not tracked.
    eye_in_headset : array_like, shape (7,)
        The calibration: the eye tracker's (world camera's) frame in the headset's frame.
    far_distance_m : float
        Distance of the far point along the ray, metres.

    Returns
    -------
    origins, far_points : ndarray, shape (G, 3)
        World frame, metres; NaN for samples without 3D eye data or headset pose.
    """
    origins_cam, far_cam = gaze_rays_in_camera(gaze, far_distance_m=far_distance_m)
    headset = np.asarray(headset_poses, dtype=np.float64).reshape(-1, 7)
    calibration = np.asarray(eye_in_headset, dtype=np.float64)
    origins = transform_points(headset, transform_points(calibration, origins_cam))
    far_points = transform_points(headset, transform_points(calibration, far_cam))
    return origins, far_points


def world_gaze_stream(
    gaze: PupilGaze,
    headset_poses: npt.ArrayLike,
    eye_in_headset: npt.ArrayLike,
    *,
    far_distance_m: float = DEFAULT_FAR_DISTANCE_M,
) -> GazeStream:
    """A :class:`~hara.recording.GazeStream` of camera-frame gaze, at the batch's timestamps.

    See :func:`world_gaze_rays` for the parameters.
    """
    origins, far_points = world_gaze_rays(gaze, headset_poses, eye_in_headset, far_distance_m=far_distance_m)
    return GazeStream(gaze.timestamps_s.copy(), origins, far_points, gaze.confidence.copy())


def camera_gaze_from_world(
    times_s: npt.ArrayLike,
    origins: npt.ArrayLike,
    far_points: npt.ArrayLike,
    confidence: npt.ArrayLike,
    headset_poses: npt.ArrayLike,
    eye_in_headset: npt.ArrayLike,
    *,
    binocular: bool = True,
    eye_separation_m: float = DEFAULT_EYE_SEPARATION_M,
    source: str = "hara",
) -> PupilGaze:
    """Camera-frame gaze that :func:`world_gaze_rays` turns back into the given world rays.

    The gaze point is the far point; a binocular sample puts its eye centres
    ``eye_separation_m`` apart along the camera's x axis around the ray's origin (eye 0 at +x),
    each gazing at the gaze point; a monocular one has eye 0 at the origin. The forward way
    restores the origin, and the far point when it lay ``far_distance_m`` from the origin
    (the same ray otherwise).

    Parameters
    ----------
    times_s : array_like, shape (G,)
    origins, far_points : array_like, shape (G, 3)
        World frame, metres.
    confidence : array_like, shape (G,)
    headset_poses : array_like, shape (G, 7)
        ``world_from_headset`` at each sample's time; NaN where not tracked.
    eye_in_headset : array_like, shape (7,)
    binocular : bool
    eye_separation_m : float
    source : str

    Returns
    -------
    PupilGaze
        mm; all NaN (no 3D data) for samples with a non-finite ray or headset pose.
    """
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    count = times.size
    headset = np.asarray(headset_poses, dtype=np.float64).reshape(count, 7)
    calibration = np.asarray(eye_in_headset, dtype=np.float64)
    origin_mm = 1000.0 * inverse_transform_points(calibration, inverse_transform_points(
        headset, np.asarray(origins, dtype=np.float64).reshape(count, 3)))
    point_mm = 1000.0 * inverse_transform_points(calibration, inverse_transform_points(
        headset, np.asarray(far_points, dtype=np.float64).reshape(count, 3)))
    ok = np.isfinite(origin_mm).all(axis=1) & np.isfinite(point_mm).all(axis=1)
    half = np.array([500.0 * eye_separation_m, 0.0, 0.0]) if binocular else np.zeros(3)
    centers = np.stack([origin_mm + half, origin_mm - half], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        towards = point_mm[:, None, :] - centers
        normals = towards / np.linalg.norm(towards, axis=2, keepdims=True)
        norm_pos = _norm_pos(point_mm)
    if not binocular:
        centers[:, 1] = np.nan
        normals[:, 1] = np.nan
    centers[~ok] = np.nan
    normals[~ok] = np.nan
    point_mm[~ok] = np.nan
    return PupilGaze(
        source=source,
        timestamps_s=times.copy(),
        confidence=np.asarray(confidence, dtype=np.float64).reshape(count).copy(),
        gaze_points_mm=point_mm,
        eye_centers_mm=centers,
        gaze_normals=normals,
        norm_pos=norm_pos,
        world_index=np.full(count, -1, dtype=np.int64),
    )


def _norm_pos(points_mm: NDArray[np.float64]) -> NDArray[np.float64]:
    """Pinhole projection into the nominal world camera, normalized, origin bottom-left, clipped to -1..2."""
    z = points_mm[:, 2]
    front = z > 1e-9
    safe_z = np.where(front, z, 1.0)
    u = (_FOCAL_PX * points_mm[:, 0] / safe_z + _IMAGE_SIZE_PX[0] / 2) / _IMAGE_SIZE_PX[0]
    v = 1.0 - (_FOCAL_PX * points_mm[:, 1] / safe_z + _IMAGE_SIZE_PX[1] / 2) / _IMAGE_SIZE_PX[1]
    out = np.clip(np.stack([u, v], axis=1), -1.0, 2.0)
    out[~front] = 0.5
    return np.asarray(out, dtype=np.float64)


def headset_track(recording: Recording, *, headset: str | None = None) -> tuple[str, NDArray[np.float64]] | None:
    """The joint or object whose poses are the headset's, and those poses, shape (T, 7).

    Parameters
    ----------
    recording : Recording
    headset : str, optional
        A joint or object name; by default the joint standing in for the scene's gaze headset.

    Returns
    -------
    (name, poses) or None
        None when no headset is given and the scene names none that a joint stands in for.

    Raises
    ------
    HaraInputError
        When ``headset`` is neither a joint nor an object of the recording.
    """
    scene = recording.scene
    if headset is None:
        stand_ins = [j for j, body in scene.skeleton.rigid_bodies.items() if body == scene.headset_id]
        if scene.headset_id is None or not stand_ins:
            return None
        headset = stand_ins[0]
    if headset in scene.skeleton.joints:
        return headset, recording.joint_poses[:, scene.skeleton.joints.index(headset)]
    if headset in scene.object_names:
        return headset, recording.object_poses[:, scene.index(headset)]
    raise HaraInputError(
        f"The headset {headset!r} is neither a joint ({', '.join(scene.skeleton.joints)}) nor an object "
        f"({', '.join(scene.object_names)}) of the session."
    )


def headset_poses_at(recording: Recording, poses: npt.ArrayLike, times_s: npt.ArrayLike) -> NDArray[np.float64]:
    """A headset track of ``recording`` (shape (T, 7)) at other times, as the importer interpolates it.

    Returns
    -------
    ndarray, shape (Q, 7)
        NaN where the headset was not tracked within ``HEADSET_MAX_GAP_FRAMES`` frame periods.
    """
    track = np.asarray(poses, dtype=np.float64).reshape(-1, 1, 7)
    max_gap = HEADSET_MAX_GAP_FRAMES * recording.frame_period_s
    return poses_at_times(recording.times_s, track, times_s, max_gap_s=max_gap)[:, 0]


__all__ = [
    "DEFAULT_EYE_SEPARATION_M",
    "IDENTITY_POSE",
    "camera_gaze_from_world",
    "datums_from_pupil_gaze",
    "headset_poses_at",
    "headset_track",
    "pupil_gaze_from_datums",
    "shift_datum",
    "world_gaze_rays",
    "world_gaze_stream",
]
