"""Live sources for the recorder: NatNet mapped to a scene, Pupil gaze into the world, a scene from Motive's.

:class:`NatNetMocap` turns a :class:`~hara.capture.natnet.client.NatNetClient`'s frames into
:class:`~hara.capture.recorder.MocapFrames` of a scene, re-reading the mapping from rigid-body
ids and skeleton bones to the scene's objects and joints whenever Motive sends new model
definitions. :func:`scene_from_definitions` is the scene a recording gets when the user names
none: every rigid body a 5 cm box, the first skeleton's bones its joints.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.capture.natnet import ModelDefinitions
from hara.capture.natnet.client import NatNetClient
from hara.capture.natnet.scene_frames import HEADSET_NAME, SceneMapping
from hara.capture.pupil.client import PupilClient
from hara.capture.pupil.protocol import GazeDatum
from hara.capture.pupil.world import IDENTITY_POSE, pupil_gaze_from_datums, world_gaze_rays
from hara.capture.recorder import GazeSamples, HeadsetTrack, MocapFrames
from hara.errors import HaraInputError
from hara.scene import Scene, SceneObject, Skeleton

#: The box an unknown rigid body gets in a scene made from Motive's definitions, metres.
UNKNOWN_BODY_SIZE_M = 0.05
_GREY = (0.6, 0.6, 0.6, 1.0)
#: Most frames :class:`ArrivalClock` takes at once (what bounds its arrays when a long backlog comes).
_BATCH_FRAMES = 1024
FloatArray = NDArray[np.float64]


def _bone_joint(name: str, skeleton: str) -> str:
    prefix = f"{skeleton}_"
    return name[len(prefix):] if name.startswith(prefix) else name


def scene_from_definitions(definitions: ModelDefinitions, *, name: str = "natnet") -> tuple[Scene, list[str]]:
    """A scene of Motive's rigid bodies and skeleton, and the notes to tell the user (once).

    Every rigid body becomes an object: a grey 5 cm box without properties (the features and
    anticipation then know nothing about it: give a scene file for that). The first skeleton's
    bones become the joints, named as Motive names them (its template's Head, LHand, RHand are
    the joints the features use).

    Raises
    ------
    HaraInputError
        When the definitions hold no rigid body and no skeleton.
    """
    bodies = [b for b in definitions.rigid_bodies if b.name != HEADSET_NAME]
    skeletons = definitions.skeletons
    if not bodies and not skeletons:
        raise HaraInputError("Motive's model definitions hold no rigid body and no skeleton: nothing to record. "
                             "Check that the bodies are selected for streaming in Motive.")
    size = (UNKNOWN_BODY_SIZE_M,) * 3
    objects = tuple(SceneObject(body_id=int(b.id), name=b.name or f"body{b.id}", type="unknown", shape="cube",
                                size=size, color=_GREY, properties=()) for b in bodies)
    notes = []
    if objects:
        notes.append(f"no scene file given: {len(objects)} rigid bodies recorded as {UNKNOWN_BODY_SIZE_M * 100:.0f} cm "
                     f"boxes without properties ({', '.join(o.name for o in objects)}); give --scene for real shapes")
    if skeletons:
        first = skeletons[0]
        joints = tuple(_bone_joint(bone.name, first.name) for bone in first.bones)
        skeleton = Skeleton(joints=joints, head="Head" if "Head" in joints else None,
                            left_hand="LHand" if "LHand" in joints else None,
                            right_hand="RHand" if "RHand" in joints else None)
    else:
        skeleton = Skeleton(joints=(), head=None, left_hand=None, right_hand=None)
        notes.append("Motive streams no skeleton: the recording has no joints")
    return Scene(objects=objects, skeleton=skeleton, name=name), notes


class ArrivalClock:
    """Host times of a device's frames: its own timestamps plus the smallest delay seen lately.

    A frame's arrival time is its device time plus the device-to-host offset plus a delay
    (network, and the scheduling of the receiving thread, which on a busy machine holds
    frames back and hands them on in bursts). The smallest ``arrival - device time`` over the
    last ``window_s`` is the offset with the least delay in it; the device's own spacing of
    frames is kept, so bursts do not leave gaps in the recording. A device clock that jumps
    (Motive restarted) starts the estimate afresh.
    """

    def __init__(self, *, window_s: float = 2.0, jump_s: float = 0.5) -> None:
        self.window_s = window_s
        self.jump_s = jump_s
        self._arrivals = np.zeros(0)
        self._delays = np.zeros(0)
        self._last_device_s = -np.inf

    def host_times(self, arrival_s: npt.ArrayLike, device_s: npt.ArrayLike) -> NDArray[np.float64]:
        """Host times (n,) of frames that arrived at ``arrival_s`` with device times ``device_s`` (n,), in order."""
        arrivals = np.asarray(arrival_s, dtype=np.float64).reshape(-1)
        devices = np.asarray(device_s, dtype=np.float64).reshape(arrivals.size)
        out = np.empty_like(arrivals)
        start = 0
        while start < arrivals.size:  # once, unless the device clock jumps within the batch or it is long
            part = slice(start, start + _BATCH_FRAMES)
            start += self._host_times_until_jump(arrivals[part], devices[part], out[part])
        return out

    def _host_times_until_jump(self, arrivals: FloatArray, devices: FloatArray, out: FloatArray) -> int:
        """Fill ``out`` up to the first frame where the device clock jumps (after which the estimate starts
        afresh); the number of frames filled."""
        delays = arrivals - devices
        history = self._arrivals.size
        all_arrivals = np.concatenate([self._arrivals, arrivals])
        all_delays = np.concatenate([self._delays, delays])
        # Frame i's window runs from the first frame that arrived within window_s before it up to it: the least
        # delay of the history's part (suffix minima) and of the batch's part (prefix minima).
        first = np.searchsorted(all_arrivals, arrivals - self.window_s, side="left")
        history_least = np.append(np.minimum.accumulate(self._delays[::-1])[::-1], np.inf)
        least = np.minimum(history_least[np.minimum(first, history)], np.minimum.accumulate(delays))
        late = np.flatnonzero(first > history)  # a batch longer than the window: its start lies in the batch
        if late.size:
            inside = (np.arange(arrivals.size) >= (first[late] - history)[:, None]) & (
                np.arange(arrivals.size) <= late[:, None])
            least[late] = np.where(inside, delays, np.inf).min(axis=1)
        # The jump test of frame i compares with the window as frame i - 1 left it.
        before = np.concatenate([[self._delays.min() if history else np.nan], least[:-1]])
        previous_device = np.concatenate([[self._last_device_s], devices[:-1]])
        jumped = (devices < previous_device) | (np.abs(delays - before) > self.jump_s)
        jumps = np.flatnonzero(jumped)
        if jumps.size and jumps[0] == 0:  # the clock jumped at the first frame: start afresh there
            self._arrivals, self._delays, self._last_device_s = np.zeros(0), np.zeros(0), -np.inf
            return self._host_times_until_jump(arrivals, devices, out)
        filled = int(jumps[0]) if jumps.size else arrivals.size
        out[:filled] = devices[:filled] + least[:filled]
        keep = slice(int(first[filled - 1]), history + filled)
        self._arrivals, self._delays = all_arrivals[keep], all_delays[keep]
        self._last_device_s = float(devices[filled - 1])
        return filled


class NatNetMocap:
    """A :class:`NatNetClient`'s frames as the recorder's :class:`~hara.capture.recorder.MocapSource` of ``scene``.

    Frames get host times from Motive's timestamps and the least delay seen (:class:`ArrivalClock`).
    """

    def __init__(self, client: NatNetClient, scene: Scene) -> None:
        self.client = client
        self.scene = scene
        self.clock = ArrivalClock()
        self._definitions_seen = -1
        self._mapping = SceneMapping.from_definitions(scene, client.definitions)

    @property
    def alive(self) -> bool:
        """Frames arrived within the client's reconnect time."""
        last = getattr(self.client, "last_frame_s", None)
        if last is None:
            return self.client.frames_received > 0
        return bool(self.client.clock() - last < self.client.reconnect_after_s)

    def poll(self) -> MocapFrames:
        received = self.client.poll()
        if self.client.definitions_received != self._definitions_seen:
            self._definitions_seen = self.client.definitions_received
            self._mapping = SceneMapping.from_definitions(self.scene, self.client.definitions)
        frames = [r.frame for r in received]
        headset = self.scene.headset_id
        object_poses, joint_poses, headset_poses = self._mapping.poses_of_frames(frames, headset_id=headset)
        device_times = np.array([frame.timestamp_s for frame in frames], dtype=np.float64)
        arrivals = np.array([r.host_time_s for r in received], dtype=np.float64)
        return MocapFrames(
            host_times_s=self.clock.host_times(arrivals, device_times),
            frame_numbers=np.array([frame.frame_number for frame in frames], dtype=np.int64),
            device_times_s=device_times,
            object_poses=object_poses,
            joint_poses=joint_poses,
            headset_poses=headset_poses if headset is not None else None,
        )

    def counters(self) -> dict[str, int]:
        client = self.client
        return {"received": client.frames_received, "dropped": client.frames_dropped, "bad": client.packets_bad,
                "reconnects": client.reconnects}


class PupilGaze:
    """A :class:`~hara.capture.pupil.PupilClient`'s gaze as the recorder's :class:`~hara.capture.recorder.GazeSource`.

    Each datum carries its Pupil timestamp moved to the host clock (the client's clock-offset
    estimate). It is placed in the world through the headset's pose at its time, from the
    motion-capture stream, and the scene's calibration ``eye_in_headset``, as the Pupil
    importer does; a datum newer than the newest headset pose waits for it (gaze that
    arrives before its motion capture), one older than the track's memory is dropped
    and counted, and so is one stamped later than now by more than ``wait_s`` (``ahead``: its
    clock offset cannot be right). Samples are placed in batches of ``batch_s`` (default 0.1 s). A scene without a headset takes the gaze as being in the world frame already.
    """

    def __init__(self, client: PupilClient, scene: Scene, *, wait_s: float = 0.5, batch_s: float = 0.1) -> None:
        self.client = client
        self.scene = scene
        self.wait_s = wait_s
        self.batch_s = batch_s
        self.unplaced = 0
        self.ahead = 0
        self._pending: list[GazeDatum] = []

    @property
    def alive(self) -> bool:
        return bool(self.client.alive)

    def poll(self, headset: HeadsetTrack) -> GazeSamples:
        self._pending += self.client.poll()
        if not self._pending:
            return _no_gaze()
        now = self.client.clock()
        times = np.array([d.host_time_s for d in self._pending], dtype=np.float64)
        ahead = times > now + self.wait_s  # not yet arrived, by its stamp: a wrong clock offset
        if ahead.any():  # dropped and counted: waiting for them would hold everything after them
            self.ahead += int(np.count_nonzero(ahead))
            self._pending = [d for d, late in zip(self._pending, ahead, strict=True) if not late]
            times = times[~ahead]
        # Samples are placed ``batch_s`` at a time: the placement's cost is per call, not per sample.
        if not times.size or times[0] > now - self.batch_s:
            return _no_gaze()
        if self.scene.headset_id is None:
            ready = np.ones(times.size, dtype=bool)
            poses = np.tile(IDENTITY_POSE, (times.size, 1))
        else:
            newest = headset.newest_s
            # Wait for the headset pose unless motion capture is silent for longer than wait_s.
            ready = (times <= newest) | (times < now - self.wait_s)
            poses = headset.at(times)
        datums = [d for d, r in zip(self._pending, ready, strict=True) if r]
        self._pending = [d for d, r in zip(self._pending, ready, strict=True) if not r]
        if not datums:
            return _no_gaze()
        rows = np.flatnonzero(ready)
        gaze = pupil_gaze_from_datums(datums, times_s=times[rows])
        origins, far_points = world_gaze_rays(gaze, poses[rows], self.scene.eye_in_headset)
        placed = np.isfinite(origins).all(axis=1) & np.isfinite(far_points).all(axis=1)
        self.unplaced += int(np.count_nonzero(~placed))
        device = np.array([d.timestamp_s for d in datums], dtype=np.float64)
        return GazeSamples(times[rows][placed], origins[placed], far_points[placed], gaze.confidence[placed],
                           device[placed])

    def counters(self) -> dict[str, int]:
        client = self.client
        return {"received": client.received, "below_confidence": client.below_confidence, "bad": client.bad_messages,
                "dropped": client.dropped, "reconnects": client.reconnects, "held": client.held,
                "unplaced": self.unplaced, "ahead": self.ahead}


def _no_gaze() -> GazeSamples:
    return GazeSamples(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))


__all__ = ["UNKNOWN_BODY_SIZE_M", "ArrivalClock", "NatNetMocap", "PupilGaze", "scene_from_definitions"]
