"""Global heap collections checked before libhdf5 decodes them (issue 19: no input that hangs).

libhdf5 2.0.0 loops for ever on a collection holding an empty object; :mod:`hara.hdf5_files`
walks each collection as libhdf5 will and blanks the signature of one that would not end where
it should, so the library refuses it instead. The hang itself is tested in a subprocess
(test_fuzz.py); these tests check the walk on valid files of many shapes and on each kind of damage.
"""

from __future__ import annotations

import struct
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hara.errors import HaraInputError
from hara.features.store import read_feature_file
from hara.hdf5_files import HeapCheckingReader, heap_damage, open_hdf5
from hara.recording_file import read_recording, read_recording_header, write_recording
from hara_testing import make_recording


def collections(data: bytes) -> list[int]:
    """Where the file's global heap collections start (signature "GCOL", version 1)."""
    found, at = [], data.find(b"GCOL\x01")
    while at >= 0:
        found.append(at)
        at = data.find(b"GCOL\x01", at + 1)
    return found


#: Text h5py can store as a variable-length string (UTF-8, without NUL).
TEXT = st.text(st.characters(exclude_characters="\x00", exclude_categories=("Cs",)), max_size=300)


@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(texts=st.lists(TEXT, min_size=1, max_size=40), user_block=st.sampled_from([0, 512, 2048]))
def test_every_collection_h5py_writes_passes_the_walk(tmp_path_factory, texts, user_block):
    path = tmp_path_factory.mktemp("heaps") / "texts.h5"
    with h5py.File(path, "w", userblock_size=user_block) as root:
        for k, text in enumerate(texts):
            root.attrs[f"a{k}"] = text
        root.create_dataset("texts", data=texts, dtype=h5py.string_dtype())
    data = path.read_bytes()
    with open_hdf5(path) as root:
        assert [root.attrs[f"a{k}"] for k in range(len(texts))] == texts
        assert [t.decode() for t in root["texts"][()]] == texts
        assert root.reader.checked == set(collections(data)) and root.reader.damage is None


def _first_object(path: Path) -> tuple[bytearray, int]:
    data = bytearray(path.read_bytes())
    start = collections(bytes(data))[0]
    return data, start


@pytest.fixture()
def texts_file(tmp_path: Path) -> Path:
    path = tmp_path / "texts.h5"
    with h5py.File(path, "w") as root:
        root.attrs["first"] = "some text"
        root.attrs["second"] = "more"
    return path


def test_an_empty_object_blanks_the_collection_and_says_why(texts_file, tmp_path):
    data, start = _first_object(texts_file)
    size = struct.unpack_from("<Q", data, start + 8)[0]
    struct.pack_into("<HHIQ", data, start + 16, 0, 0, 0, 0)  # object 0 (free space) of size 0 first
    damaged = tmp_path / "empty.h5"
    damaged.write_bytes(bytes(data))
    with open_hdf5(damaged) as root, pytest.raises(OSError, match="bad global heap collection signature"):
        root.attrs["first"]
    with open_hdf5(damaged) as root:
        with pytest.raises(OSError):
            root.attrs["second"]
        assert heap_damage(root) == (f"its global heap collection at byte {start} has an empty object at byte "
                                     f"{start + 16} (libhdf5 would loop on it for ever)")
    assert size >= 4096


@pytest.mark.parametrize(("field", "value", "problem"), [
    (8, 1 << 40, "says it is 1099511627776 bytes long, which runs past the file"),
    (8, 8, "says it is 8 bytes long, which is too short"),
    (16 + 8, 1 << 62, "has object 1 at byte {object}, 4611686018427387904 bytes long, running past the collection's end"),
])
def test_sizes_that_run_past_their_bounds_are_refused(texts_file, tmp_path, field, value, problem):
    data, start = _first_object(texts_file)
    struct.pack_into("<Q", data, start + field, value)
    damaged = tmp_path / "sizes.h5"
    damaged.write_bytes(bytes(data))
    with open_hdf5(damaged) as root:
        with pytest.raises(OSError):
            root.attrs["first"]
        assert heap_damage(root) == f"its global heap collection at byte {start} " + problem.format(object=start + 16)


def test_a_collection_cut_off_by_the_files_end_is_refused(texts_file, tmp_path):
    data, start = _first_object(texts_file)
    assert start + 4096 == len(data)  # h5py puts this file's one collection last
    damaged = tmp_path / "cut.h5"
    damaged.write_bytes(bytes(data[:start + 100]))
    reader = HeapCheckingReader(damaged)
    try:
        assert reader.heap_problem(start) == "says it is 4096 bytes long, which runs past the file"
        assert reader.length_size() == 8
    finally:
        reader.close()


def test_the_file_object_is_closed_with_the_file(texts_file):
    root = open_hdf5(texts_file)
    reader = root.reader
    root.close()
    assert reader.closed
    with open_hdf5(texts_file, "r+") as root:
        root.attrs["third"] = "written through the checking reader"
    with open_hdf5(texts_file) as root:
        assert root.attrs["third"] == "written through the checking reader"
    with pytest.raises(ValueError, match="mode 'r' or 'r\\+'"):
        open_hdf5(texts_file, "w")


def test_a_damaged_heap_in_a_recording_is_refused_by_each_reader(tmp_path):
    path = tmp_path / "s.h5"
    write_recording(path, make_recording(24))
    data, start = _first_object(path)
    struct.pack_into("<HHIQ", data, start + 16, 0, 0, 0, 0)
    path.write_bytes(bytes(data))
    expected = rf"s.h5: the recording is damaged \(its global heap collection at byte {start} has an empty object"
    for reader in (read_recording, read_recording_header):
        with pytest.raises(HaraInputError, match=expected):
            reader(path)


# -- the feature file's reader ------------------------------------------------------------------------------------

@pytest.fixture()
def feature_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    from hara.cli import main

    session = tmp_path / "s.h5"
    write_recording(session, make_recording(240))
    out = tmp_path / "features.h5"
    assert main(["features", str(session), "--out", str(out), "--no-cache"]) == 0
    capsys.readouterr()
    return out


def _edit(path: Path, edit) -> Path:  # noqa: ANN001
    with h5py.File(path, "r+") as root:
        edit(root["sessions/s"])
    return path


@pytest.mark.parametrize(("edit", "message"), [
    (lambda g: g.__delitem__("svm684"), r"/sessions/s/svm684 is missing\.$"),
    (lambda g: (g.__delitem__("times_s"), g.create_dataset("times_s", data="text")),
     r"/sessions/s/times_s is 0-D of dtype object; a feature file stores it 1-D of kind 'f'\.$"),
    (lambda g: g["times_s"].__setitem__(3, np.nan), r"/sessions/s/times_s is not finite and strictly increasing\.$"),
    (lambda g: g["svm684"].__setitem__((2, 5), np.inf), r"/sessions/s/svm684 holds NaN or infinite values"),
    (lambda g: g["label_ids"].__setitem__(0, 99), r"/sessions/s/label_ids needs one id per sample \(of \d+\), each below 8\.$"),
    (lambda g: g.attrs.__setitem__("label_names", "[]"), r"its label_names attribute is not a list of label names\.$"),
    (lambda g: g.attrs.__setitem__("label_names", "[1"), r"/sessions/s: its label_names attribute is not JSON \("),
    (lambda g: (g.__delitem__("svm684_valid"), g.create_dataset("svm684_valid", data=np.ones((2, 684), bool))),
     r"SVM features must have times"),
])
def test_a_feature_file_with_wrong_contents_is_refused_in_one_line(feature_file, edit, message):
    _edit(feature_file, edit)
    with pytest.raises(HaraInputError, match=message) as caught:
        read_feature_file(feature_file)
    assert str(caught.value).startswith(str(feature_file)) and "\n" not in str(caught.value)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda root: root.__delitem__("sessions"), r"features.h5: holds no /sessions group\.$"),
    (lambda root: root["sessions"].create_dataset("extra", data=[1.0]), r"features.h5: /sessions/extra is not a group\.$"),
    (lambda root: root.attrs.__setitem__("format_version", "1"),
     r"features.h5: feature file format version '1' is not supported; this hara reads version 1\.$"),
    (lambda root: root.attrs.__setitem__("format", 3), r"features.h5: /: its 'format' attribute is not text\.$"),
])
def test_a_feature_file_of_the_wrong_layout_is_refused_in_one_line(feature_file, edit, message):
    with h5py.File(feature_file, "r+") as root:
        edit(root)
    with pytest.raises(HaraInputError, match=message):
        read_feature_file(feature_file)


def test_a_damaged_or_foreign_feature_file_is_refused(feature_file, tmp_path):
    text = tmp_path / "not.h5"
    text.write_text("times,values\n")
    with pytest.raises(HaraInputError, match=r"not.h5: not an HDF5 file \(a hara feature file is HDF5\)\.$"):
        read_feature_file(text)
    data, start = _first_object(feature_file)
    struct.pack_into("<HHIQ", data, start + 16, 0, 0, 0, 0)
    feature_file.write_bytes(bytes(data))
    with pytest.raises(HaraInputError, match=rf"features.h5: .*global heap collection at byte {start} has an empty"):
        read_feature_file(feature_file)
