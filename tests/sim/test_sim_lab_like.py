"""Simulated sessions made to look like a small lab's takes (issue 18)."""

from __future__ import annotations

import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.recording_file import read_recording
from hara.sim.lab_like import HAND_BODY_IDS, lab_like


def test_takes_keep_the_chosen_bodies_stand_in_hands_no_gaze_and_the_lab_labels(sim_dir):
    session = read_recording(sim_dir / "session_000.h5")
    takes = lab_like(session, take_s=10.0)
    assert len(takes) == int(session.duration_s // 10.0) or len(takes) == int(session.duration_s // 10.0) + 1
    scene = takes[0].scene
    assert scene.object_names == ("table", "cup", "bowl", "box")
    assert scene.skeleton.joints == ("LHand", "RHand") and scene.skeleton.head is None
    assert dict(scene.skeleton.rigid_bodies) == dict(HAND_BODY_IDS)
    cup, hand = session.scene.index("cup"), session.scene.skeleton.index("RHand")
    for k, take in enumerate(takes):
        begin = 10.0 * k + float(session.times_s[0])
        assert take.times_s[0] >= 0.0 and take.duration_s <= 10.0 and len(take.gaze) == 0
        frame = int(np.searchsorted(session.times_s, begin))
        np.testing.assert_array_equal(take.object_poses[0, 1], session.object_poses[frame, cup])
        np.testing.assert_array_equal(take.joint_poses[0, 1], session.joint_poses[frame, hand])
        labels = take.labels
        assert labels.boundaries_s[0] == pytest.approx(0.0)
        assert take.times_s[-1] <= labels.boundaries_s[-1] <= 10.0 + 1e-9
        assert set(labels.labels) <= {"idle", "approach", "put", "pour", "drink"}
    # A thesis label maps to the lab's at every time; the others became the background.
    mapping = {"reaching": "approach", "placing": "put", "pouring": "pour", "drinking": "drink"}
    for t in (3.3, 17.2, 25.0):
        k = int(t // 10.0)
        thesis = session.labels.labels[int(np.searchsorted(session.labels.boundaries_s, t + session.times_s[0],
                                                           side="right")) - 1]
        lab = takes[k].labels.labels[int(np.searchsorted(takes[k].labels.boundaries_s, t - 10.0 * k,
                                                         side="right")) - 1]
        assert lab == mapping.get(thesis, "idle")


def test_a_session_without_labels_or_objects_is_refused(sim_dir):
    session = read_recording(sim_dir / "session_000.h5")
    with pytest.raises(HaraInputError, match="needs a labeled simulated session"):
        lab_like(session.with_labels(None))
    with pytest.raises(HaraInputError, match="lacks \\['kettle'\\]"):
        lab_like(session, objects=("cup", "kettle"))
