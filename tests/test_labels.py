import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hara.errors import HaraInputError
from hara.labels import DEFAULT_LABELS, LabelVocabulary, Segments, read_labels_csv, segments_to_csv, write_labels_csv


@pytest.fixture
def segments() -> Segments:
    return Segments.from_labels([0.0, 1.0, 2.5, 4.0], ["null", "reaching", "placing"])


def test_label_lookup_per_frame(segments):
    times = np.array([-0.1, 0.0, 0.99, 1.0, 2.0, 2.5, 3.99, 4.0, 4.1])
    ids = segments.label_ids_at(times)
    np.testing.assert_array_equal(ids, [0, 0, 0, 1, 1, 2, 2, 2, 0])
    np.testing.assert_array_equal(segments.segment_at(times), [-1, 0, 0, 1, 1, 2, 2, 2, -1])


def test_label_lookup_matches_a_loop_reference():
    rng = np.random.default_rng(3)
    bounds = np.cumsum(rng.uniform(0.1, 2.0, 40))
    bounds = np.concatenate([[0.0], bounds])
    ids = rng.integers(0, 8, 40)
    segments = Segments(bounds, ids, LabelVocabulary())
    times = rng.uniform(0, bounds[-1], 500)
    expected = [next(ids[k] for k in range(40) if bounds[k] <= t < bounds[k + 1]) for t in times]
    np.testing.assert_array_equal(segments.label_ids_at(times), expected)


def test_split_merge_relabel(segments):
    split = segments.split(3.0)
    assert split.labels == ("null", "reaching", "placing", "placing")
    np.testing.assert_allclose(split.boundaries_s, [0, 1, 2.5, 3.0, 4.0])
    relabeled = split.relabel(3, "scrubbing")
    assert relabeled.labels[3] == "scrubbing"
    merged = relabeled.merge_with_next(2)
    assert merged.labels == ("null", "reaching", "placing")
    np.testing.assert_allclose(merged.boundaries_s, segments.boundaries_s)
    assert segments.labels == ("null", "reaching", "placing")  # editing makes new segments


def test_editing_errors(segments):
    with pytest.raises(HaraInputError, match=r"Cannot split at 5.000 s: it lies outside the segments"):
        segments.split(5.0)
    with pytest.raises(HaraInputError, match="a segment boundary is already there"):
        segments.split(1.0)
    with pytest.raises(HaraInputError, match="Cannot merge segment 2 with the next: there are 3 segments"):
        segments.merge_with_next(2)
    with pytest.raises(HaraInputError, match="Cannot relabel segment 7"):
        segments.relabel(7, "null")
    with pytest.raises(HaraInputError, match="Unknown label 'flying'; the labels are null, reaching"):
        segments.relabel(0, "flying")


def test_invalid_segments_are_refused():
    with pytest.raises(HaraInputError, match="strictly increasing"):
        Segments(np.array([0.0, 2.0, 1.0]), np.array([0, 1]), LabelVocabulary())
    with pytest.raises(HaraInputError, match="K \\+ 1 boundaries"):
        Segments(np.array([0.0, 1.0]), np.array([0, 1]), LabelVocabulary())
    with pytest.raises(HaraInputError, match="background label 'idle' is not one of the labels"):
        LabelVocabulary(("a", "b"), "idle")


def test_custom_vocabulary_and_colours():
    vocab = LabelVocabulary(("idle", "approach", "lift", "place", "pour", "stir"), "idle")
    seg = Segments.from_labels([0, 1, 2], ["approach", "stir"], vocab)
    assert seg.label_ids.tolist() == [1, 5]
    assert vocab.color("idle") == LabelVocabulary().color("null")
    assert len({vocab.color(i) for i in range(len(vocab))}) == len(vocab)
    assert vocab.colors.shape == (6, 3)


def test_csv_round_trip(tmp_path, segments):
    path = tmp_path / "labels.csv"
    write_labels_csv(path, segments)
    assert path.read_text().splitlines()[0] == "start_s,end_s,label"
    back = read_labels_csv(path, duration_s=4.0)
    np.testing.assert_allclose(back.boundaries_s, segments.boundaries_s)
    assert back.labels == segments.labels
    with pytest.raises(HaraInputError, match="already exists; pass --force"):
        write_labels_csv(path, segments)


def test_csv_gaps_become_background(tmp_path):
    path = tmp_path / "l.csv"
    path.write_text("start_s,end_s,label\n1.0,2.0,reaching\n2.5,3.0,placing\n")
    seg = read_labels_csv(path, duration_s=5.0)
    np.testing.assert_allclose(seg.boundaries_s, [0, 1, 2, 2.5, 3, 5])
    assert seg.labels == ("null", "reaching", "null", "placing", "null")


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ("0,1,null\n0.5,2,reaching\n", r"l.csv, row 3: the segment starting at 0.5 s overlaps the one before it"),
        ("1,2,null\n0,1,reaching\n", r"row 3: .* not in time order"),
        ("0,1,null\n1,2,flying\n", r"l.csv, row 3: unknown label 'flying'; the labels are null, reaching"),
        ("0,1,null\n1,12,placing\n", r"l.csv, row 3: the segment 1.0 to 12.0 s lies outside the recording \(0 to 10.000 s\)"),
        ("0,abc,null\n", r"row 2: start_s and end_s must be numbers"),
        ("2,1,null\n", r"row 2: the segment must end after it starts"),
    ],
)
def test_bad_csv_rows_name_the_row(tmp_path, rows, message):
    path = tmp_path / "l.csv"
    path.write_text("start_s,end_s,label\n" + rows)
    with pytest.raises(HaraInputError, match=message):
        read_labels_csv(path, duration_s=10.0)


def test_bad_csv_files(tmp_path):
    with pytest.raises(HaraInputError, match="x.csv: no such labels file"):
        read_labels_csv(tmp_path / "x.csv")
    path = tmp_path / "h.csv"
    path.write_text("begin,end,label\n0,1,null\n")
    with pytest.raises(HaraInputError, match="the header must have the columns start_s,end_s,label; start_s is missing"):
        read_labels_csv(path)
    path.write_text("start_s,end_s,label\n")
    with pytest.raises(HaraInputError, match="no segments in the file"):
        read_labels_csv(path)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(0.05, 5.0), st.integers(0, 7)), min_size=1, max_size=30))
def test_csv_round_trip_property(tmp_path_factory, spans):
    bounds = np.concatenate([[0.0], np.cumsum([s for s, _ in spans])])
    seg = Segments(bounds, np.array([i for _, i in spans]), LabelVocabulary())
    path = tmp_path_factory.mktemp("csv") / "l.csv"
    path.write_text(segments_to_csv(seg))
    back = read_labels_csv(path, duration_s=float(bounds[-1]))
    np.testing.assert_allclose(back.boundaries_s, seg.boundaries_s, atol=2e-6)
    assert back.labels == seg.labels
    assert len(DEFAULT_LABELS) == 8
