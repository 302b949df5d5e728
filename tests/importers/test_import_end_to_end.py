"""A session made from a Motive CSV, a Pupil export and a label CSV with its own vocabulary goes
through the rest of hara: `hara labels import`, `hara info`, `hara features`, `hara train` and
`hara evaluate` (the thesis's time split: the first 80 % of the labeled part trains)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from io_test_files import TEST_DATA, random_quaternions, real, write_motive_csv

from hara.cli import main
from hara.models import model_file_info
from hara.recording_file import read_recording

POOL_SCENE = """\
name: pool
objects:
  1: {name: cue_stick, shape: cylinder, size: [0.03, 0.03, 1.45], properties: [movable]}
  2: {name: cue_ball, shape: cylinder, size: [0.057, 0.057, 0.057], properties: [movable]}
skeleton:
  joints: [Hip, Ab, Chest, Neck, Head, LShoulder, LUArm, LFArm, LHand, RShoulder, RUArm, RFArm, RHand]
gaze:
  eye_in_headset: [0.0, 0.05, 0.1, 0.0, 0.0, 0.0, 1.0]
"""
POOL_MAP = """\
bodies:
  Right Hand: {joint: RHand}
  Right Forearm: {joint: RFArm}
  Right Upper Arm: {joint: RUArm}
  Cue Stick: cue_stick
  Cue Ball 1: cue_ball
"""
POOL_LABELS = "start_s,end_s,label\n0.0,4.0,rest\n4.0,9.5,aim\n9.5,10.5,strike\n12.0,20.0,aim\n20.0,21.0,strike\n"


def run(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


def _later_commands(session, tmp_path):
    """The commands after import; `train` and `evaluate` write their results to JSON files."""
    model = tmp_path / f"{session.stem}.hara-model"
    cache = ["--cache-dir", tmp_path / "cache"]
    return [
        ["features", session, "--out", tmp_path / f"{session.stem}_features.h5", *cache],
        ["train", "--model", "svm", "--data", session, "--out", model, "--json", tmp_path / "train.json", *cache],
        ["evaluate", "--model", model, "--data", session, "--json", tmp_path / "evaluate.json", *cache],
    ]


def _go_through_hara(capsys, tmp_path, session, labels_csv, vocabulary, background, *, frames, gaze_samples,
                     gaze_valid):
    status, out, err = run(capsys, "labels", "import", session, labels_csv, "--labels", vocabulary,
                           "--background", background)
    assert status == 0, err
    status, out, err = run(capsys, "info", session, "--json")
    assert status == 0, err
    info = json.loads(out)
    assert info["frames"] == frames and info["frame_rate_hz"] == pytest.approx(120.0)
    assert info["gaze_samples"] == gaze_samples and gaze_valid[0] < info["gaze_valid_fraction"] < gaze_valid[1]
    assert list(info["labels"]) == vocabulary.split(",")
    assert info["source"] == "import"
    for command in _later_commands(session, tmp_path):
        status, _, err = run(capsys, *command)
        assert status == 0, err
    return info, json.loads((tmp_path / "train.json").read_text()), json.loads((tmp_path / "evaluate.json").read_text())


def _check_recognition(trained, evaluated, vocabulary, *, n_train, n_val, support):
    """The model file and the results speak the lab's own labels; the numbers are consistent with each other."""
    names = vocabulary.split(",")
    assert model_file_info(trained["file"])["vocabulary"]["names"] == names
    assert trained["model"] == "svm" and trained["n_train"] == n_train and trained["split"]["split"] == "time"
    result = evaluated["recognition"]["svm"]
    assert result["n_train"] == n_train and result["n_val"] == n_val
    assert list(result["per_class_f1"]) == names and result["support"] == dict(zip(names, support, strict=True))
    confusion = np.array(result["confusion"])
    assert confusion.shape == (len(names), len(names)) and confusion.sum() == n_val
    np.testing.assert_array_equal(confusion.sum(axis=1), support)
    assert result["accuracy"] == pytest.approx(np.trace(confusion) / n_val)
    scored = [f1 for f1 in result["per_class_f1"].values() if f1 is not None]
    assert 0.0 <= result["macro_f1"] <= 1.0 and result["macro_f1"] == pytest.approx(np.mean(scored))
    return result


def test_motive_pupil_and_labels_from_real_files(tmp_path, capsys):
    motive = real("optitrack_motive_csv_pool_experiment", "optitrack_2019-12-02_original_motive_format.csv")
    pupil = real("pupil_export_seniorcapstone")
    (tmp_path / "scene.yaml").write_text(POOL_SCENE)
    (tmp_path / "map.yaml").write_text(POOL_MAP)
    (tmp_path / "labels.csv").write_text(POOL_LABELS)
    session = tmp_path / "pool.h5"
    status, out, err = run(capsys, "import", "motive-csv", motive, "--scene", tmp_path / "scene.yaml",
                           "--map", tmp_path / "map.yaml", "--out", session)
    assert status == 0, err
    assert "assumed  length units: millimetres" in out and "Right Hand -> joint RHand (by mapping file)" in out
    # The real take's glitches are reported by the import (hara.quality), not only by hara info.
    assert "tracked bodies look wrong" in out and "jumps faster than 10 m/s" in out
    # The pool take has no headset body; the upper-arm body stands in for it here.
    status, out, err = run(capsys, "import", "pupil", pupil, "--into", session, "--force",
                           "--clock-offset", "-10088.0", "--headset", "RUArm")
    assert status == 0, err
    assert "2968 gaze samples" in out and "session time = Pupil time -10088.000000 s" in out
    rec = read_recording(session)
    assert len(rec) == 3856 and len(rec.gaze) == 2968
    assert np.isfinite(rec.joint_poses[:, rec.scene.skeleton.joints.index("RHand")]).all()
    info, trained, evaluated = _go_through_hara(capsys, tmp_path, session, tmp_path / "labels.csv", "rest,aim,strike", "rest",
                            frames=3856, gaze_samples=2968, gaze_valid=(0.6, 0.75))  # 25 s of gaze in 32 s
    assert info["labels"]["strike"]["segments"] == 2
    # Labeled 4..21 s at 10 Hz (the leading and trailing rest dropped): 4..17.6 s trains, 17.6..21 s
    # (aim to 20 s, strike to 21 s) validates.
    _check_recognition(trained, evaluated, "rest,aim,strike", n_train=136, n_val=34, support=[0, 24, 10])
    status, out, err = run(capsys, "import", "labels", tmp_path / "labels.csv", "--into", session,
                           "--out", tmp_path / "relabeled.h5", "--replace-labels")
    assert status == 0, err
    assert read_recording(tmp_path / "relabeled.h5").labels.vocabulary.names == ("rest", "aim", "strike")


def test_synthetic_take_with_the_copied_pupil_excerpt(tmp_path, capsys):
    """The same path on files that ship with the tests (CI without ../shared)."""
    rng = np.random.default_rng(0)
    frames = 600
    times = np.arange(frames) / 120.0
    bodies = [("Rigid Body", "cup", "3"), ("Rigid Body", "headset", "10")]
    positions = np.concatenate([rng.uniform(-500, 500, (frames, 1, 3)), np.tile([[0.0, 1600, 0]], (frames, 1, 1))],
                               axis=1)
    rotations = np.concatenate([random_quaternions(rng, (frames, 1)), np.tile([[0, 0, 0, 1.0]], (frames, 1, 1))],
                               axis=1)
    motive = write_motive_csv(tmp_path / "take.csv", bodies, times, positions, rotations)
    (tmp_path / "scene.yaml").write_text(
        "objects:\n  3: {name: cup, size: [0.08, 0.08, 0.1], properties: [movable]}\n"
        "skeleton: {rigid_bodies: {Head: 10}}\ngaze: {headset: 10}\n")
    session = tmp_path / "s.h5"
    status, out, err = run(capsys, "import", "motive-csv", motive, "--scene", tmp_path / "scene.yaml", "--out", session)
    assert status == 0, err
    assert "headset -> joint Head (by id 10 (stand-in rigid body))" in out
    status, out, err = run(capsys, "import", "pupil", TEST_DATA / "pupil_tutorials" / "gaze_positions_first240.csv", "--into", session,
                           "--out", tmp_path / "with_gaze.h5", "--sync", "1216.218711=1.0")
    assert status == 0, err
    (tmp_path / "labels.csv").write_text("start_s,end_s,label\n0.5,1.5,lift\n1.5,2.5,sip\n")
    info, trained, evaluated = _go_through_hara(capsys, tmp_path, tmp_path / "with_gaze.h5", tmp_path / "labels.csv", "idle,lift,sip",
                            "idle", frames=frames, gaze_samples=240, gaze_valid=(0.1, 0.2))  # 1 s of gaze in 5 s
    assert info["labels"]["sip"]["segments"] == 1
    # 0.5..2.5 s labeled: 16 samples train (lift and sip), the last 4 (sip) validate.
    result = _check_recognition(trained, evaluated, "idle,lift,sip", n_train=16, n_val=4, support=[0, 0, 4])
    assert result["per_class_f1"]["idle"] is None  # absent from training and validation alike: no score
