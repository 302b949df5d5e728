"""The editing model: each edit against a slow reference, undo and redo as a hypothesis state machine."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from hara.labels import LabelVocabulary, Segments
from hara.labeltool.model import EditRefused, LabelEditor

VOCAB = LabelVocabulary()


def editor_of(bounds, labels, confidence=None) -> LabelEditor:
    return LabelEditor(Segments.from_labels(bounds, labels), confidence=confidence)


def state_of(editor: LabelEditor):
    return (editor.boundaries_s.tolist(), editor.label_ids.tolist(),
            np.nan_to_num(editor.confidence, nan=-1.0).tolist(), editor.vocabulary)


# --------------------------------------------------------------------------------------
# A slow reference: the segments as a Python list of (start, end, label, confidence)


def as_rows(editor: LabelEditor) -> list[tuple[float, float, int, float]]:
    b = editor.boundaries_s
    return [(float(b[k]), float(b[k + 1]), int(editor.label_ids[k]), float(editor.confidence[k]))
            for k in range(len(editor))]


def row_at(rows, t) -> int:
    for k, (start, end, _, _) in enumerate(rows):
        if start <= t < end:
            return k
    return 0 if t < rows[0][0] else len(rows) - 1


def reference_split(rows, t):
    k = row_at(rows, t)
    s, e, label, c = rows[k]
    return rows[:k] + [(s, t, label, c), (t, e, label, c)] + rows[k + 1:]


def reference_merge(rows, t, into_previous):
    k = row_at(rows, t)
    j = k - 1 if into_previous else k + 1
    a, b = min(k, j), max(k, j)
    joined = (rows[a][0], rows[b][1], rows[j][2], rows[j][3])
    return rows[:a] + [joined] + rows[b + 1:]


def reference_delete(rows, t):
    inner = [rows[k][0] for k in range(1, len(rows))]
    i = min(range(len(inner)), key=lambda n: (abs(inner[n] - t), n)) + 1  # boundary between rows i-1 and i
    k = min(max(row_at(rows, t), i - 1), i)
    joined = (rows[i - 1][0], rows[i][1], rows[k][2], rows[k][3])
    return rows[:i - 1] + [joined] + rows[i + 1:]


def close(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x[:3] == pytest.approx(y[:3]) and (np.isnan(x[3]) and np.isnan(y[3]) or x[3] == y[3])


def test_split_merge_and_delete_match_the_reference():
    editor = editor_of([0, 10, 20, 30], ["null", "reaching", "placing"], [0.5, 0.9, np.nan])
    rows = as_rows(editor)
    editor.split(15.0)
    rows = reference_split(rows, 15.0)
    close(as_rows(editor), rows)
    editor.merge_previous(12.0)
    rows = reference_merge(rows, 12.0, True)
    close(as_rows(editor), rows)
    editor.merge_next(16.0)
    rows = reference_merge(rows, 16.0, False)
    close(as_rows(editor), rows)
    editor.split(25.0)
    rows = reference_split(rows, 25.0)
    editor.delete_boundary(24.0)
    rows = reference_delete(rows, 24.0)
    close(as_rows(editor), rows)
    assert editor.segments().labels == tuple(VOCAB.names[r[2]] for r in rows)


def test_merge_keeps_the_neighbours_label_and_delete_the_label_here():
    editor = editor_of([0, 10, 12, 30], ["reaching", "pouring", "placing"])
    editor.merge_previous(11.0)  # the short pouring segment goes into reaching
    assert editor.segments().labels == ("reaching", "placing")
    editor.undo()
    editor.merge_next(11.0)
    assert editor.segments().labels == ("reaching", "placing") and editor.boundaries_s.tolist() == [0, 10, 30]
    editor.undo()
    editor.delete_boundary(11.5)  # the nearest boundary is 12: pouring spreads over placing
    assert editor.segments().labels == ("reaching", "pouring") and editor.boundaries_s.tolist() == [0, 10, 30]


def test_set_label_and_accepting_a_models_segment():
    editor = editor_of([0, 10, 20], ["null", "reaching"], [0.4, np.nan])
    editor.set_label(5.0, 1)
    assert editor.label_ids.tolist() == [1, 1] and editor.confidence[0] == 1.0
    with pytest.raises(EditRefused, match="already labeled 'reaching'"):
        editor.set_label(15.0, 1)  # no model belief to accept: nothing would change
    editor.undo()
    editor.set_label(5.0, 0)  # the same label accepts the model's unsure segment
    assert editor.label_ids.tolist() == [0, 1] and editor.confidence[0] == 1.0
    with pytest.raises(EditRefused, match="There is no label 8; the labels are 0..7"):
        editor.set_label(5.0, 8)


def test_moving_boundaries():
    editor = editor_of([0, 10, 20, 30], ["null", "reaching", "placing"])
    editor.move_nearest_boundary(12.0)
    assert editor.boundaries_s.tolist() == [0, 12, 20, 30]
    editor.move_boundary(2, 5.0)  # dragged past its neighbour: stops just after it
    assert editor.boundaries_s[2] == pytest.approx(12.001)
    with pytest.raises(EditRefused, match="There is no inner boundary 3"):
        editor.move_boundary(3, 29.0)
    with pytest.raises(EditRefused, match="stays where it is"):
        editor.move_nearest_boundary(12.0)


def test_refusals_say_why():
    editor = editor_of([0, 30], ["null"])
    with pytest.raises(EditRefused, match="this is the first one"):
        editor.merge_previous(5.0)
    with pytest.raises(EditRefused, match="this is the last one"):
        editor.merge_next(5.0)
    with pytest.raises(EditRefused, match="no boundary to delete: the session is one segment"):
        editor.delete_boundary(5.0)
    with pytest.raises(EditRefused, match="no boundary to move"):
        editor.move_nearest_boundary(5.0)
    with pytest.raises(EditRefused, match="40.000 s lies outside the labels"):
        editor.split(40.0)
    editor.split(10.0)
    with pytest.raises(EditRefused, match="a boundary is already there"):
        editor.split(10.0004)
    with pytest.raises(EditRefused, match="Nothing to redo"):
        editor.redo()
    editor.undo()
    with pytest.raises(EditRefused, match="Nothing to undo"):
        editor.undo()
    with pytest.raises(EditRefused, match="'null' exists already"):
        editor.add_label("null")
    with pytest.raises(EditRefused, match="needs a name"):
        editor.add_label("  ")
    with pytest.raises(ValueError, match="one value per segment"):
        editor_of([0, 30], ["null"], [0.5, 0.5])


def test_queries():
    editor = editor_of([0, 10, 20, 30, 40], ["null", "reaching", "null", "placing"], [np.nan, 0.3, 0.9, 0.5])
    assert editor.segment_at(-1.0) == 0 and editor.segment_at(10.0) == 1 and editor.segment_at(99.0) == 3
    assert editor.next_boundary(10.0) == 20.0 and editor.next_boundary(9.0) == 10.0 and editor.next_boundary(40.0) is None
    assert editor.previous_boundary(10.0) == 0.0 and editor.previous_boundary(0.0) is None
    assert editor.next_unlabeled(5.0) == 20.0 and editor.next_unlabeled(25.0) is None
    assert editor.next_unlabeled(35.0, backward=True) == 20.0
    assert editor.next_low_confidence(0.0) == 10.0 and editor.next_low_confidence(15.0) == 30.0
    assert editor.next_low_confidence(35.0, backward=True) == 10.0 and editor.next_low_confidence(0.0, threshold=0.1) is None
    stats = editor.statistics()
    assert stats.segments == 4 and stats.labeled_fraction == pytest.approx(0.5)
    assert stats.counts[:3] == (2, 1, 1) and stats.durations_s[0] == pytest.approx(20.0)


def test_add_label_grows_the_vocabulary_and_undo_takes_it_back():
    editor = editor_of([0, 30], ["null"])
    editor.add_label("wiping")
    assert editor.vocabulary.names[-1] == "wiping" and editor.vocabulary.background == "null"
    editor.set_label(3.0, 8)
    assert editor.segments().labels == ("wiping",)
    editor.undo()
    editor.undo()
    assert editor.vocabulary == VOCAB and editor.segments().labels == ("null",)


def test_saved_state_follows_undo_and_redo():
    editor = editor_of([0, 30], ["null"])
    assert editor.is_saved
    editor.split(10.0)
    assert not editor.is_saved
    editor.mark_saved()
    editor.split(20.0)
    editor.undo()
    assert editor.is_saved
    editor.undo()
    assert not editor.is_saved
    editor.redo()
    assert editor.is_saved
    editor.set_label(5.0, 2)  # a new edit after undo clears redo
    assert not editor.can_redo and not editor.is_saved


def test_an_edit_on_2000_segments_takes_under_10_ms():
    rng = np.random.default_rng(0)
    bounds = np.concatenate([[0.0], np.sort(rng.uniform(0, 3600, 1999)), [3600.0]])
    editor = LabelEditor(Segments(bounds, rng.integers(0, 8, 2000), VOCAB))
    times = rng.uniform(1, 3599, 200)
    started = time.perf_counter()
    for t in times:
        editor.split(float(t) + 1e-4)
        editor.set_label(float(t), (int(editor.label_ids[editor.segment_at(float(t))]) + 1) % 8)
        editor.merge_next(float(t))
        editor.move_nearest_boundary(float(t) + 0.002)
        editor.undo()
    per_edit = (time.perf_counter() - started) / (5 * times.size)
    assert per_edit < 0.010, per_edit


# --------------------------------------------------------------------------------------
# Hypothesis: any edit sequence keeps valid segments; undo and redo walk the states exactly


times = st.floats(min_value=-5.0, max_value=65.0, allow_nan=False)


class EditingMachine(RuleBasedStateMachine):
    @initialize(cuts=st.lists(st.floats(min_value=1.0, max_value=59.0), max_size=6, unique=True),
                labels=st.lists(st.integers(0, 7), min_size=7, max_size=7))
    def start(self, cuts, labels):
        bounds = np.concatenate([[0.0], np.sort(np.round(cuts, 2)), [60.0]])
        bounds = np.unique(bounds)
        ids = np.array(labels[: bounds.size - 1])
        self.editor = LabelEditor(Segments(bounds, ids, VOCAB), confidence=np.linspace(0.2, 0.9, ids.size))
        self.original = state_of(self.editor)
        self.history = [self.original]  # states after each edit still on the undo stack
        self.undone = []

    def attempt(self, edit) -> None:
        try:
            edit()
        except EditRefused:
            assert state_of(self.editor) == self.history[-1]  # a refused edit changes nothing
            return
        self.history.append(state_of(self.editor))
        self.undone.clear()

    @rule(t=times)
    def split(self, t):
        self.attempt(lambda: self.editor.split(t))

    @rule(t=times, previous=st.booleans())
    def merge(self, t, previous):
        self.attempt(lambda: (self.editor.merge_previous if previous else self.editor.merge_next)(t))

    @rule(t=times, label=st.integers(0, 8))
    def set_label(self, t, label):
        self.attempt(lambda: self.editor.set_label(t, label))

    @rule(t=times)
    def move(self, t):
        self.attempt(lambda: self.editor.move_nearest_boundary(t))

    @rule(index=st.integers(0, 10), t=times)
    def drag(self, index, t):
        self.attempt(lambda: self.editor.move_boundary(index, t))

    @rule(t=times)
    def delete(self, t):
        self.attempt(lambda: self.editor.delete_boundary(t))

    @rule(name=st.sampled_from(["wiping", "cutting", "null"]))
    def add_label(self, name):
        self.attempt(lambda: self.editor.add_label(name))

    @precondition(lambda self: self.editor.can_undo)
    @rule()
    def undo(self):
        self.editor.undo()
        self.undone.append(self.history.pop())
        assert state_of(self.editor) == self.history[-1]

    @precondition(lambda self: self.editor.can_redo)
    @rule()
    def redo(self):
        before = state_of(self.editor)
        self.editor.redo()
        self.history.append(self.undone.pop())
        assert state_of(self.editor) == self.history[-1]
        self.editor.undo()  # and undo of the redo comes back
        assert state_of(self.editor) == before
        self.editor.redo()

    @invariant()
    def segments_are_contiguous_and_valid(self):
        segments = self.editor.segments()  # validates: increasing boundaries, ids in the vocabulary
        assert segments.boundaries_s[0] == 0.0 and segments.boundaries_s[-1] == 60.0
        assert np.all(np.diff(segments.boundaries_s) >= 1e-3 - 1e-9) or len(segments) == 1
        assert self.editor.confidence.shape == (len(segments),)

    def teardown(self):
        if not hasattr(self, "editor"):
            return
        while self.editor.can_undo:
            self.editor.undo()
        assert state_of(self.editor) == self.original
        assert self.editor.is_saved


EditingMachine.TestCase.settings = settings(max_examples=60, stateful_step_count=40, deadline=None)
TestEditing = EditingMachine.TestCase


@given(st.lists(st.floats(min_value=0.5, max_value=59.5), min_size=1, max_size=30))
@settings(max_examples=50, deadline=None)
def test_splitting_anywhere_matches_segments_split(cuts):
    editor = editor_of([0, 60], ["null"])
    segments = Segments.from_labels([0, 60], ["null"])
    for t in cuts:
        try:
            editor.split(t)
        except EditRefused:
            continue
        segments = segments.split(t)
    np.testing.assert_array_equal(editor.boundaries_s, segments.boundaries_s)
