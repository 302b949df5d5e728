"""Recording files that are valid HDF5 but hold the wrong thing: each refused in one line naming the
file and the dataset (issue 19, part 1), and the crash leftovers that stay accepted."""

from __future__ import annotations

import json
import shutil
import warnings
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from hara.cli import main
from hara.errors import HaraInputError
from hara.recording import Recording
from hara.recording_file import read_recording, read_recording_header, read_recording_metadata, write_recording
from hara.sim import simulate_session

Damage = Callable[[h5py.File], None]


@pytest.fixture(scope="module")
def valid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulated session of 10 s (1,200 frames, 9 objects, 13 joints), labeled."""
    path = tmp_path_factory.mktemp("valid") / "valid.h5"
    write_recording(path, simulate_session(seed=5, duration_s=10.0))
    return path


@pytest.fixture
def damaged(valid_file: Path, tmp_path: Path) -> Callable[[Damage], Path]:
    def make(damage: Damage) -> Path:
        path = tmp_path / "damaged.h5"
        shutil.copyfile(valid_file, path)
        with h5py.File(path, "r+") as root:
            damage(root)
        return path

    return make


def replace(name: str, data: object) -> Damage:
    def damage(root: h5py.File) -> None:
        del root[name]
        root.create_dataset(name, data=data)

    return damage


def edit(name: str, row: int | slice, value: object) -> Damage:
    def damage(root: h5py.File) -> None:
        values = root[name][:]
        values[row] = value
        root[name][:] = values

    return damage


def resize(name: str, rows: int) -> Damage:
    def damage(root: h5py.File) -> None:
        root[name].resize(rows, axis=0)

    return damage


def set_attribute(name: str, value: object, node: str = "/") -> Damage:
    def damage(root: h5py.File) -> None:
        root[node].attrs[name] = value

    return damage


def as_group(name: str) -> Damage:
    def damage(root: h5py.File) -> None:
        del root[name]
        root.create_group(name)

    return damage


def shuffled(name: str) -> Damage:
    def damage(root: h5py.File) -> None:
        values = root[name][:]
        root[name][:] = np.random.default_rng(0).permutation(values)

    return damage


def labels_start_at(time_s: float) -> Damage:
    def damage(root: h5py.File) -> None:
        count = root["labels/boundaries_s"].shape[0]
        root["labels/boundaries_s"][:] = time_s + np.arange(count, dtype=np.float64)

    return damage


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


DAMAGES: dict[str, tuple[Damage, str]] = {
    # dtypes
    "string times": (replace("mocap/times_s", np.array([b"0.0"] * 1200)),
                     r"/mocap/times_s must hold real numbers. Got dtype string"),
    "compound times": (replace("mocap/times_s", np.zeros(1200, dtype=[("t", "f8"), ("k", "i4")])),
                       r"/mocap/times_s must hold real numbers. Got dtype compound \(t, k\)"),
    "complex times": (replace("mocap/times_s", np.arange(1200) / 120 + 0j),
                      r"/mocap/times_s must hold real numbers. Got dtype complex128"),
    "string poses": (replace("mocap/object_poses", np.full((1200, 9, 7), b"x")),
                     r"/mocap/object_poses must hold real numbers"),
    "string gaze times": (replace("gaze/times_s", np.array(["a"] * 10, dtype=object).astype("S")),
                          r"/gaze/times_s must hold real numbers"),
    "float label ids": (replace("labels/label_ids", np.zeros(3)), r"/labels/label_ids must hold integers"),
    "string format version": (set_attribute("format_version", "1"),
                              r"its 'format_version' attribute must be an integer. Got str '1'"),
    "float format version": (set_attribute("format_version", 1.0),
                             r"its 'format_version' attribute must be an integer"),
    "numeric scene": (set_attribute("scene_yaml", 3), r"its 'scene_yaml' attribute must be a string"),
    "deep scene": (set_attribute("scene_yaml", "objects: " + nested(100_000)),
                   r"\(scene\), line 1: lists and mappings nest deeper than 64 levels"),
    "numeric source": (set_attribute("source", 7), r"its 'source' attribute must be a string"),
    "nan start time": (set_attribute("start_time_unix", np.nan),
                       r"its 'start_time_unix' attribute must be a finite number"),
    "string start time": (set_attribute("start_time_unix", "noon"),
                          r"its 'start_time_unix' attribute must be a finite number"),
    # shapes
    "scalar poses": (replace("mocap/object_poses", 0.0),
                     r"/mocap/object_poses must have shape \(n, 9, 7\) for the scene's 9 objects"),
    "poses of 8 objects": (replace("mocap/object_poses", np.zeros((1200, 8, 7))),
                           r"/mocap/object_poses must have shape \(n, 9, 7\).*Got \(1200, 8, 7\)"),
    "2-D confidence": (replace("gaze/confidence", np.zeros((10, 2))), r"/gaze/confidence must have shape \(n,\)"),
    "2-D gaze origins": (replace("gaze/origins", np.zeros((10, 2))), r"/gaze/origins must have shape \(n, 3\)"),
    "2-D frame times": (replace("mocap/times_s", np.zeros((1200, 1))), r"/mocap/times_s must have shape \(n,\)"),
    # layout
    "group for times": (as_group("mocap/times_s"), r"/mocap/times_s must be a dataset. Got group"),
    "group for label ids": (as_group("labels/label_ids"), r"/labels/label_ids must be a dataset. Got group"),
    "dataset for labels": (replace("labels", np.zeros(3)), r"/labels must be a group of datasets"),
    "dataset for gaze": (replace("gaze", np.zeros(3)), r"/gaze must be a group of datasets"),
    # lengths
    "times shorter": (resize("mocap/times_s", 84),
                      r"/mocap/times_s holds 84 times but /mocap/object_poses 1200 rows; they must agree"),
    "times longer": (lambda root: (resize("mocap/object_poses", 600)(root), resize("mocap/joint_poses", 600)(root)),
                     r"/mocap/times_s holds 1200 times but /mocap/object_poses 600 rows"),
    "gaze times shorter": (resize("gaze/times_s", 100), r"/gaze/times_s holds 100 times but /gaze/origins"),
    "confidence shorter": (resize("gaze/confidence", 100), r"/gaze/times_s holds \d+ times but /gaze/confidence 100"),
    # values
    "nan frame time in the middle": (edit("mocap/times_s", 500, np.nan),
                                     r"/mocap/times_s row 500 is nan; times must be finite seconds"),
    "inf frame time": (edit("mocap/times_s", 500, np.inf), r"/mocap/times_s row 500 is inf"),
    "inf last frame time": (edit("mocap/times_s", -1, np.inf), r"/mocap/times_s row 1199 is inf"),
    "absurd last frame time": (edit("mocap/times_s", -1, 1e12),
                               r"/mocap/times_s spans 0 to 1e\+12 s; a recording spans at most 7 days"),
    "frame times backwards": (edit("mocap/times_s", 300, 0.5), r"/mocap/times_s must be strictly increasing; row 300"),
    "repeated frame time": (edit("mocap/times_s", slice(300, 302), 2.5), r"/mocap/times_s must be strictly increasing"),
    "shuffled gaze times": (shuffled("gaze/times_s"), r"/gaze/times_s must be in time order"),
    "nan gaze time": (edit("gaze/times_s", 40, np.nan), r"/gaze/times_s row 40 is nan"),
    "absurd gaze time": (edit("gaze/times_s", 0, -1e12), r"/gaze/times_s spans -1e\+12"),
    "infinite pose": (edit("mocap/object_poses", (7, 2, 0), np.inf), r"/mocap/object_poses row 7 holds an infinite"),
    "infinite joint": (edit("mocap/joint_poses", (9, 0, 6), -np.inf), r"/mocap/joint_poses row 9 holds an infinite"),
    "infinite gaze point": (edit("gaze/far_points", (3, 1), np.inf), r"/gaze/far_points row 3 holds an infinite"),
    "confidence above 1": (edit("gaze/confidence", 11, 1.5), r"/gaze/confidence row 11 is 1.5; a confidence lies"),
    "negative confidence": (edit("gaze/confidence", 12, -0.25), r"/gaze/confidence row 12 is -0.25"),
    # metadata and labels
    "metadata list": (set_attribute("metadata_json", "[1, 2]"),
                      r"its 'metadata_json' attribute must be a JSON object \(a mapping\). Got list"),
    "metadata not json": (set_attribute("metadata_json", "{actor"), r"its 'metadata_json' attribute is not JSON"),
    "metadata deep": (set_attribute("metadata_json", '{"a": ' + nested(100_000) + "}"),
                      r"its 'metadata_json' attribute nests deeper than 64 levels"),
    "vocabulary mapping": (set_attribute("vocabulary", '{"null": 0}', node="labels"),
                           r"the attribute 'vocabulary' of /labels must be a JSON list"),
    "vocabulary of numbers": (set_attribute("vocabulary", "[1, 2]", node="labels"),
                              r"'vocabulary' of /labels must be a JSON list of label names"),
    "labels after the end": (labels_start_at(50.0), r"the stored labels start at 50 s, after the recording's end"),
    "labels backwards": (edit("labels/boundaries_s", 1, -5.0), r"the stored labels are invalid"),
}


@pytest.mark.parametrize("case", sorted(DAMAGES))
def test_damaged_content_is_refused_naming_file_and_dataset(damaged: Callable[[Damage], Path], case: str) -> None:
    damage, message = DAMAGES[case]
    path = damaged(damage)
    with pytest.raises(HaraInputError, match=rf"damaged.h5\b.*{message}") as raised:
        read_recording(path)
    assert "\n" not in str(raised.value)


HEADER_CASES = ("string times", "group for times", "times shorter", "nan frame time in the middle",
                "absurd last frame time", "metadata list", "string format version", "poses of 8 objects")


@pytest.mark.parametrize("case", HEADER_CASES)
def test_the_header_and_metadata_readers_refuse_the_same(damaged: Callable[[Damage], Path], case: str) -> None:
    damage, message = DAMAGES[case]
    path = damaged(damage)
    with pytest.raises(HaraInputError, match=message):
        read_recording_header(path)
    if "metadata" in case or "format" in case:
        with pytest.raises(HaraInputError, match=message):
            read_recording_metadata(path)


@pytest.mark.parametrize("case", ["complex times", "group for times", "absurd last frame time", "metadata deep",
                                  "times shorter", "infinite pose"])
def test_hara_info_refuses_in_one_line_with_exit_2(damaged: Callable[[Damage], Path], case: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    path = damaged(DAMAGES[case][0])
    status = main(["info", str(path)])
    out, err = capsys.readouterr()
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"hara: error: {path}: ")
    assert "Traceback" not in err


# --------------------------------------------------------------------------------------
# What a crashed writer leaves stays readable


def test_a_trailing_run_of_nan_times_is_dropped(damaged: Callable[[Damage], Path], valid_file: Path) -> None:
    path = damaged(edit("mocap/times_s", slice(1150, None), np.nan))
    back = read_recording(path)
    assert len(back) == 1150
    np.testing.assert_array_equal(back.times_s, read_recording(valid_file).times_s[:1150])
    assert read_recording_header(path).n_frames == 1150


def test_pose_rows_a_crash_wrote_without_times_are_dropped(damaged: Callable[[Damage], Path]) -> None:
    def crash(root: h5py.File) -> None:  # the poses of one more flush were written, their times not
        for name in ("object_poses", "joint_poses"):
            root[f"mocap/{name}"].resize(1200 + 130, axis=0)

    back = read_recording(damaged(crash))
    assert len(back) == 1200 and back.object_poses.shape == (1200, 9, 7)


def test_a_zero_quaternion_reads_as_untracked(damaged: Callable[[Damage], Path], valid_file: Path) -> None:
    back = read_recording(damaged(edit("mocap/object_poses", (20, 3, slice(3, 7)), 0.0)))
    assert np.isnan(back.object_poses[20, 3]).all()
    original = read_recording(valid_file)
    np.testing.assert_array_equal(back.object_poses[21:], original.object_poses[21:])
    np.testing.assert_array_equal(back.object_poses[20, 4:], original.object_poses[20, 4:])


def test_labels_past_the_end_are_cut_at_the_end(damaged: Callable[[Damage], Path]) -> None:
    def longer(root: h5py.File) -> None:
        root["labels/boundaries_s"][-1] = 1e6

    back = read_recording(damaged(longer))
    assert back.labels is not None
    end = back.times_s[0] + back.duration_s
    assert back.labels.boundaries_s[-1] == pytest.approx(end)
    assert read_recording_header(damaged(longer)).labels.boundaries_s[-1] == pytest.approx(end)


def test_gaze_before_the_first_frame_is_kept(tmp_path: Path) -> None:
    """Pupil Capture may start before Motive: samples before the first frame are data, not damage."""
    recording = simulate_session(seed=5, duration_s=10.0)
    gaze = recording.gaze
    early = type(gaze)(gaze.times_s - 0.5, gaze.origins, gaze.far_points, gaze.confidence)
    path = tmp_path / "early.h5"
    write_recording(path, Recording(recording.scene, recording.times_s, recording.object_poses,
                                    recording.joint_poses, gaze=early, labels=recording.labels))
    back = read_recording(path)
    assert back.gaze.times_s[0] == pytest.approx(gaze.times_s[0] - 0.5)


def test_metadata_values_come_back_as_strings(damaged: Callable[[Damage], Path]) -> None:
    path = damaged(set_attribute("metadata_json", json.dumps({"actor": "a", "take": 3})))
    assert read_recording(path).metadata == {"actor": "a", "take": "3"}
    assert read_recording_metadata(path) == {"actor": "a", "take": "3"}


def test_signalling_nans_in_float32_datasets_read_as_missing_values_without_a_warning(tmp_path: Path) -> None:
    from hara_testing import make_recording

    path = tmp_path / "snan.h5"
    write_recording(path, make_recording(24))
    with h5py.File(path, "r+") as root:  # damaged bytes can make a signalling NaN, which NumPy's cast warns of
        for name in ("mocap/object_poses", "mocap/joint_poses", "gaze/origins", "gaze/far_points", "gaze/confidence"):
            values = root[name][()]
            assert values.dtype == np.float32
            values.view(np.uint32).reshape(-1)[5] = 0x7F800001
            root[name][...] = values
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        recording = read_recording(path)
    assert np.isnan(recording.object_poses.reshape(-1)[5]) and np.isnan(recording.gaze.confidence[5])
    assert np.isfinite(recording.object_poses.reshape(-1)[:5]).all()
