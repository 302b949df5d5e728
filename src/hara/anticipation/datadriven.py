"""A data-driven sampler: future motion drawn from training sessions near the current state.

Beyond the thesis. Every training sample (10 Hz) stores how the scene went on over the
next horizon: the hand that moved most and, when an object within 20 cm of a hand moved
with it, that object; their displacement and rotation relative to the sample's own poses;
and the label at the horizon. A query describes the current state the same way
(:func:`state_descriptors`: hand-object distances, hand and object speeds, object tilts),
takes the ``neighbours`` nearest training states, and replays their motion from the current
poses: positions shifted by the stored displacement, orientations turned by the stored
rotation (world frame, so it assumes the lab's layout is the same across sessions). Each
replayed future carries the label its training sample had at the horizon; the recognizer
scores them as it scores the hand-made ones, and the null trajectory is always added.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara import geometry
from hara.anticipation.samplers import null_trajectory
from hara.anticipation.state import HOLD_DISTANCE_M, MOTION_LOOKBACK_S, SceneState
from hara.anticipation.trajectories import MOVES, Trajectories
from hara.data.datasets import Dataset
from hara.errors import HaraInputError
from hara.features.frames import frame_indices_at
from hara.scene import Scene

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_NEIGHBOURS = 40
#: An object counts as moved along when its centre travels at least this far within the horizon, metres.
MOVED_M = 0.03


def future_rows(session_ids: npt.ArrayLike, times_s: npt.ArrayLike, horizon_s: float) -> IntArray:
    """For each sample the row of the same session's sample ``horizon_s`` later, -1 where there is none.

    Samples of a session lie on a regular grid in time order (a dataset's 10 Hz samples);
    a sample within half a grid step of ``time + horizon_s`` counts.
    """
    sessions = np.asarray(session_ids, dtype=np.int64)
    times_all = np.asarray(times_s, dtype=np.float64)
    out = np.full(times_all.size, -1, dtype=np.int64)
    step = float(np.median(np.diff(times_all))) if times_all.size > 1 else 0.1
    for session in np.unique(sessions):
        rows = np.flatnonzero(sessions == session)
        times = times_all[rows]
        target = times + horizon_s
        index = np.clip(np.searchsorted(times, target - step / 2), 0, times.size - 1)
        found = np.abs(times[index] - target) <= step / 2
        out[rows[found]] = rows[index[found]]
    return out


def state_descriptors(scene: Scene, objects: npt.ArrayLike, objects_before: npt.ArrayLike, joints: npt.ArrayLike,
                      joints_before: npt.ArrayLike) -> FloatArray:
    """Descriptors of states for nearest-neighbour search, shape (S, D), metres and m/s-like units.

    Hand-object box distances (clipped at 1 m), hand and object displacements over the last
    250 ms times 4, and object tilts in half turns; untracked values become 1 m or 0.
    """
    o, ob = np.asarray(objects, dtype=np.float64), np.asarray(objects_before, dtype=np.float64)
    j, jb = np.asarray(joints, dtype=np.float64), np.asarray(joints_before, dtype=np.float64)
    skeleton = scene.skeleton
    hands = [i for i in (skeleton.index(skeleton.left_hand), skeleton.index(skeleton.right_hand)) if i is not None]
    scale = 1.0 / MOTION_LOOKBACK_S  # displacement over 250 ms times 4: metres per second
    parts = []
    if hands:
        points = j[:, hands, :3]
        distance = geometry.point_box_distances(points[:, :, None, :], o[:, None], scene.sizes[None, None])
        parts.append(np.nan_to_num(np.minimum(distance, 1.0), nan=1.0).reshape(o.shape[0], -1))
        parts.append(np.nan_to_num(np.clip((j[:, hands, :3] - jb[:, hands, :3]) * scale, -2, 2)).reshape(o.shape[0], -1))
    parts.append(np.nan_to_num(np.clip((o[..., :3] - ob[..., :3]) * scale, -2, 2)).reshape(o.shape[0], -1))
    parts.append(np.nan_to_num(geometry.tilt_angles(o[..., 3:]) / np.pi))
    return np.concatenate(parts, axis=1)


@dataclass(frozen=True)
class MotionLibrary:
    """Training states, their future motion and future labels; a :data:`~hara.anticipation.anticipator.Sampler`.

    Attributes
    ----------
    scene : Scene
    descriptors : ndarray of float32, shape (M, D)
    activities : tuple of str
        The label at the horizon of each stored sample (names of the training vocabulary).
    moves, object_index, hand : ndarray of int64, shape (M,)
        As in :class:`~hara.anticipation.trajectories.Trajectories`.
    displacements : ndarray of float32, shape (M, F, 3)
    rotations : ndarray of float32, shape (M, F, 4)
        World-frame changes of the moving item's pose at ``times_s`` after the sample.
    times_s : ndarray, shape (F,)
    horizon_s : float
    source_sessions : ndarray of int64, shape (M,)
        Where each stored motion comes from: the training dataset's session index ...
    source_times_s : ndarray, shape (M,)
        ... and the sample time in it.
    neighbours : int
    """

    scene: Scene
    descriptors: NDArray[np.float32]
    activities: tuple[str, ...]
    moves: IntArray
    object_index: IntArray
    hand: IntArray
    displacements: NDArray[np.float32]
    rotations: NDArray[np.float32]
    times_s: FloatArray
    horizon_s: float
    source_sessions: IntArray
    source_times_s: FloatArray
    neighbours: int = DEFAULT_NEIGHBOURS

    def __len__(self) -> int:
        return len(self.activities)

    @classmethod
    def from_dataset(cls, train: Dataset, times_s: npt.ArrayLike, horizon_s: float, *,
                     neighbours: int = DEFAULT_NEIGHBOURS) -> MotionLibrary:
        """The library of a training split's samples (each session file is read once).

        Raises
        ------
        HaraInputError
            When no training sample has a label ``horizon_s`` later, or sessions differ in scene objects.
        """
        times = np.asarray(times_s, dtype=np.float64)
        future = future_rows(train.session_ids, train.times_s, horizon_s)
        parts: list[tuple[FloatArray, list[str], IntArray, IntArray, IntArray, FloatArray, FloatArray]] = []
        sources: list[IntArray] = []
        scene: Scene | None = None
        for session in np.unique(train.session_ids):
            rows = np.flatnonzero((train.session_ids == session) & (future >= 0))
            if rows.size == 0:
                continue
            recording = train.recording(int(session), purpose="to learn motion from")
            if scene is None:
                scene = recording.scene
            elif recording.scene.object_names != scene.object_names:
                raise HaraInputError(f"{train.sessions[int(session)].path}: its objects "
                                     f"{list(recording.scene.object_names)} differ from "
                                     f"the other sessions' {list(scene.object_names)}.")
            labels = [train.vocabulary.names[i] for i in train.label_ids[future[rows]]]
            parts.append((*_session_motion(recording, train.times_s[rows], times), labels))  # type: ignore[arg-type]
            sources.append(rows)
        if scene is None or not parts:
            raise HaraInputError(f"No training sample has a label {horizon_s:g} s later to learn motion from.")
        descriptors, moves, objects, hands, displacements, rotations, labels = (
            [p[i] for p in parts] for i in range(7))
        return cls(scene=scene, descriptors=np.concatenate(descriptors).astype(np.float32),
                   activities=tuple(a for chunk in labels for a in chunk), moves=np.concatenate(moves),
                   object_index=np.concatenate(objects), hand=np.concatenate(hands),
                   displacements=np.concatenate(displacements).astype(np.float32),
                   rotations=np.concatenate(rotations).astype(np.float32), times_s=times,
                   horizon_s=float(horizon_s), source_sessions=train.session_ids[np.concatenate(sources)],
                   source_times_s=train.times_s[np.concatenate(sources)], neighbours=neighbours)

    def nearest(self, descriptor: npt.ArrayLike, count: int) -> IntArray:
        """Indices of the ``count`` stored states nearest ``descriptor`` (D,), nearest first."""
        d = np.sum((self.descriptors - np.asarray(descriptor, dtype=np.float32)[None]) ** 2, axis=1)
        count = min(count, d.size)
        part = np.argpartition(d, count - 1)[:count]
        return part[np.argsort(d[part], kind="stable")].astype(np.int64)

    def __call__(self, state: SceneState, rng: np.random.Generator, times_s: FloatArray, horizon_s: float,
                 activities: tuple[str, ...]) -> Trajectories:
        """Replayed futures of the nearest training states, then the null trajectory."""
        if state.scene.object_names != self.scene.object_names:
            raise HaraInputError(f"The motion library was built on a scene with the objects "
                                 f"{list(self.scene.object_names)}; this one has {list(state.scene.object_names)}.")
        if np.shape(times_s) != self.times_s.shape or not np.allclose(times_s, self.times_s) or \
                abs(horizon_s - self.horizon_s) > 1e-9:
            raise HaraInputError(f"The motion library holds {self.horizon_s:g} s of motion; the anticipator asks "
                                 f"for {horizon_s:g} s. Build the library with the anticipator's horizon.")
        descriptor = state_descriptors(state.scene, state.objects[None], state.objects_before[None],
                                       state.joints[None], state.joints_before[None])[0]
        picked = self.nearest(descriptor, self.neighbours)
        moves, objects, hands = self.moves[picked], self.object_index[picked].copy(), self.hand[picked].copy()
        # An object moves again only if it is in hand now; otherwise the hand moves alone.
        held = {c.object_index: c.hand for c in state.candidates()}
        by_object = moves == MOVES.index("object")
        for row in np.flatnonzero(by_object):
            if int(objects[row]) in held:
                hands[row] = held[int(objects[row])]
            else:
                moves[row] = MOVES.index("hand")
        tracked_hands = set(state.hands)
        keep = np.array([int(h) in tracked_hands for h in hands], dtype=bool)
        picked, moves, objects, hands = picked[keep], moves[keep], objects[keep], hands[keep]
        start = np.where((moves == MOVES.index("object"))[:, None], state.objects[objects], state.joints[hands])
        positions = start[:, None, :3] + self.displacements[picked]
        orientations = geometry.compose_quaternions(self.rotations[picked].astype(np.float64), start[:, None, 3:])
        replayed = Trajectories(tuple(self.activities[i] for i in picked), moves,
                                np.where(moves == MOVES.index("object"), objects, -1), hands, times_s,
                                np.concatenate([positions, orientations], axis=-1))
        return Trajectories.concat([replayed, null_trajectory(times_s)], times_s)


def _session_motion(recording: object, sample_times_s: FloatArray, times_s: FloatArray) -> tuple[
        FloatArray, IntArray, IntArray, IntArray, FloatArray, FloatArray]:
    """Descriptors and future motion of one session's samples (vectorized over samples)."""
    from hara.recording import Recording

    assert isinstance(recording, Recording)
    scene = recording.scene
    now = frame_indices_at(recording.times_s, sample_times_s)
    before = frame_indices_at(recording.times_s, sample_times_s - MOTION_LOOKBACK_S)
    before = np.where(before < 0, now, before)
    later = frame_indices_at(recording.times_s, sample_times_s[:, None] + times_s[None, :])
    o, j = recording.object_poses, recording.joint_poses
    descriptors = state_descriptors(scene, o[now], o[before], j[now], j[before])
    skeleton = scene.skeleton
    hands = np.array([i for i in (skeleton.index(skeleton.left_hand), skeleton.index(skeleton.right_hand))
                      if i is not None], dtype=np.int64)
    count = sample_times_s.size
    if hands.size == 0:
        raise HaraInputError(f"The scene {scene.name!r} tracks no hands to learn motion from.")
    hand_travel = np.linalg.norm(j[later][:, -1][:, hands, :3] - j[now][:, hands, :3], axis=-1)  # (S, H)
    best_hand = hands[np.argmax(np.nan_to_num(hand_travel, nan=-1.0), axis=1)]
    rows = np.arange(count)
    hand_points = j[now][rows, best_hand, :3]
    distance = geometry.point_box_distances(hand_points[:, None, :], o[now], scene.sizes[None])  # (S, N)
    movable = np.zeros(len(scene.objects), dtype=bool)
    movable[list(scene.with_properties("movable")) + list(scene.with_properties("openable"))] = True
    travel = np.linalg.norm(o[later][:, -1][..., :3] - o[now][..., :3], axis=-1)  # (S, N)
    eligible = movable[None] & (np.nan_to_num(distance, nan=np.inf) <= HOLD_DISTANCE_M) & (
        np.nan_to_num(travel, nan=0.0) >= MOVED_M)
    carried = np.where(eligible.any(axis=1), np.argmax(np.where(eligible, travel, -1.0), axis=1), -1)
    moves = np.where(carried >= 0, MOVES.index("object"), MOVES.index("hand")).astype(np.int64)
    start = np.where((carried >= 0)[:, None], o[now][rows, np.maximum(carried, 0)], j[now][rows, best_hand])
    future = np.where((carried >= 0)[:, None, None], o[later][rows, :, np.maximum(carried, 0)],
                      j[later][rows, :, best_hand])
    displacement = np.nan_to_num(future[..., :3] - start[:, None, :3])
    rotation = geometry.compose_quaternions(future[..., 3:], geometry.invert_quaternions(start[:, None, 3:]))
    rotation = np.where(np.isfinite(rotation).all(axis=-1, keepdims=True), rotation, [0.0, 0.0, 0.0, 1.0])
    return descriptors, moves, carried.astype(np.int64), best_hand, displacement, rotation
