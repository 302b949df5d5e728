"""Never lose work: the autosave journal, saving into the session file, reopening after a SIGKILL."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, rule
from labeltool_helpers import apply_step, labels_state, scripted_edits

from hara.errors import HaraInputError
from hara.labels import Segments, read_labels_csv
from hara.labeltool.journal import Autosaver, journal_path, pending_journal, read_journal, write_journal
from hara.labeltool.model import LabelEditor
from hara.labeltool.session import LabelSession, session_paths
from hara.recording_file import read_recording, write_recording
from hara_testing import make_recording

HERE = Path(__file__).resolve().parent


@pytest.fixture
def session_file(tmp_path: Path) -> Path:
    path = tmp_path / "take.h5"
    write_recording(path, make_recording(frames=1200))  # 10 s, three segments
    return path


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_the_autosaver_writes_within_its_interval_and_removes_the_journal_when_saved(session_file):
    session, _ = LabelSession.open(session_file)
    clock = FakeClock()
    saver = Autosaver(session.editor, session_file, interval_s=1.0, clock=clock)
    assert not saver.tick() and not journal_path(session_file).exists()  # nothing changed
    session.editor.split(5.0)
    assert saver.tick()  # the first change is written at once
    session.editor.set_label(1.0, 4)
    clock.now = 0.5
    assert not saver.tick()  # coalesced with the next ones ...
    clock.now = 1.0
    assert saver.tick()  # ... and written once the interval has passed
    entry = read_journal(journal_path(session_file))
    assert entry.segments.labels == session.editor.segments().labels and entry.revision == session.editor.revision
    assert entry.session == "take.h5"
    session.editor.undo()
    session.editor.undo()  # back to the file's labels: the journal goes
    clock.now = 2.0
    assert saver.tick() and not journal_path(session_file).exists()


def test_the_interval_is_not_missed_by_floating_point_rounding(session_file):
    session, _ = LabelSession.open(session_file)
    clock = FakeClock()
    session.autosaver = Autosaver(session.editor, session_file, interval_s=1.0, clock=clock)
    clock.now = 0.1 + 0.2  # 0.30000000000000004
    session.editor.split(2.5)
    assert session.autosaver.tick()
    session.editor.split(7.5)
    clock.now += 1.0 - 0.1  # the clock reads 1.2000000000000002: 0.9 s after the write, not yet due
    assert not session.autosaver.tick()
    clock.now = 1.3  # 1.3 - 0.30000000000000004 = 0.9999999999999999: the interval has passed
    assert session.autosaver.tick()
    assert read_journal(journal_path(session_file)).segments.labels == session.editor.segments().labels


def test_saving_stores_the_labels_and_reopening_offers_a_newer_journal(session_file):
    session, _ = LabelSession.open(session_file)
    session.editor.split(2.0)
    session.editor.set_label(1.0, 3)
    assert session.autosaver.tick(force=True)
    reopened, _ = LabelSession.open(session_file)
    assert reopened.journal is not None and reopened.journal.segments.labels[0] == "pouring"
    reopened.restore_journal()
    assert labels_state(reopened.editor) == labels_state(session.editor) and not reopened.editor.is_saved
    reopened.editor.undo()  # restoring is one undoable edit: back to the file's labels
    assert reopened.editor.segments().labels == ("null", "reaching", "placing")
    reopened.editor.redo()
    message = reopened.save()
    assert "saved 4 segments to take.h5" == message and not journal_path(session_file).exists()
    assert read_recording(session_file).labels.labels == ("pouring", "null", "reaching", "placing")
    assert LabelSession.open(session_file)[0].journal is None


def test_stale_journals_are_not_offered(session_file):
    file_labels = read_recording(session_file).labels
    journal = journal_path(session_file)
    write_journal(journal, file_labels, confidence=np.full(3, np.nan), revision=3, session="take.h5")
    assert pending_journal(session_file, file_labels) is None and not journal.exists()  # a save finished
    other = Segments.single(0.0, 10.0)
    write_journal(journal, other, confidence=[0.5], revision=1, session="take.h5")
    os.utime(journal, ns=(1, 1))  # older than the file: written before the file's labels changed
    assert pending_journal(session_file, file_labels) is None and journal.exists()
    os.utime(journal)
    assert pending_journal(session_file, file_labels).confidence.tolist() == [0.5]
    session, _ = LabelSession.open(session_file)
    session.discard_journal()
    assert not journal.exists() and session.journal is None


def test_damaged_journals_are_reported_and_kept(session_file):
    journal = journal_path(session_file)
    journal.write_text("{not json")
    session, _ = LabelSession.open(session_file)
    assert session.journal is None and "the labels journal is damaged" in (session.journal_problem or "")
    assert journal.exists()
    journal.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(HaraInputError, match="not a hara labels journal"):
        read_journal(journal)
    journal.write_text(json.dumps({"format": "hara-labels-journal", "format_version": 99}))
    with pytest.raises(HaraInputError, match="labels journal version 99 is not supported"):
        read_journal(journal)
    journal.write_text(json.dumps({"format": "hara-labels-journal", "format_version": 1, "vocabulary": ["null"],
                                   "background": "null", "boundaries_s": [0, 1], "label_ids": [0],
                                   "confidence": [1, 2], "revision": 1, "written_unix": 0}))
    with pytest.raises(HaraInputError, match="one confidence per segment"):
        read_journal(journal)
    with pytest.raises(HaraInputError, match="no such labels journal"):
        read_journal(session_file.with_name("other.json"))


def test_csv_export_and_import_through_the_session(session_file, tmp_path):
    session, _ = LabelSession.open(session_file)
    session.editor.split(4.0)
    out = tmp_path / "labels.csv"
    assert session.export_csv(out) == "exported 4 segments to labels.csv"
    assert read_labels_csv(out).labels == session.editor.segments().labels
    session.editor.undo()
    session.import_csv(out)
    assert len(session.editor) == 4
    (tmp_path / "bad.csv").write_text("start_s,end_s,label\n0,1,flying\n")
    with pytest.raises(HaraInputError, match="row 2: unknown label 'flying'"):
        session.import_csv(tmp_path / "bad.csv")


def test_a_folder_lists_its_sessions(tmp_path, session_file):
    (tmp_path / "notes.h5").write_text("not a session")
    assert session_paths(tmp_path) == [session_file]
    (tmp_path / "empty").mkdir()
    with pytest.raises(HaraInputError, match="empty: the folder holds no session files"):
        session_paths(tmp_path / "empty")
    with pytest.raises(HaraInputError, match="no such session file or folder"):
        session_paths(tmp_path / "missing.h5")


# --------------------------------------------------------------------------------------
# SIGKILL in the middle of editing

_CHILD = """
import sys, time
sys.path.insert(0, sys.argv[3])
from labeltool_helpers import apply_step, scripted_edits
from hara.labeltool.session import LabelSession

session, _ = LabelSession.open(sys.argv[1], autosave_interval_s=0.5)
steps = scripted_edits(int(sys.argv[4]), 100000, session.start_s, session.end_s)
with open(sys.argv[2], "a", encoding="utf-8") as log:
    for n, step in enumerate(steps, start=1):
        apply_step(session.editor, step)
        log.write(f"{n} {time.monotonic()!r}\\n")
        log.flush()
        session.autosaver.tick()
        if n % 40 == 0:
            session.save()
        time.sleep(0.01)
"""


@pytest.mark.parametrize("seed", [11, 12])
def test_sigkill_mid_edits_loses_at_most_the_last_two_seconds(tmp_path, seed):
    path = tmp_path / "take.h5"
    write_recording(path, make_recording(frames=3600))  # 30 s
    log = tmp_path / "edits.log"
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), str(log), str(HERE), str(seed)])
    deadline = time.monotonic() + 120
    rng = np.random.default_rng(seed)
    while time.monotonic() < deadline and (not log.exists() or log.read_text().count("\n") < 300):
        time.sleep(0.05)
    time.sleep(float(rng.uniform(0.0, 0.3)))
    os.kill(child.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    child.wait()
    done = [line.split() for line in log.read_text().splitlines() if len(line.split()) == 2]
    assert len(done) >= 300
    must_survive = sum(1 for _, at in done if float(at) <= killed_at - 2.0)

    recording = read_recording(path)  # the session file stays readable, whenever the kill came
    session, _ = LabelSession.open(path)
    if session.journal is not None:
        session.restore_journal()
    recovered = labels_state(session.editor)

    replay = LabelEditor(make_recording(frames=3600).labels)
    states = [labels_state(replay)]
    for step in scripted_edits(seed, len(done) + 1, session.start_s, session.end_s):
        apply_step(replay, step)
        states.append(labels_state(replay))
    matches = [n for n, state in enumerate(states) if state == recovered]
    assert matches, "the recovered labels are no state the edits went through"
    assert max(matches) >= must_survive, (max(matches), must_survive, len(done))
    file_state = labels_state(LabelEditor(recording.labels))
    assert any(states[n] == file_state for n in range(0, len(states), 40))  # the file holds a saved state


# --------------------------------------------------------------------------------------
# Hypothesis: after the autosave interval, what a reopening finds is the tool's state


class AutosaveMachine(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.folder = Path(tempfile.mkdtemp(prefix="hara-autosave-"))
        self.path = self.folder / "take.h5"
        write_recording(self.path, make_recording(frames=600))  # 5 s
        self.session, _ = LabelSession.open(self.path)
        self.clock = FakeClock()
        self.session.autosaver = Autosaver(self.session.editor, self.path, interval_s=1.0, clock=self.clock)

    @rule(step=st.tuples(st.sampled_from(["split", "label", "merge_previous", "merge_next", "move", "delete",
                                          "undo", "redo"]),
                         st.floats(min_value=0.0, max_value=5.0), st.integers(0, 7)))
    def edit(self, step):
        apply_step(self.session.editor, step)
        self.session.autosaver.tick()

    @rule(seconds=st.floats(min_value=0.0, max_value=0.9))
    def time_passes(self, seconds):
        self.clock.now += seconds
        self.session.autosaver.tick()

    @rule()
    def save(self):
        self.session.save()

    @rule()
    def after_the_interval_a_reopening_finds_the_tools_state(self):
        self.clock.now += 1.0
        self.session.autosaver.tick()
        reopened, _ = LabelSession.open(self.path)
        if reopened.journal is not None:
            reopened.restore_journal()
        assert labels_state(reopened.editor) == labels_state(self.session.editor)

    def teardown(self):
        shutil.rmtree(self.folder, ignore_errors=True)


AutosaveMachine.TestCase.settings = settings(max_examples=10, stateful_step_count=20, deadline=None)
TestAutosave = AutosaveMachine.TestCase
