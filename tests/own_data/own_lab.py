"""A lab's own data, made here: hands as rigid bodies, no skeleton, no gaze, its own labels, short takes.

Each take repeats idle -> reach -> carry (the right hand reaches the cup, carries it to a new
place and goes back to rest); a take may end with a ``pour`` that only it holds. With
``stand_ins=True`` the two hand bodies are named as the stand-ins of the skeleton's hand
joints (skeleton.rigid_bodies), as docs/own-data.md tells a lab to do; without, they are
plain objects of the scene and nothing tracks the hand joints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hara.labels import LabelVocabulary, Segments
from hara.recording import Recording
from hara.recording_file import write_recording
from hara.scene import Scene, SceneObject, Skeleton

VOCABULARY = LabelVocabulary(("idle", "reach", "carry", "pour"), "idle")
RATE_HZ = 60.0
HAND_IDS = {"LHand": 11, "RHand": 12}
_UPRIGHT = (0.0, 0.0, 0.0, 1.0)


def _object(body_id: int, name: str, size: tuple[float, float, float], properties: tuple[str, ...]) -> SceneObject:
    return SceneObject(body_id, name, name, "cube", size, (0.5, 0.5, 0.5, 1.0), properties)


def own_scene(*, stand_ins: bool) -> Scene:
    """Table, cup and bowl; the hands as rigid bodies 11 and 12, as stand-ins of LHand / RHand or as objects."""
    objects = [_object(1, "table", (0.8, 0.8, 0.02), ("plane", "scrubbable")),
               _object(2, "cup", (0.08, 0.08, 0.1), ("movable", "pourable", "drinkable")),
               _object(3, "bowl", (0.2, 0.2, 0.065), ("movable", "pourto"))]
    if stand_ins:
        skeleton = Skeleton(joints=("LHand", "RHand"), head=None, left_hand="LHand", right_hand="RHand",
                            rigid_bodies=dict(HAND_IDS))
    else:
        objects += [_object(body, name, (0.08, 0.08, 0.04), ()) for name, body in HAND_IDS.items()]
        # No skeleton: the hand joints are named but nothing tracks them (every pose NaN). The
        # recording writer cannot store a joint axis of length 0 (h5py chunks must be positive).
        skeleton = Skeleton(joints=("LHand", "RHand"), head=None, left_hand="LHand", right_hand="RHand")
    return Scene(objects=tuple(objects), skeleton=skeleton, name="own-lab")


def own_take(*, seed: int, cycles: int = 3, stand_ins: bool, final_pour: bool = False,
             actor: str = "", hands_tracked: float = 1.0) -> Recording:
    """One short take (about 6.5 s per cycle), as a recording of :func:`own_scene`.

    ``hands_tracked`` is the fraction of frames (the first ones) in which the hand stand-ins are
    tracked; after it their poses are NaN, as a lost glove's.
    """
    rng = np.random.default_rng(seed)
    scene = own_scene(stand_ins=stand_ins)
    rest_right, rest_left = np.array([0.3, -0.3, 0.85]), np.array([-0.3, -0.3, 0.85])
    cup = np.array([0.1, 0.1, 0.8])
    times, right, cup_track, boundaries, names = [], [], [], [0.0], []
    start = 0.0

    def segment(label: str, duration: float, hand_from: np.ndarray, hand_to: np.ndarray,
                cup_from: np.ndarray, cup_to: np.ndarray) -> None:
        nonlocal start
        steps = int(round(duration * RATE_HZ))
        fraction = (np.arange(steps) / steps)[:, None]
        eased = 0.5 - 0.5 * np.cos(np.pi * fraction)
        times.append(start + np.arange(steps) / RATE_HZ)
        right.append(hand_from + (hand_to - hand_from) * eased)
        cup_track.append(cup_from + (cup_to - cup_from) * eased)
        start += steps / RATE_HZ
        boundaries.append(start)
        names.append(label)

    for _ in range(cycles):
        grasp = cup + np.array([0.0, 0.0, 0.05])
        target = np.array([rng.uniform(-0.2, 0.2), rng.uniform(0.0, 0.25), 0.8])
        segment("idle", rng.uniform(1.5, 2.5), rest_right, rest_right, cup, cup)
        segment("reach", rng.uniform(1.5, 2.0), rest_right, grasp, cup, cup)
        segment("carry", rng.uniform(1.5, 2.0), grasp, target + [0.0, 0.0, 0.05], cup, target)
        segment("idle", 1.0, target + [0.0, 0.0, 0.05], rest_right, target, target)
        cup = target
    if final_pour:
        segment("reach", 1.5, rest_right, cup + [0.0, 0.0, 0.05], cup, cup)
        segment("pour", 2.0, cup + [0.0, 0.0, 0.05], np.array([-0.15, 0.3, 0.9]), cup, np.array([-0.2, 0.3, 0.85]))
    frame_times = np.concatenate(times)
    frames = frame_times.size
    right_track = np.concatenate(right) + rng.normal(0.0, 0.002, (frames, 3))
    left_track = np.repeat(rest_left[None], frames, axis=0) + rng.normal(0.0, 0.002, (frames, 3))
    still = {"table": np.array([0.0, 0.0, 0.75]), "bowl": np.array([-0.2, 0.3, 0.8])}
    positions = {"cup": np.concatenate(cup_track), "LHand": left_track, "RHand": right_track,
                 **{name: np.repeat(at[None], frames, axis=0) for name, at in still.items()}}
    quaternions = np.broadcast_to(np.array(_UPRIGHT), (frames, 4))
    object_poses = np.stack([np.concatenate([positions[o.name], quaternions], axis=1) for o in scene.objects], axis=1)
    joint_poses = np.stack([np.concatenate([positions[j], quaternions], axis=1) for j in scene.skeleton.joints],
                           axis=1)
    joint_poses[int(round(hands_tracked * frames)) if stand_ins else 0:] = np.nan
    labels = Segments.from_labels(boundaries, names, VOCABULARY)
    return Recording(scene=scene, times_s=frame_times, object_poses=object_poses, joint_poses=joint_poses,
                     labels=labels, start_time_unix=1_760_000_000.0 + seed, source="import",
                     metadata={"actor": actor} if actor else {})


def write_takes(folder: Path, *, stand_ins: bool, takes: int = 4, final_pour_in: tuple[int, ...] = (),
                actors: tuple[str, ...] = (), hands_tracked: float = 1.0) -> list[Path]:
    """``takes`` takes as ``take{i}.h5`` in ``folder`` (made); ``actors[i]`` sets take i's actor."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(takes):
        path = folder / f"take{index}.h5"
        actor = actors[index] if index < len(actors) else ""
        write_recording(path, own_take(seed=index, stand_ins=stand_ins, final_pour=index in final_pour_in,
                                       actor=actor, hands_tracked=hands_tracked), force=True)
        paths.append(path)
    return paths
