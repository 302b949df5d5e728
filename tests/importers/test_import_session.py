"""Shared importer steps: frame-time checks and safe session writing."""

from __future__ import annotations

import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.importers import save_session
from hara.importers.session import check_frame_times
from hara.recording_file import read_recording
from hara_testing import make_recording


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
