"""Other files given to hara (issue 19, part 4): scenes, Motive exports, tables, bags, bag maps and
mapping files that are damaged or odd, each refused by the command line in one line with exit 2."""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hara.cli import main, one_line
from hara.recording_file import RecordingWriter, read_recording
from hara.scene import default_scene
from hara_testing import make_recording

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "importers"))
from io_test_files import random_quaternions, write_motive_csv  # noqa: E402


def refused(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    """Run ``hara ARGS``; assert exit 2 with one line on stderr and no traceback; the line."""
    status = main(list(args))
    out, err = capsys.readouterr()
    assert status == 2, (status, out, err)
    assert err.count("\n") == 1 and err.startswith("hara: error: ") and "Traceback" not in err, err
    return err.strip()


def take(tmp_path: Path, **options: object) -> Path:
    rng = np.random.default_rng(0)
    return write_motive_csv(tmp_path / "take.csv", [("Rigid Body", "cup", "3")], np.arange(4) / 120.0,
                            rng.uniform(0, 100, (4, 1, 3)), random_quaternions(rng, (4, 1)), **options)


def test_a_scene_with_a_key_given_twice_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "scene.yaml"
    scene.write_text("objects:\n  3: {name: cup, size: [0.1, 0.1, 0.1]}\n  3: {name: bowl, size: [0.2, 0.2, 0.1]}\n"
                     "skeleton: {}\n")
    assert refused(capsys, "scene", "check", str(scene)).endswith(
        "scene.yaml, line 3: the key '3' is given twice, on lines 2 and 3.")


def test_a_scene_nested_deeply_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "scene.yaml"
    scene.write_text("objects: " + "[" * 100_000 + "]" * 100_000 + "\n")
    assert refused(capsys, "scene", "check", str(scene)).endswith(
        "scene.yaml, line 1: lists and mappings nest deeper than 64 levels.")


@pytest.mark.parametrize("rate", ["-120", "0", "nan", "inf", "1e-320", "5e7"])
def test_a_motive_header_rate_that_is_not_positive_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                              rate: str) -> None:
    path = take(tmp_path, export_rate=rate)
    out = tmp_path / "s.h5"
    line = refused(capsys, "import", "motive-csv", str(path), "--out", str(out))
    assert line.endswith(f"take.csv, line 1: the header's 'Export Frame Rate' must be a positive number of Hz "
                         f"(0.001 to 1e+06). Got '{rate}' instead; pass --rate to give the rate.")
    assert not out.exists()
    assert main(["import", "motive-csv", str(path), "--out", str(out), "--rate", "120"]) == 0  # as the line says
    assert len(read_recording(out)) == 4


def test_a_carriage_return_inside_a_motive_cell_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = take(tmp_path)
    lines = path.read_text().splitlines()
    lines[10] = lines[10].replace(",", ",1\r2", 1)  # garbage no CSV writer makes: Python's reader gives up
    path.write_text("\n".join(lines) + "\n", newline="")
    line = refused(capsys, "import", "motive-csv", str(path), "--out", str(tmp_path / "s.h5"))
    assert "take.csv, line 11: not CSV (new-line character seen in unquoted field" in line


@pytest.mark.parametrize("name", ["book.xlsx", "book.csv"])
def test_a_spreadsheet_read_as_a_table_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                  name: str) -> None:
    path = tmp_path / name
    with zipfile.ZipFile(path, "w") as workbook:  # the layout of an .xlsx
        workbook.writestr("[Content_Types].xml", "<Types/>")
        workbook.writestr("xl/workbook.xml", "<workbook/>")
    assert refused(capsys, "import", "table", str(path), "--out", str(tmp_path / "s.h5")).endswith(
        f"{name}: a spreadsheet workbook (Excel or OpenDocument), not a CSV file; save the sheet as CSV (or Parquet).")


@pytest.mark.parametrize("header", ["time_s,body,x,y,z,qx,qy,qz,qw", "time_s,cup.x,cup.y,cup.z,cup.qx,cup.qy,cup.qz,cup.qw",
                                    "# exported by a script\ntime_s,body,x,y,z,qx,qy,qz,qw"])
def test_a_table_with_only_a_header_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                               header: str) -> None:
    path = tmp_path / "t.csv"
    path.write_text(header + "\n")
    out = tmp_path / "s.h5"
    line = refused(capsys, "import", "table", str(path), "--out", str(out))
    assert line.endswith(f"t.csv, line {header.count(chr(10)) + 1}: the table has a header but no rows.")
    assert not out.exists()


def test_a_parquet_table_without_rows_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    path = tmp_path / "t.parquet"
    pq.write_table(pa.table({name: pa.array([], pa.float64()) for name in ("time_s", "x", "y", "z")}), path)
    assert refused(capsys, "import", "table", str(path), "--out", str(tmp_path / "s.h5")).endswith(
        "t.parquet: the table has a header but no rows.")


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    pytest.importorskip("mcap")
    from hara.exporters import write_ros2_bag

    return write_ros2_bag(make_recording(24), tmp_path / "s.mcap")


@pytest.fixture
def scene_file(tmp_path: Path) -> Path:
    path = tmp_path / "scene.yaml"
    path.write_text(default_scene().to_yaml())
    return path


@pytest.mark.parametrize(("key", "value", "shown"), [("max_gap_s", ".nan", "nan"), ("max_gap_s", ".inf", "inf"),
                                                     ("rate_hz", ".nan", "nan"), ("rate_hz", "-.inf", "-inf")])
def test_a_bag_map_number_that_is_not_finite_is_refused(tmp_path: Path, bag: Path, scene_file: Path,
                                                        capsys: pytest.CaptureFixture[str], key: str, value: str,
                                                        shown: str) -> None:
    bag_map = tmp_path / "map.yaml"
    bag_map.write_text(f"{key}: {value}\ntopics: {{/hara/objects/cup/pose: cup}}\n")
    line = refused(capsys, "import", "rosbag", str(bag), "--map", str(bag_map), "--scene", str(scene_file),
                   "--out", str(tmp_path / "s.h5"))
    assert line.endswith(f"map.yaml, line 1: '{key}' must be a positive number. Got {shown} instead.")


@pytest.mark.parametrize("content", [b"\x89MCAP0\r\n", b"\x89MCAP0\r\n\x01\x02", b""])
def test_an_mcap_holding_only_its_magic_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   content: bytes) -> None:
    path = tmp_path / "cut.mcap"
    path.write_bytes(content)
    assert "cut.mcap: not a readable ROS bag (" in refused(capsys, "import", "rosbag", str(path), "--topics")


def test_a_truncated_mcap_is_refused_at_every_cut(tmp_path: Path, bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = bag.read_bytes()
    for cut in np.linspace(9, len(data) - 1, 12).astype(int):
        path = tmp_path / f"cut-{cut}.mcap"
        path.write_bytes(data[:cut])
        status = main(["import", "rosbag", str(path), "--topics"])
        out, err = capsys.readouterr()
        assert status in (0, 2) and "Traceback" not in err, (cut, err)
        assert status == 0 or err.count("\n") == 1, (cut, err)


@pytest.mark.parametrize("metadata", [
    "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths: [x.mcap\n",
    "rosbag2_bagfile_information: [1, 2]\n",
    "\xff\xfe",
])
def test_a_broken_rosbag2_metadata_file_is_refused_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                               metadata: str) -> None:
    folder = tmp_path / "bag"
    folder.mkdir()
    (folder / "metadata.yaml").write_bytes(metadata.encode("latin-1"))
    assert "bag: not a readable ROS bag (" in refused(capsys, "import", "rosbag", str(folder), "--topics")


def test_a_mapping_file_that_is_not_utf8_is_refused(tmp_path: Path, bag: Path, scene_file: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    mapping = tmp_path / "map.yaml"
    mapping.write_bytes("cup: tasse \xe9\n".encode("latin-1"))
    line = refused(capsys, "import", "motive-csv", str(take(tmp_path)), "--map", str(mapping),
                   "--out", str(tmp_path / "s.h5"))
    assert line.endswith("map.yaml, line 1: not UTF-8 text (byte 0xe9); save the mapping file as UTF-8.")
    line = refused(capsys, "import", "rosbag", str(bag), "--map", str(mapping), "--scene", str(scene_file),
                   "--out", str(tmp_path / "s.h5"))
    assert line.endswith("map.yaml, line 1: not UTF-8 text (byte 0xe9); save the bag map file as UTF-8.")


def test_one_line_joins_a_message_of_several_lines() -> None:
    assert one_line("x.bag: not readable (while parsing\n  line 4\n\n  expected ']')") == \
        "x.bag: not readable (while parsing line 4 expected ']')"
    assert one_line("one line.") == "one line."


def test_a_writer_takes_an_empty_batch_of_frames(tmp_path: Path) -> None:
    scene = default_scene()
    with RecordingWriter(tmp_path / "s.h5", scene, source="test") as writer:
        writer.append_frames(np.zeros(0), np.zeros((0, 9, 7)), np.zeros((0, 13, 7)))
        writer.append_frames([0.0, 0.01], np.zeros((2, 9, 7)), np.zeros((2, 13, 7)))
    assert len(read_recording(tmp_path / "s.h5")) == 2
