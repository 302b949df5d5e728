"""`hara features` warns in one line when most feature values are invalid."""

from __future__ import annotations

import dataclasses

import numpy as np

from hara.features.store import read_feature_file
from hara.recording import GazeStream
from hara.recording_file import write_recording
from hara_testing import make_recording, run_cli


def test_features_warn_when_most_values_are_invalid(tmp_path, capsys):
    rec = make_recording(600)
    gaze = rec.gaze
    lost = rec.joint_poses.copy()
    lost[60:] = np.nan  # the hands and head are lost after the first tenth
    untracked = dataclasses.replace(
        rec, joint_poses=lost,
        gaze=GazeStream(gaze.times_s, gaze.origins, gaze.far_points, np.zeros_like(gaze.confidence)))
    write_recording(tmp_path / "bad.h5", untracked)
    status, out, err = run_cli(capsys, "features", tmp_path / "bad.h5", "--out", tmp_path / "f.h5", "--no-cache")
    assert status == 0, err
    valid = read_feature_file(tmp_path / "f.h5")[0].features.valid.mean()
    assert valid < 0.5
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"hara: warning: only {100 * valid:.1f} % of the feature values are valid")
    # The hands were tracked for a while: no advice to name stand-ins, but what is missing throughout.
    assert "hara info" in lines[0] and "skeleton.rigid_bodies" not in lines[0]
    assert lines[0].endswith("the data has no gaze (their columns stay missing).")


def test_the_features_warning_names_the_stand_in_fix_only_when_no_hand_is_ever_tracked():
    from hara.data.checks import STAND_IN_FIX, missing_tracking
    from hara.features.schema import svm_schema

    columns = svm_schema(gaze=True).columns
    valid = np.zeros((3, len(columns)), dtype=bool)
    objects_only = [i for i, name in enumerate(columns) if name.endswith(".angle")]
    valid[:, objects_only] = True
    assert missing_tracking(columns, valid) == (f"check the tracking with hara info; no hand is tracked: if the hands "
                                                f"are rigid bodies, {STAND_IN_FIX}; the data has no gaze and no head "
                                                "(their columns stay missing)")
    valid[1] = True
    assert missing_tracking(columns, valid) == "check the tracking with hara info"


def test_features_do_not_warn_when_most_values_are_valid(tmp_path, capsys):
    write_recording(tmp_path / "good.h5", make_recording(600))
    status, out, err = run_cli(capsys, "features", tmp_path / "good.h5", "--out", tmp_path / "f.h5", "--no-cache")
    assert status == 0, err
    assert read_feature_file(tmp_path / "f.h5")[0].features.valid.mean() >= 0.5
    assert "warning" not in err and "wrote features of 1 sessions" in out


def test_features_refuse_when_every_value_is_missing_and_write_nothing(tmp_path, capsys):
    rec = make_recording(600)
    nothing = dataclasses.replace(rec, joint_poses=np.full_like(rec.joint_poses, np.nan),
                                  object_poses=np.full_like(rec.object_poses, np.nan), gaze=GazeStream.empty())
    write_recording(tmp_path / "empty.h5", nothing)
    status, out, err = run_cli(capsys, "features", tmp_path / "empty.h5", "--out", tmp_path / "f.h5", "--no-cache")
    assert status == 2 and not (tmp_path / "f.h5").exists()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "every feature value of" in lines[0] and "nothing was written" in lines[0]
