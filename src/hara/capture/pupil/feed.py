"""What the stand-in Pupil Capture publishes: camera-frame gaze in time order, on the session clock."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hara.capture.pupil.world import (
    DEFAULT_EYE_SEPARATION_M,
    IDENTITY_POSE,
    camera_gaze_from_world,
    headset_poses_at,
    headset_track,
)
from hara.importers.pupil_export import PupilGaze
from hara.recording import Recording


class GazeSource(Protocol):
    """A source of camera-frame gaze for :class:`~hara.capture.pupil.PupilServer`."""

    def batches(self) -> Iterator[PupilGaze]:
        """Batches of camera-frame gaze (mm), timestamps on the session clock (s), in time order.

        Each call starts from the beginning (a restarted server plays again). A source may
        be endless (a simulator making its samples in chunks).
        """
        ...


@dataclass(frozen=True)
class GazeFeed:
    """A recording's gaze as Pupil Capture would have seen it, a :class:`GazeSource`.

    Attributes
    ----------
    gaze : PupilGaze
        Camera frame, mm; ``timestamps_s`` on the session clock, sorted.
    headset : str or None
        The joint or object that carried the headset; None when the recording's scene has
        no tracked headset, in which case the world-frame gaze is published as camera-frame
        gaze under an identity headset pose (only ``eye_in_headset`` applies), so a client
        that uses an identity headset pose and the scene's calibration gets the world gaze back.
    chunk_s : float
        Duration of one batch, seconds.
    """

    gaze: PupilGaze
    headset: str | None
    chunk_s: float = 1.0

    def __len__(self) -> int:
        return len(self.gaze)

    def batches(self) -> Iterator[PupilGaze]:
        times = self.gaze.timestamps_s
        if not times.size:
            return
        edges = np.arange(times[0], times[-1] + self.chunk_s, self.chunk_s)
        bounds = np.unique(np.concatenate([[0], np.searchsorted(times, edges[1:], side="left"), [times.size]]))
        for start, stop in zip(bounds[:-1], bounds[1:], strict=True):
            yield _rows(self.gaze, slice(int(start), int(stop)))

    @classmethod
    def from_recording(
        cls,
        recording: Recording,
        *,
        headset: str | None = None,
        binocular: bool = True,
        eye_separation_m: float = DEFAULT_EYE_SEPARATION_M,
        chunk_s: float = 1.0,
    ) -> GazeFeed:
        """The camera-frame gaze of a recording's world gaze, through its headset's poses.

        Parameters
        ----------
        recording : Recording
        headset : str, optional
            Joint or object carrying the headset; by default the joint standing in for the
            scene's gaze headset, and none (identity pose) when there is no such joint.
        binocular : bool
            Publish ``gaze.3d.01.`` (else ``gaze.3d.0.``).
        eye_separation_m : float
            Distance of the two eye centres of a binocular datum, metres.
        chunk_s : float

        Raises
        ------
        HaraInputError
            When ``headset`` names neither a joint nor an object of the recording.
        """
        gaze = recording.gaze
        track = headset_track(recording, headset=headset)
        if track is None:
            poses = np.tile(np.asarray(IDENTITY_POSE), (len(gaze), 1))
            name = None
        else:
            name, frames = track
            poses = headset_poses_at(recording, frames, gaze.times_s)
        camera = camera_gaze_from_world(
            gaze.times_s, gaze.origins, gaze.far_points, gaze.confidence, poses, recording.scene.eye_in_headset,
            binocular=binocular, eye_separation_m=eye_separation_m, source=recording.source or "recording")
        return cls(camera, name, chunk_s)


def _rows(gaze: PupilGaze, rows: slice) -> PupilGaze:
    return PupilGaze(
        source=gaze.source,
        timestamps_s=gaze.timestamps_s[rows],
        confidence=gaze.confidence[rows],
        gaze_points_mm=gaze.gaze_points_mm[rows],
        eye_centers_mm=gaze.eye_centers_mm[rows],
        gaze_normals=gaze.gaze_normals[rows],
        norm_pos=gaze.norm_pos[rows],
        world_index=gaze.world_index[rows],
    )


__all__ = ["GazeFeed", "GazeSource"]
