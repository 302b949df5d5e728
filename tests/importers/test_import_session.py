"""Shared importer steps: pose resampling (against a slow reference) and safe session writing."""

from __future__ import annotations

import numpy as np
import pytest
from io_test_files import random_quaternions
from scipy.spatial.transform import Rotation, Slerp

from hara.errors import HaraInputError
from hara.importers import save_session
from hara.importers.session import check_frame_times, poses_at_times
from hara.recording_file import read_recording
from hara_testing import make_recording


def _slow_poses_at(times, poses, query, max_gap):
    out = np.full((query.size, poses.shape[1], 7), np.nan)
    for b in range(poses.shape[1]):
        ok = np.isfinite(poses[:, b]).all(axis=1)
        t, p = times[ok], poses[ok, b]
        for i, q in enumerate(query):
            same = np.flatnonzero(np.abs(t - q) <= 1e-6)
            if same.size:
                out[i, b] = p[same[0]]
                continue
            later = np.flatnonzero(t > q)
            if not later.size or later[0] == 0 or t[later[0]] - t[later[0] - 1] > max_gap:
                continue
            k = later[0]
            w = (q - t[k - 1]) / (t[k] - t[k - 1])
            out[i, b, :3] = (1 - w) * p[k - 1, :3] + w * p[k, :3]
            out[i, b, 3:] = Slerp([0, 1], Rotation.from_quat(p[[k - 1, k], 3:]))(w).as_quat()
    return out


def test_poses_at_times_matches_a_slow_reference():
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.005, 0.02, 80))
    poses = np.concatenate([rng.uniform(-1, 1, (80, 3, 3)), random_quaternions(rng, (80, 3))], axis=2)
    poses[10:14, 0] = np.nan
    poses[:, 2] = np.nan
    query = np.concatenate([rng.uniform(times[0] - 0.1, times[-1] + 0.1, 300), times[[0, 5, 79]]])
    fast = poses_at_times(times, poses, query, max_gap_s=0.03)
    slow = _slow_poses_at(times, poses, query, 0.03)
    assert (np.isnan(fast) == np.isnan(slow)).all()
    finite = np.isfinite(slow).all(axis=2)
    np.testing.assert_allclose(fast[finite][:, :3], slow[finite][:, :3], atol=1e-12)
    dots = np.abs(np.sum(fast[finite][:, 3:] * slow[finite][:, 3:], axis=1))  # q and -q are one rotation
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    np.testing.assert_array_equal(fast[-1, 0], poses[79, 0])  # a sample on the query is taken as it is


def test_check_frame_times_names_the_line():
    with pytest.raises(HaraInputError, match=r"f.csv, line 13: frame times must increase; 0.100000 s follows"):
        check_frame_times([0.0, 0.1, 0.2, 0.1], source="f.csv", first_line=10)
    with pytest.raises(HaraInputError, match=r"f.csv, line 11: the frame time is missing"):
        check_frame_times([0.0, np.nan], source="f.csv", first_line=10)


def test_save_session_replaces_only_with_force_and_leaves_no_temporary_file(tmp_path):
    first, second = make_recording(24, seed=1), make_recording(36, seed=2)
    path = save_session(first, tmp_path / "s.h5")
    with pytest.raises(HaraInputError, match=r"s.h5: already exists; pass --force"):
        save_session(second, path)
    save_session(second, path, force=True)
    assert len(read_recording(path)) == 36
    assert [p.name for p in tmp_path.iterdir()] == ["s.h5"]
    with pytest.raises(HaraInputError, match=r"the folder .*nowhere does not exist"):
        save_session(first, tmp_path / "nowhere" / "s.h5")
