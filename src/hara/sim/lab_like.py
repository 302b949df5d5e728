"""Simulated sessions made to look like a lab's own recordings, to try hara as such a lab would.

Beyond the thesis (issue 18). A lab that is not the thesis's tracks a few rigid bodies (the
two hands and some objects) without a skeleton and without gaze, labels its own activities,
and records short takes. :func:`lab_like` turns a simulated session into such takes: the
chosen objects only; the hands as two rigid bodies standing in for the skeleton's hand
joints (as docs/own-data.md tells a lab to set up its scene); no gaze; the labels renamed
(several thesis labels may become one of the lab's, the rest its background); cut into
takes of ``take_s`` seconds, each starting at time 0.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.recording import GazeStream, Recording
from hara.scene import Scene, Skeleton

#: The lab's labels for the thesis's (the rest become the background, ``idle``).
LAB_LABELS: Mapping[str, str] = {"reaching": "approach", "placing": "put", "pouring": "pour", "drinking": "drink"}
LAB_BACKGROUND = "idle"
#: The objects a small lab tracks, by the simulated scene's names.
LAB_OBJECTS: tuple[str, ...] = ("table", "cup", "bowl", "box")
#: Rigid-body ids of the hand bodies.
HAND_BODY_IDS: Mapping[str, int] = {"LHand": 101, "RHand": 102}


def lab_scene(scene: Scene, objects: Sequence[str] = LAB_OBJECTS) -> Scene:
    """``scene`` with only ``objects`` and a skeleton of two hands stood in for by rigid bodies.

    Raises
    ------
    HaraInputError
        When the scene lacks one of ``objects`` or a hand joint.
    """
    missing = [name for name in objects if name not in scene.object_names]
    skeleton = scene.skeleton
    if missing or skeleton.left_hand is None or skeleton.right_hand is None:
        raise HaraInputError(f"The scene {scene.name!r} lacks {missing or 'a hand joint'} for a lab-like scene.")
    kept = tuple(dataclasses.replace(scene.objects[scene.index(name)], lid=None) for name in objects)
    hands = (skeleton.left_hand, skeleton.right_hand)
    lab_skeleton = Skeleton(joints=hands, head=None, left_hand=hands[0], right_hand=hands[1],
                            rigid_bodies={joint: HAND_BODY_IDS.get(joint, 100 + i) for i, joint in enumerate(hands)})
    return Scene(objects=kept, skeleton=lab_skeleton, name=f"{scene.name}-lab-like")


def lab_like(recording: Recording, *, objects: Sequence[str] = LAB_OBJECTS, labels: Mapping[str, str] = LAB_LABELS,
             background: str = LAB_BACKGROUND, take_s: float = 60.0) -> list[Recording]:
    """The takes of a labeled simulated session as a small lab would record them.

    Parameters
    ----------
    recording : Recording
        A simulated session (the thesis's scene, labeled).
    objects : sequence of str
        The objects to keep.
    labels : mapping of str to str
        Thesis label -> the lab's label; every other label becomes ``background``.
    take_s : float
        Length of each take, seconds (the last, shorter part is dropped when under half of it).

    Raises
    ------
    HaraInputError
        When the session has no labels or the scene lacks the objects or hands.
    """
    if recording.labels is None:
        raise HaraInputError("A lab-like session needs a labeled simulated session.")
    scene = recording.scene
    lab = lab_scene(scene, objects)
    columns = [scene.index(name) for name in objects]
    hands = [int(i) for i in (scene.skeleton.index(joint) for joint in lab.skeleton.joints) if i is not None]
    names = tuple(dict.fromkeys([background, *labels.values()]))
    vocabulary = LabelVocabulary(names, background)
    source = recording.labels
    renamed = [labels.get(name, background) for name in source.labels]
    takes = []
    start, end = float(recording.times_s[0]), float(recording.times_s[-1])
    for begin in np.arange(start, end, take_s):
        stop = min(begin + take_s, end)
        if stop - begin < 0.5 * take_s:
            break
        window = recording.window(begin, stop)
        inside = (source.ends_s > begin) & (source.starts_s < stop)
        bounds = np.clip(np.concatenate([source.starts_s[inside], [source.ends_s[inside][-1]]]), begin, stop)
        take_labels = Segments.from_labels(bounds - begin, [n for n, i in zip(renamed, inside, strict=True) if i],
                                           vocabulary)
        takes.append(Recording(scene=lab, times_s=window.times_s - begin,
                               object_poses=window.object_poses[:, columns], joint_poses=window.joint_poses[:, hands],
                               gaze=GazeStream.empty(), labels=take_labels,
                               start_time_unix=recording.start_time_unix + begin, source="lab-like",
                               metadata={**recording.metadata, "take_start_s": f"{begin:g}"}))
    return takes
