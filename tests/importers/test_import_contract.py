"""The contract every importer keeps (issue 19, item 7), like MNE's shared reader test.

For each importer: a small valid input imports into a recording, the report states what it
assumed, and the same input cut in half or overwritten with garbage is refused with a
:class:`~hara.errors.HaraInputError` of one line. A new importer is covered by adding a case
to ``IMPORTERS``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from io_test_files import random_quaternions, write_motive_csv
from test_import_pupil_raw import _gaze_recording
from test_import_refusals import _pupil_folder, _session
from test_import_rosbag import BAG_MAP
from test_import_xdf import SCENE as XDF_SCENE
from test_import_xdf import _hara_file

from hara.errors import HaraInputError
from hara.exporters import write_ros1_bag, write_ros2_bag
from hara.importers import (
    ClockSync,
    ImportResult,
    import_labels,
    import_motive_csv,
    import_pose_table,
    import_pupil,
    import_rosbag,
    load_bag_map,
)
from hara.importers.xdf import import_xdf
from hara.recording import Recording
from hara.scene import parse_scene
from hara_testing import make_recording

CUP_SCENE = parse_scene({"objects": {3: {"name": "cup", "size": [0.08, 0.08, 0.1]}}}, source="s.yaml")
HAT_SCENE = parse_scene({"objects": {1: {"name": "hat", "size": [0.2, 0.2, 0.1]}}}, source="s.yaml")


@dataclass(frozen=True)
class ImporterCase:
    """How to make a small valid input, which file of it to damage, and how to import it."""

    make: Callable[[Path], Path]  # folder -> the input given to the importer
    damaged: Callable[[Path], Path]  # the input -> the file whose bytes are damaged
    run: Callable[[Path], ImportResult]


def _motive(folder: Path) -> Path:
    rng = np.random.default_rng(0)
    return write_motive_csv(folder / "take.csv", [("Rigid Body", "cup", "3")], np.arange(6) / 120.0,
                            rng.uniform(0, 100, (6, 1, 3)), random_quaternions(rng, (6, 1)))


def _table(folder: Path) -> Path:
    rng = np.random.default_rng(1)
    lines = ["time_s,body,x,y,z,qx,qy,qz,qw"]
    for frame, quaternion in enumerate(random_quaternions(rng, (6,))):
        cells = ",".join(repr(float(v)) for v in [*rng.uniform(-1, 1, 3), *quaternion])
        lines.append(f"{frame / 100.0!r},cup,{cells}")
    path = folder / "poses.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def _labels(folder: Path) -> Path:
    path = folder / "labels.csv"
    path.write_text("start,end,activity\n0.5,1.5,stir\n1.5,2.0,idle\n2.5,4.0,stir\n")
    return path


def _mcap(folder: Path) -> Path:
    (folder / "map.yaml").write_text(BAG_MAP)
    return write_ros2_bag(make_recording(60, seed=9), folder / "s.mcap", storage="mcap")


def _ros1(folder: Path) -> Path:
    (folder / "map.yaml").write_text(BAG_MAP)
    return write_ros1_bag(make_recording(60, seed=9), folder / "s.bag")


def _bag(path: Path) -> ImportResult:
    return import_rosbag(path, load_bag_map(path.parent / "map.yaml"), scene=make_recording(60, seed=9).scene)


def _raw_session() -> Recording:
    return Recording(HAT_SCENE, np.arange(120) / 120.0, np.tile([0, 0, 1.5, 0, 0, 0, 1.0], (120, 1, 1)),
                     np.full((120, 13, 7), np.nan), start_time_unix=1_700_000_000.0)


def _itself(path: Path) -> Path:
    return path


IMPORTERS = {
    "motive-csv": ImporterCase(_motive, _itself, lambda p: import_motive_csv(p, scene=CUP_SCENE)),
    "table": ImporterCase(_table, _itself, lambda p: import_pose_table(p, scene=CUP_SCENE)),
    "labels": ImporterCase(_labels, _itself, lambda p: import_labels(p, make_recording(600).with_labels(None))),
    "pupil-export": ImporterCase(_pupil_folder, lambda p: p / "gaze_positions.csv",
                                 lambda p: import_pupil(p, _session(), sync=ClockSync(offset_s=-100.0),
                                                        headset="cup")),
    "pupil-raw": ImporterCase(lambda folder: _gaze_recording(folder / "rec"), lambda p: p / "gaze.pldata",
                              lambda p: import_pupil(p, _raw_session(), sync=ClockSync(wall_clock=True),
                                                     headset="hat")),
    "rosbag-mcap": ImporterCase(_mcap, _itself, _bag),
    "rosbag-ros1": ImporterCase(_ros1, _itself, _bag),
    "xdf": ImporterCase(lambda folder: _hara_file(folder)[0], _itself, lambda p: import_xdf(p, scene=XDF_SCENE)),
}


@pytest.mark.parametrize("name", list(IMPORTERS))
def test_a_small_valid_input_imports_and_states_its_assumptions(tmp_path, name):
    case = IMPORTERS[name]
    result = case.run(case.make(tmp_path))
    report = result.report
    assert report.assumptions, f"the {name} import states no assumption"
    assert all(item.topic and item.value for item in report.assumptions)
    assert report.format().count("\n") >= len(report.assumptions)
    recording = result.recording
    assert len(recording) > 0 and np.all(np.diff(recording.times_s) > 0)
    assert report.frames > 0


def _damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "cut in half":  # just before a separator, so a text file's last row lacks cells
        cut = data.rfind(b",", 0, len(data) // 2)
        path.write_bytes(data[: cut if cut > 0 else len(data) // 2])
    elif how == "garbage":
        path.write_bytes(np.random.default_rng(7).integers(0, 256, len(data), dtype=np.uint8).tobytes())
    else:  # emptied
        path.write_bytes(b"")


@pytest.mark.parametrize("how", ["cut in half", "garbage", "emptied"])
@pytest.mark.parametrize("name", list(IMPORTERS))
def test_a_damaged_input_is_refused_in_one_line(tmp_path, name, how):
    case = IMPORTERS[name]
    source = case.make(tmp_path)
    damaged = case.damaged(source)
    _damage(damaged, how)
    with pytest.raises(HaraInputError) as refusal:
        case.run(source)
    message = str(refusal.value)
    assert "\n" not in message and message.strip()
