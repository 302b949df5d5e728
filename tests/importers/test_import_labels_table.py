"""Label segments from tables: seconds or frames, durations, the file's own vocabulary."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hara.errors import HaraInputError
from hara.importers import import_labels
from hara.labels import LabelVocabulary
from hara_testing import make_recording


@pytest.fixture
def session():
    return make_recording(600).with_labels(None)  # 5 s at 120 Hz


def test_seconds_with_the_files_own_vocabulary(tmp_path, session):
    (tmp_path / "l.csv").write_text("start,end,activity\n0.5,1.5,stir\n1.5,2.0,idle\n2.5,4.0,stir\n")
    result = import_labels(tmp_path / "l.csv", session)
    segments = result.recording.labels
    assert segments.vocabulary.names == ("stir", "idle") and segments.vocabulary.background == "idle"
    # The gap 2.0-2.5 s filled with the background runs on from the idle row before it: one segment.
    np.testing.assert_allclose(segments.boundaries_s, [0, 0.5, 1.5, 2.5, 4.0, 5.0])
    assert segments.labels == ("idle", "stir", "idle", "stir", "idle")
    assert "idle" in result.report.assumption("vocabulary").value
    assert result.report.notes[0] == "3 rows; 3 gaps filled with the background label 'idle'"


def test_a_filled_gap_and_the_background_row_after_it_are_one_segment(tmp_path, session):
    (tmp_path / "l.csv").write_text("start,end,activity\n0.0,1.0,stir\n1.5,2.0,idle\n2.0,3.0,idle\n3.0,5.0,stir\n")
    segments = import_labels(tmp_path / "l.csv", session).recording.labels
    # 1.0-1.5 filled, then the idle row 1.5-2.0: one segment; the two idle rows of the file stay two.
    np.testing.assert_allclose(segments.boundaries_s, [0, 1.0, 2.0, 3.0, 5.0])
    assert segments.labels == ("stir", "idle", "idle", "stir")


def test_a_vocabulary_without_background_gets_null(tmp_path, session):
    (tmp_path / "l.csv").write_text("onset,duration,description\n1.0,0.5,cut\n2.0,1.0,peel\n")
    segments = import_labels(tmp_path / "l.csv", session).recording.labels
    assert segments.vocabulary.names == ("null", "cut", "peel") and segments.vocabulary.background == "null"
    np.testing.assert_allclose(segments.boundaries_s, [0, 1.0, 1.5, 2.0, 3.0, 5.0])


def test_frames_are_session_frame_indices_with_an_inclusive_end(tmp_path, session):
    (tmp_path / "l.csv").write_text("start_frame,end_frame,label\n120,239,reach\n240,599,place\n")
    result = import_labels(tmp_path / "l.csv", session, background="rest")
    segments = result.recording.labels
    np.testing.assert_allclose(segments.boundaries_s, [0, 1.0, 2.0, 5.0])
    assert segments.labels == ("rest", "reach", "place")
    assert "end frame inclusive" in result.report.assumption("units").value


def test_a_given_vocabulary_and_parquet(tmp_path, session):
    pq.write_table(pa.table({"start_s": [0.0, 1.0], "end_s": [1.0, 2.0], "label": ["reaching", "pouring"]}),
                   tmp_path / "l.parquet")
    segments = import_labels(tmp_path / "l.parquet", session, vocabulary=LabelVocabulary()).recording.labels
    assert segments.vocabulary == LabelVocabulary() and segments.labels == ("reaching", "pouring", "null")


def test_malformed_label_tables_name_the_file_and_line(tmp_path, session):
    cases = {
        "outside.csv": ("start_s,end_s,label\n0,1,a\n4.5,5.5,b\n", r"outside.csv, line 3: the segment 4.5 to 5.5 s "
                                                                    r"lies outside the recording \(0 to 5 s\)"),
        "overlap.csv": ("start_s,end_s,label\n0,2,a\n1.5,3,b\n", r"overlap.csv, line 3: the segment starting at 1.5 s "
                                                                 r"overlaps"),
        "backwards.csv": ("start_s,end_s,label\n2,1,a\n", r"backwards.csv, line 2: the segment must end after it "
                                                          r"starts"),
        "frames.csv": ("start_frame,end_frame,label\n0,600,a\n", r"frames.csv, line 2: frame 600 is not a frame"),
        "nolabel.csv": ("start_s,end_s\n0,1\n", r"nolabel.csv, line 1: no label column"),
        "cut.csv": ("start_s,end_s,label\n0,1,a\n1,2", r"cut.csv, line 3: 2 cells where the header has 3; the file is "
                                                      r"truncated"),
    }
    for name, (text, message) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(HaraInputError, match=message):
            import_labels(tmp_path / name, session)
    (tmp_path / "unknown.csv").write_text("start_s,end_s,label\n0,1,reaching\n1,2,juggling\n")
    with pytest.raises(HaraInputError, match=r"unknown.csv, line 3: unknown label 'juggling'"):
        import_labels(tmp_path / "unknown.csv", session, vocabulary=LabelVocabulary())
    with pytest.raises(HaraInputError, match=r"already has labels; pass --replace-labels"):
        import_labels(tmp_path / "unknown.csv", make_recording(600))
