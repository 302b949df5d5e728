"""Recording files damaged below the HDF5 level (issue 19, part 2): flipped bits, garbage bytes and
truncation anywhere, in a closed file and in one a crashed writer left open. Every outcome is a
Recording or one line of HaraInputError, quickly: never another exception, never a hang."""

from __future__ import annotations

import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hara.errors import HaraInputError
from hara.recording import Recording
from hara.recording_file import is_recording_file, read_recording, read_recording_header, write_recording
from hara_testing import make_recording

#: A read of a damaged file of 200 kB takes milliseconds; HDF5's SWMR retries took minutes.
SLOW_S = 10.0

_CRASHED_WRITER = """
import os, sys
sys.path.insert(0, {tests!r})
from hara.recording_file import RecordingWriter
from hara_testing import make_recording
recording = make_recording(240)
writer = RecordingWriter(sys.argv[1], recording.scene, source="natnet")
writer.append_frames(recording.times_s, recording.object_poses, recording.joint_poses)
gaze = recording.gaze
writer.append_gaze(gaze.times_s, gaze.origins, gaze.far_points, gaze.confidence)
writer.flush()
os._exit(0)  # as if killed: the file keeps its "open for writing" flag
"""


@pytest.fixture(scope="module")
def closed_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("bytes") / "closed.h5"
    write_recording(path, make_recording(240))
    return path.read_bytes()


@pytest.fixture(scope="module")
def crashed_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("bytes") / "crashed.h5"
    script = _CRASHED_WRITER.format(tests=str(Path(__file__).resolve().parents[1]))
    subprocess.run([sys.executable, "-c", script, str(path)], check=True, timeout=120)
    assert len(read_recording(path)) == 240  # readable as it is
    return path.read_bytes()


def damage(data: bytes, kind: str, offset: int, rng: np.random.Generator) -> bytes:
    """``data`` with one bit flipped, 8 bytes replaced by garbage, or cut at ``offset``."""
    damaged = bytearray(data)
    if kind == "flip":
        damaged[offset] ^= 1 << int(rng.integers(0, 8))
    elif kind == "garbage":
        damaged[offset:offset + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
    else:
        del damaged[offset:]
    return bytes(damaged)


def outcome(path: Path) -> str:
    """'read' or 'refused'; anything else (another exception, a slow read) fails the test."""
    assert is_recording_file(path) in (True, False)  # never raises
    results = []
    for reader in (read_recording, read_recording_header):
        start = time.monotonic()
        try:
            result = reader(path)
        except HaraInputError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc), str(exc)
            results.append("refused")
        else:
            if isinstance(result, Recording):
                assert result.object_poses.shape == (len(result), 9, 7)
                assert np.all(np.diff(result.times_s) > 0)
            results.append("read")
        assert time.monotonic() - start < SLOW_S, f"{reader.__name__} took {time.monotonic() - start:.1f} s"
    return results[0]


def offsets(size: int, rng: np.random.Generator, count: int) -> list[int]:
    """Offsets everywhere, with a third in the first 4 kB (superblock, root group, early metadata)
    and a third in the last 8 kB (where the latest file format keeps much of its metadata)."""
    third = count // 3
    return sorted({*rng.integers(0, 4096, third).tolist(), *rng.integers(size - 8192, size, third).tolist(),
                   *rng.integers(0, size, count - 2 * third).tolist()})


@pytest.mark.parametrize("which", ["closed", "crashed"])
@pytest.mark.parametrize("kind", ["flip", "garbage", "truncate"])
def test_damage_at_many_offsets_is_read_or_refused(request: pytest.FixtureRequest, tmp_path: Path,
                                                   which: str, kind: str) -> None:
    data: bytes = request.getfixturevalue(f"{which}_bytes")
    rng = np.random.default_rng(zlib.crc32(f"{which}-{kind}".encode()))
    counts = {"read": 0, "refused": 0}
    for offset in offsets(len(data), rng, 45):
        path = tmp_path / f"{kind}-{offset}.h5"
        path.write_bytes(damage(data, kind, offset, rng))
        counts[outcome(path)] += 1
        path.unlink()
    assert counts["refused"] > 0  # the damage is real: some of it must be noticed
    if kind == "truncate":
        assert counts["read"] <= 1  # only a cut within the file's last bytes of padding may go unnoticed


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(offset=st.integers(min_value=0), kind=st.sampled_from(["flip", "garbage", "truncate"]),
       which=st.sampled_from(["closed", "crashed"]), seed=st.integers(0, 2**16))
def test_hypothesis_damage_is_read_or_refused(request: pytest.FixtureRequest, tmp_path: Path, offset: int,
                                              kind: str, which: str, seed: int) -> None:
    data: bytes = request.getfixturevalue(f"{which}_bytes")
    path = tmp_path / "damaged.h5"
    path.write_bytes(damage(data, kind, offset % len(data), np.random.default_rng(seed)))
    assert outcome(path) in ("read", "refused")


def test_a_damaged_superblock_is_refused(tmp_path: Path, closed_bytes: bytes) -> None:
    damaged = bytearray(closed_bytes)
    damaged[8:40] = bytes(range(32))  # after the signature: version, sizes, addresses
    path = tmp_path / "superblock.h5"
    path.write_bytes(bytes(damaged))
    with pytest.raises(HaraInputError, match=r"superblock.h5: the HDF5 file cannot be opened \(.*\)\.$"):
        read_recording(path)


def test_a_cut_superblock_of_a_crashed_file_is_refused_at_once(tmp_path: Path, crashed_bytes: bytes) -> None:
    path = tmp_path / "cut.h5"
    path.write_bytes(crashed_bytes[:29])
    start = time.monotonic()
    with pytest.raises(HaraInputError, match=r"cut.h5: the HDF5 file"):
        read_recording(path)
    assert time.monotonic() - start < SLOW_S


def test_a_metadata_checksum_error_in_a_crashed_file_is_refused_at_once(tmp_path: Path,
                                                                         crashed_bytes: bytes) -> None:
    """HDF5 retries a failed checksum 100 times with growing sleeps when reading SWMR: minutes."""
    refused = 0
    for offset in range(48, 4096, 256):
        damaged = bytearray(crashed_bytes)
        damaged[offset] ^= 0xFF
        path = tmp_path / f"checksum-{offset}.h5"
        path.write_bytes(bytes(damaged))
        refused += outcome(path) == "refused"
    assert refused >= 4
