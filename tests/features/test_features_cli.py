"""`hara features`: exit status, messages, the output file, and the per-session cache."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import hara.features.store as store
from hara.cli import main
from hara.errors import HaraInputError
from hara.features import svm_features, svm_schema, uniform_sample_times
from hara.features.store import cache_path, read_feature_file, session_features
from hara.labels import Segments
from hara.recording_file import read_recording, write_labels, write_recording
from hara_testing import make_recording


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def run(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture
def sessions(tmp_path):
    paths = []
    for seed in (1, 2):
        path = tmp_path / f"session_{seed}.h5"
        write_recording(path, make_recording(300, seed=seed))
        paths.append(path)
    return paths


def test_writes_both_vectors_masks_labels_and_columns(tmp_path, capsys, sessions):
    out = tmp_path / "features.h5"
    status, stdout, err = run(capsys, "features", *sessions, "--out", out)
    assert status == 0, err
    assert f"wrote features of 2 sessions (50 samples at 10 Hz, 0 from the cache) to {out}" in stdout
    with h5py.File(out) as root:
        assert root.attrs["format"] == "hara-features" and root.attrs["rate_hz"] == 10.0
        assert [c.decode() for c in root["columns/svm684"][:]] == list(svm_schema().columns)
        assert [c.decode() for c in root["columns/svm432"][:]] == list(svm_schema(gaze=False).columns)
        assert list(root["sessions"]) == ["session_1", "session_2"]
        index = root["columns/svm432_index"][:]
        assert [root["columns/svm684"][i].decode() for i in index] == list(svm_schema(gaze=False).columns)
        group = root["sessions/session_1"]
        assert group["svm684"].shape == (25, 684) and group["svm684_valid"].shape == (25, 684)
        assert group["label_ids"].shape == (25,) and group["primaries"].shape == (25, 9)
    assert oct(out.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    recording = read_recording(sessions[0])
    times = uniform_sample_times(recording, 10.0)
    expected = svm_features(recording, times)
    first = read_feature_file(out)[0]
    assert first.source == str(sessions[0]) and first.labeled
    assert_array_equal(first.times_s, times)
    assert_array_equal(first.features.valid, expected.valid)
    assert_allclose(first.features.values, expected.values, rtol=1e-6, atol=1e-6)
    assert_array_equal(first.label_ids, recording.labels.label_ids_at(times))
    no_gaze = first.features.without_gaze()
    assert no_gaze.values.shape == (25, 432)
    assert_allclose(no_gaze.values, svm_features(recording, times, gaze=False).values, rtol=1e-6, atol=1e-6)


def test_cache_is_reused_and_invalidated(tmp_path, capsys, sessions):
    out = tmp_path / "features.h5"
    assert run(capsys, "features", *sessions, "--out", out)[0] == 0
    assert (tmp_path / ".hara-cache").is_dir()
    status, stdout, _ = run(capsys, "features", *sessions, "--out", out, "--force")
    assert status == 0 and "2 from the cache" in stdout
    # Relabel one session: its file changes, so its features are computed again.
    write_labels(sessions[0], Segments.from_labels([0.0, 2.5], ["pouring"]))
    status, stdout, _ = run(capsys, "features", *sessions, "--out", out, "--force")
    assert status == 0 and "1 from the cache" in stdout
    relabeled = read_feature_file(out)[0]
    assert np.all(relabeled.label_ids == relabeled.vocabulary.id("pouring"))


def test_a_new_feature_version_or_rate_recomputes(tmp_path, monkeypatch, sessions):
    cache = tmp_path / "cache"
    _, hit = session_features(sessions[0], cache_dir=cache)
    assert not hit and session_features(sessions[0], cache_dir=cache)[1]
    assert not session_features(sessions[0], cache_dir=cache, rate_hz=5.0)[1]
    monkeypatch.setattr(store, "FEATURE_VERSION", "hara-features-test")
    assert not session_features(sessions[0], cache_dir=cache)[1]
    assert session_features(sessions[0], cache_dir=cache)[1]


def test_a_damaged_cache_entry_is_rebuilt(tmp_path, sessions):
    cache = tmp_path / "cache"
    first, _ = session_features(sessions[0], cache_dir=cache)
    entry = cache_path(cache, sessions[0], 10.0)
    entry.write_bytes(b"not a zip file")
    again, hit = session_features(sessions[0], cache_dir=cache)
    assert not hit
    assert_array_equal(again.features.values, first.features.values)
    assert session_features(sessions[0], cache_dir=cache)[1]


def test_no_cache_writes_no_cache(tmp_path, capsys, sessions):
    out = tmp_path / "features.h5"
    status, _, err = run(capsys, "features", sessions[0], "--out", out, "--no-cache", "--rate", 5)
    assert status == 0, err
    assert not (tmp_path / ".hara-cache").exists()
    assert read_feature_file(out)[0].times_s.size == 13


def test_same_stem_twice_gets_two_names(tmp_path, capsys, sessions):
    other = tmp_path / "other"
    other.mkdir()
    twin = other / sessions[0].name
    write_recording(twin, make_recording(120, seed=5))
    out = tmp_path / "features.h5"
    assert run(capsys, "features", sessions[0], twin, "--out", out)[0] == 0
    assert [s.name for s in read_feature_file(out)] == ["session_1", "session_1-2"]


@pytest.mark.parametrize(
    "case", ["exists", "missing session", "missing folder", "bad rate", "out is a session", "cache is a file"]
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, sessions, case):
    out = tmp_path / "features.h5"
    args = [*sessions, "--out", out]
    if case == "exists":
        out.write_text("keep me")
        message = f"{out}: already exists; pass --force to overwrite it."
    elif case == "missing session":
        args = [tmp_path / "nothing.h5", *args]
        message = f"{tmp_path / 'nothing.h5'}: no such file."
    elif case == "missing folder":
        args = [*sessions, "--out", tmp_path / "no" / "features.h5"]
        message = f"the folder {tmp_path / 'no'} does not exist"
    elif case == "bad rate":
        args += ["--rate", "0"]
        message = "The sample rate must be a positive number of Hz. Got 0.0 instead."
    elif case == "out is a session":
        args = [*sessions, "--out", sessions[1], "--force"]
        message = "is also a session to read"
    else:
        (tmp_path / "cache").write_text("")
        args += ["--cache-dir", tmp_path / "cache"]
        message = f"{tmp_path / 'cache'}: cannot hold the feature cache"
    status, _, err = run(capsys, "features", *args)
    assert status == 2
    assert err.startswith("hara: error: ") and err.count("\n") == 1 and message in err
    if case == "exists":
        assert out.read_text() == "keep me"


def test_help(capsys):
    status, out, _ = run(capsys, "features", "--help")
    assert status == 0 and "Usage: hara features [OPTIONS] SESSIONS..." in out and "--cache-dir" in out


def test_reading_a_foreign_or_old_feature_file_is_refused(tmp_path, sessions):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as root:
        root["x"] = 1
    with pytest.raises(HaraInputError, match="not a hara feature file"):
        read_feature_file(other)
    with pytest.raises(HaraInputError, match="no such file"):
        read_feature_file(tmp_path / "missing.h5")
    out = tmp_path / "features.h5"
    store.write_feature_file(out, [session_features(sessions[0])[0]], rate_hz=10.0)
    with h5py.File(out, "r+") as root:
        root.attrs["feature_version"] = "hara-features-0"
    with pytest.raises(HaraInputError, match="Run `hara features` again"):
        read_feature_file(out)
    os.remove(out)
