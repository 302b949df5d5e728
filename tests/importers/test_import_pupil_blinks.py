"""`hara import pupil`: blinks of a Pupil Player export make the gaze invalid, fixations go to the metadata,
and a session that does not say where the headset is gets one line on how to name it."""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest
from io_test_files import real
from scipy.spatial.transform import Rotation

from hara.cli import main
from hara.errors import HaraInputError
from hara.importers.pupil import import_pupil
from hara.importers.pupil_events import (
    FIXATIONS_KEY,
    fixations_csv,
    in_intervals,
    read_fixations,
    read_fixations_metadata,
)
from hara.recording import Recording
from hara.recording_file import read_recording, write_recording
from hara.scene import default_scene, parse_scene
from hara.timing import ClockSync

TUTORIAL = ("pupil_labs_tutorials", "data", "10_merge_fixation_and_blink_ids_into_gaze_dataframe")
PUPIL_START = 329367.0  # the tutorial export's gaze spans 329367.9 to 329374.8 s on Pupil's clock
SCENE = parse_scene({
    "objects": {3: {"name": "cup", "size": [0.08, 0.08, 0.1]}},
    "skeleton": {"rigid_bodies": {"Head": 10}},
    "gaze": {"headset": 10},
}, source="lab.yaml")


def _session(scene=SCENE, seconds=10.0):
    frames = int(seconds * 120)
    times = np.arange(frames) / 120.0
    joints = np.full((frames, len(scene.skeleton.joints), 7), np.nan)
    head = np.zeros((frames, 7))
    head[:, :3] = [1.0, 2.0, 1.6]
    head[:, 3:] = Rotation.from_euler("z", np.linspace(0, 1, frames)[:, None]).as_quat()
    joints[:, scene.skeleton.joints.index("Head")] = head
    objects = np.zeros((frames, len(scene.objects), 7))
    objects[..., 6] = 1.0
    return Recording(scene, times, objects, joints, source="test")


def _csv_rows(path):
    with path.open(encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_the_tutorial_exports_blinks_make_gaze_invalid_and_fixations_reach_the_metadata():
    folder = real(*TUTORIAL)
    result = import_pupil(folder, _session(), sync=ClockSync(offset_s=-PUPIL_START))
    gaze, report = result.recording.gaze, result.report
    stamps = np.array([float(r["gaze_timestamp"]) for r in _csv_rows(folder / "gaze_positions.csv")])
    blinks = [(float(r["start_timestamp"]), float(r["end_timestamp"])) for r in _csv_rows(folder / "blinks.csv")]
    assert len(blinks) == 3
    # a slow reference: each sample against each blink
    expected = np.array([any(start <= t <= end for start, end in blinks) for t in np.sort(stamps)])
    assert 0 < expected.sum() < expected.size
    in_blink = np.isin(np.round(gaze.times_s + PUPIL_START, 6), np.round(np.sort(stamps)[expected], 6))
    assert in_blink.sum() == expected.sum()
    assert (gaze.confidence[in_blink] == 0).all() and np.isnan(gaze.origins[in_blink]).all()
    assert np.isnan(gaze.far_points[in_blink]).all()
    outside = ~in_blink & (gaze.confidence >= 0.6)
    assert outside.any() and np.isfinite(gaze.origins[outside]).all()
    assert f"{int(expected.sum())} gaze samples fall in blinks: confidence 0, no ray" in report.notes
    assert "during the 3 blinks of blinks.csv" in report.assumption("blinks").value
    rows = _csv_rows(folder / "fixations.csv")
    fixations = read_fixations_metadata(result.recording.metadata)
    assert fixations is not None and len(fixations) == len(rows) == 36
    np.testing.assert_allclose(fixations.start_s, [float(r["start_timestamp"]) - PUPIL_START for r in rows],
                               atol=1e-6)
    np.testing.assert_allclose(fixations.duration_s, [float(r["duration"]) / 1000 for r in rows], rtol=1e-8)
    np.testing.assert_allclose(fixations.dispersion_deg, [float(r["dispersion"]) for r in rows], rtol=1e-8)
    assert any("36 fixations of fixations.csv kept in the session's metadata" in note for note in report.notes)


def test_fixations_survive_the_session_file_and_the_cli(tmp_path, capsys):
    folder = real(*TUTORIAL)
    write_recording(tmp_path / "s.h5", _session())
    status = main(["import", "pupil", str(folder), "--into", str(tmp_path / "s.h5"), "--out", str(tmp_path / "g.h5"),
                   "--clock-offset", str(-PUPIL_START)])
    out, err = capsys.readouterr()
    assert status == 0, err
    assert "assumed  blinks: gaze invalid (confidence 0, no ray) during the 3 blinks" in out
    fixations = read_fixations_metadata(read_recording(tmp_path / "g.h5").metadata)
    assert fixations is not None and len(fixations) == 36


def test_an_export_without_blinks_or_fixations_is_unchanged(tmp_path):
    folder = tmp_path / "export"
    folder.mkdir()
    source = real(*TUTORIAL)
    (folder / "gaze_positions.csv").write_bytes((source / "gaze_positions.csv").read_bytes())
    result = import_pupil(folder, _session(), sync=ClockSync(offset_s=-PUPIL_START))
    assert FIXATIONS_KEY not in result.recording.metadata
    with pytest.raises(KeyError):
        result.report.assumption("blinks")
    stamps = np.sort([float(r["gaze_timestamp"]) for r in _csv_rows(source / "gaze_positions.csv")])
    confidence = np.sort([float(r["confidence"]) for r in _csv_rows(source / "gaze_positions.csv")])
    np.testing.assert_allclose(np.sort(result.recording.gaze.confidence), confidence)
    assert len(result.recording.gaze) == stamps.size


def test_in_intervals_matches_a_loop_with_overlaps_and_any_order():
    rng = np.random.default_rng(4)
    spans = np.sort(rng.uniform(0, 10, (12, 2)), axis=1)[rng.permutation(12)]
    times = rng.uniform(-1, 11, 500)
    expected = [any(a <= t <= b for a, b in spans) for t in times]
    np.testing.assert_array_equal(in_intervals(times, spans), expected)
    assert not in_intervals(times, np.zeros((0, 2))).any()


def test_fixations_round_trip_through_their_metadata_text(tmp_path):
    (tmp_path / "fixations.csv").write_text("id,start_timestamp,duration,norm_pos_x,norm_pos_y,dispersion,confidence\n"
                                            "1,10.5,250,0.5,0.4,1.2,0.9\n2,11.0,100,,,0.8,0.95\n")
    fixations = read_fixations(tmp_path / "fixations.csv").shifted(-10.0)
    back = read_fixations_metadata({FIXATIONS_KEY: fixations_csv(fixations)})
    assert back is not None
    np.testing.assert_allclose(back.start_s, [0.5, 1.0])
    np.testing.assert_allclose(back.duration_s, [0.25, 0.1])
    assert np.isnan(back.norm_pos[1]).all() and back.norm_pos[0].tolist() == [0.5, 0.4]
    with pytest.raises(HaraInputError, match=r"'pupil.fixations' is not a fixation table with the columns start_s"):
        read_fixations_metadata({FIXATIONS_KEY: "a,b\n1,2\n"})
    header = fixations_csv(fixations).splitlines()[0]
    with pytest.raises(HaraInputError, match=r"'pupil.fixations' holds a cell that is not a number"):
        read_fixations_metadata({FIXATIONS_KEY: f"{header}\n1,2,3,4,x,6\n"})
    assert read_fixations_metadata({}) is None


@pytest.mark.parametrize(("name", "text", "message"), [
    ("blinks.csv", "id,duration\n1,0.3\n", r"blinks.csv, line 1: the header lacks the column 'start_timestamp'"),
    ("blinks.csv", "id,start_timestamp,end_timestamp\n1,5.0,x\n", r"blinks.csv, line 2, column end_timestamp: 'x' is not"),
    ("blinks.csv", "id,start_timestamp,end_timestamp\n1,5.0,4.0\n", r"blinks.csv, line 2: the blink ends \(4.000000 s\) "
     r"before it starts"),
    ("blinks.csv", "id,start_timestamp\n1,5.0\n", r"blinks.csv, line 2: a blink needs its end_timestamp or duration"),
    ("fixations.csv", "id,start_timestamp,duration\n1,5.0,-3\n", r"fixations.csv, line 2: the fixation's duration -3.0 "
     r"ms is negative"),
    ("fixations.csv", "id,start_timestamp,duration\n1,5.0\n", r"fixations.csv, line 2: 2 cells where the header has 3"),
    ("blinks.csv", "id,start_timestamp,end_timestamp\n1,,4.0\n", r"blinks.csv, line 2, column start_timestamp: '' is "
     r"not a finite number"),
    ("fixations.csv", "\n\n", r"fixations.csv: the file is empty"),
    ("blinks.csv", b"\xff\xfe\xfa", r"blinks.csv: not a text CSV file"),
])
def test_malformed_blinks_and_fixations_are_refused_with_the_line(tmp_path, capsys, name, text, message):
    folder = tmp_path / "export"
    folder.mkdir()
    (folder / "gaze_positions.csv").write_bytes((real(*TUTORIAL) / "gaze_positions.csv").read_bytes())
    (folder / name).write_bytes(text if isinstance(text, bytes) else text.encode())
    write_recording(tmp_path / "s.h5", _session())
    status = main(["import", "pupil", str(folder), "--into", str(tmp_path / "s.h5"), "--out", str(tmp_path / "g.h5"),
                   "--clock-offset", str(-PUPIL_START)])
    _, err = capsys.readouterr()
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert re.search(message, err), err


def test_the_default_scene_without_headset_says_in_one_line_how_to_name_it(tmp_path, capsys):
    folder = real(*TUTORIAL)
    write_recording(tmp_path / "s.h5", _session(default_scene()))
    status = main(["import", "pupil", str(folder), "--into", str(tmp_path / "s.h5"), "--out", str(tmp_path / "g.h5"),
                   "--clock-offset", str(-PUPIL_START)])
    _, err = capsys.readouterr()
    assert status == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "no joint of the scene 'thesis' stands in for its headset rigid body 10" in err
    assert "pass --headset Head (the joint or object the headset is on; tracked in this session: joint Head" in err
    assert "or add skeleton: {rigid_bodies: {Head: 10}} to the scene file" in err
    status = main(["import", "pupil", str(folder), "--into", str(tmp_path / "s.h5"), "--out", str(tmp_path / "g.h5"),
                   "--clock-offset", str(-PUPIL_START), "--headset", "Head"])
    capsys.readouterr()
    assert status == 0 and len(read_recording(tmp_path / "g.h5").gaze) > 0


def test_a_scene_without_a_headset_says_how_to_add_one():
    plain = parse_scene({"objects": {3: {"name": "HatBody", "size": [0.1, 0.1, 0.1]}}}, source="plain.yaml")
    session = _session(plain)
    session.joint_poses[:] = np.nan  # only the object is tracked: it is the one to name
    with pytest.raises(HaraInputError, match=r"has no gaze headset\): pass --headset HatBody \(.*tracked in this "
                                             r"session: object HatBody\), or add gaze: \{headset: ID\} with "
                                             r"skeleton: \{rigid_bodies: \{Head: ID\}\}"):
        import_pupil(real(*TUTORIAL), session, sync=ClockSync(offset_s=-PUPIL_START))
