"""Random scenes and recordings for the feature tests, built through the public Recording API.

Hypothesis draws the structure (how many objects, which properties, which data is missing,
whether gaze is valid, whether the skeleton tracks the hands) and a seed; numpy draws the
continuous poses from that seed, so distances never tie by accident. Where ties are the
point (a hand inside two boxes, a gaze ray through several), the layout makes them exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from hara.labels import Segments
from hara.recording import GazeStream, Recording
from hara.scene import MOTIVE_UPPER_BODY_JOINTS, PROPERTIES, Scene, SceneObject, Skeleton


@dataclass(frozen=True)
class Layout:
    seed: int
    objects: int
    frames: int
    rate_hz: float
    missing_fraction: float
    gaze: str  # "valid", "none", "gaps"
    skeleton: str  # "full", "no_left_hand", "untracked_right_hand"
    aimed_gaze: bool  # gaze points at object centres, so the ray passes through boxes
    hands_inside: bool  # hands sit at object centres, inside one box or more


@st.composite
def layouts(draw, *, max_objects: int = 6, max_frames: int = 90) -> Layout:
    return Layout(
        seed=draw(st.integers(0, 2**31 - 1)),
        objects=draw(st.integers(1, max_objects)),
        frames=draw(st.integers(1, max_frames)),
        rate_hz=draw(st.sampled_from([30.0, 60.0, 120.0])),
        missing_fraction=draw(st.sampled_from([0.0, 0.0, 0.15, 0.4])),
        gaze=draw(st.sampled_from(["valid", "valid", "none", "gaps"])),
        skeleton=draw(st.sampled_from(["full", "full", "no_left_hand", "untracked_right_hand"])),
        aimed_gaze=draw(st.booleans()),
        hands_inside=draw(st.booleans()),
    )


def random_scene(rng: np.random.Generator, count: int, skeleton: str = "full") -> Scene:
    objects = []
    for i in range(count):
        props = tuple(p for p in PROPERTIES if rng.uniform() < 0.35)
        if i == 0 or rng.uniform() < 0.3:
            props = tuple(p for p in PROPERTIES if p in set(props) | {"plane"})
        size = tuple(float(v) for v in rng.uniform(0.02, 0.6, 3))
        objects.append(SceneObject(body_id=i + 1, name=f"obj{i}", type="thing", shape="cube",
                                   size=size, color=(0.5, 0.5, 0.5, 1.0), properties=props))
    joints = MOTIVE_UPPER_BODY_JOINTS
    left = "LHand"
    if skeleton == "no_left_hand":
        joints = tuple(j for j in joints if j != "LHand")
        left = None
    return Scene(objects=tuple(objects), skeleton=Skeleton(joints=joints, left_hand=left), name="random")


def _quaternions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def random_recording(layout: Layout) -> Recording:
    rng = np.random.default_rng(layout.seed)
    scene = random_scene(rng, layout.objects, layout.skeleton)
    count, frames = layout.objects, layout.frames
    times = 0.37 + np.arange(frames) / layout.rate_hz  # a session need not start at 0
    # Smooth-ish motion: a random start plus a random velocity, so changes are not all noise.
    start = rng.uniform(-0.5, 0.5, (count, 3))
    velocity = rng.uniform(-0.3, 0.3, (count, 3))
    positions = start + velocity * (times - times[0])[:, None, None]
    objects = np.concatenate([positions, _quaternions(rng, (frames, count))], axis=-1)
    missing = rng.uniform(size=(frames, count)) < layout.missing_fraction
    objects[missing] = np.nan
    n_joints = len(scene.skeleton.joints)
    joints = np.concatenate([rng.uniform(-0.8, 0.8, (frames, n_joints, 3)),
                             _quaternions(rng, (frames, n_joints))], axis=-1)
    if layout.hands_inside:
        for role in ("left_hand", "right_hand"):
            j = scene.skeleton.index(getattr(scene.skeleton, role))
            if j is not None:
                target = rng.integers(0, count, frames)
                joints[:, j, :3] = positions[np.arange(frames), target] + rng.uniform(-0.01, 0.01, (frames, 3))
    if layout.skeleton == "untracked_right_hand":
        joints[:, scene.skeleton.index("RHand")] = np.nan
    joints[rng.uniform(size=(frames, n_joints)) < layout.missing_fraction / 2] = np.nan
    return Recording(scene=scene, times_s=times, object_poses=objects, joint_poses=joints,
                     gaze=_gaze(rng, layout, times, positions), labels=_labels(times), source="test")


def _gaze(rng: np.random.Generator, layout: Layout, times: np.ndarray, positions: np.ndarray) -> GazeStream:
    if layout.gaze == "none":
        return GazeStream.empty()
    duration = times[-1] - times[0] + 0.05
    gaze_times = times[0] - 0.01 + np.arange(0.0, duration, 1 / 200) + rng.uniform(0, 1e-3)
    origins = rng.uniform(-1.0, 1.0, (gaze_times.size, 3))
    if layout.aimed_gaze:
        frame = np.clip(np.searchsorted(times, gaze_times), 0, times.size - 1)
        target = positions[frame, rng.integers(0, positions.shape[1], gaze_times.size)]
        target = np.where(np.isfinite(target), target, 0.0)
    else:
        target = rng.uniform(-1.0, 1.0, (gaze_times.size, 3))
    far_points = origins + 4.0 * (target - origins)
    confidence = np.full(gaze_times.size, 0.9)
    if layout.gaze == "gaps":
        confidence[rng.uniform(size=gaze_times.size) < 0.3] = 0.0
    return GazeStream(gaze_times, origins, far_points, confidence)


def _labels(times: np.ndarray) -> Segments:
    end = float(times[-1]) + 0.01
    middle = 0.5 * (float(times[0]) + end)
    return Segments.from_labels([0.0, middle, end], ["null", "reaching"])


def sample_times(rng: np.random.Generator, recording: Recording, count: int) -> np.ndarray:
    """Times inside the recording, on frames and between them, and some before its start."""
    first, last = float(recording.times_s[0]), float(recording.times_s[-1])
    inside = rng.uniform(first - 0.1, last + 0.05, count)
    on_frames = recording.times_s[rng.integers(0, len(recording), max(1, count // 3))]
    return np.concatenate([inside, on_frames])
