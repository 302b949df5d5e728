"""Fuzzing every kind of file hara reads (issue 19, item 8).

Hypothesis takes a small valid file of each kind -- a session (HDF5), a predictions file
(HDF5), a feature file (HDF5), a labels CSV, a scene YAML, a Motive CSV, a pose table, a Pupil
gaze export, a bag map and a model file, and the input of every importer of the importer
contract (tests/importers/test_import_contract.py: MCAP and ROS 1 bags, a Pupil Capture
recording's gaze.pldata, XDF, ...) -- and damages it: cut at a drawn offset, drawn bits flipped, a drawn
span overwritten with garbage; in text files a number replaced by NaN, inf or a huge value,
or two lines swapped; in HDF5 files a dataset or attribute dropped or retyped, NaN, inf or
huge values written into a dataset, or a dataset shuffled. For every case the library
reader (not a subprocess, so the suite is fast) must return a result that passes its own
checks or raise :class:`~hara.errors.HaraInputError` with a one-line message; anything else
fails the test, and so does a NumPy warning (RuntimeWarning, ComplexWarning: noise beside the
one line, and often a sign of garbage let through) and a case that takes longer than
``CASE_LIMIT_S`` (a timer interrupts a hang).

The example count per test is fixed (``derandomize=True``) so CI is fast and repeatable.
Set the environment variable ``HARA_FUZZ_EXAMPLES`` for a longer run, e.g.::

    HARA_FUZZ_EXAMPLES=300 .venv/bin/python -m pytest -q -s tests/hardening/test_fuzz.py

With ``-s`` the counts per kind (cases, clean refusals, valid results) are printed at the end.

A timer (SIGALRM) interrupts a case that runs past the limit in Python code; a hang inside a C
library cannot be interrupted, so ``faulthandler`` ends the whole run with every thread's
traceback after ``BACKSTOP_S`` rather than let CI hang.

libhdf5 2.0.0 (h5py 3.16.0) loops for ever in ``H5HG__cache_heap_deserialize`` when a damaged
byte of a global heap collection (where variable-length strings, e.g. every text attribute,
live) makes an empty object; hara's reader checks each collection before libhdf5 decodes it
(:mod:`hara.hdf5_files`), and ``test_a_damaged_global_heap_is_refused_not_looped_on`` makes
the case the fuzz suite found.
"""

from __future__ import annotations

import faulthandler
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Any

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from hara.data.datasets import Dataset, SessionInfo
from hara.errors import HaraInputError
from hara.features import SvmFeatures
from hara.features.store import SessionFeatures, compute_session_features, read_feature_file, write_feature_file
from hara.importers import ImportResult, import_pose_table, load_bag_map, read_motive_csv, read_pupil_gaze_csv
from hara.labels import LabelVocabulary, Segments, read_labels_csv, write_labels_csv
from hara.models import Recognizer, create, load_model
from hara.predictions import Predictions, Recognition, read_predictions, write_predictions
from hara.recording import Recording
from hara.recording_file import read_recording, write_recording
from hara.scene import Scene, load_scene
from hara_testing import make_recording

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "importers"))
from test_import_contract import IMPORTERS  # noqa: E402
from test_import_rosbag import BAG_MAP as ROSBAG_TEST_MAP  # noqa: E402

EXAMPLES = int(os.environ.get("HARA_FUZZ_EXAMPLES", "10"))
CASE_LIMIT_S = 5.0
BACKSTOP_S = 60.0
#: Without hypothesis's explain phase: it replays a failing case under a line tracer, slowing
#: pure-Python libraries (pyxdf's clock fit) past CASE_LIMIT_S, so the report showed a timeout
#: instead of the failure.
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
                phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink),
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
REPO = Path(__file__).resolve().parents[2]
MOTIVE_SAMPLE = REPO / "tests" / "data" / "ha5dzs_motive" / "test_markers_enabled_first120.csv"
#: The rosbag tests' bag map, with a max_gap_s to damage too.
BAG_MAP = ROSBAG_TEST_MAP.replace("rate_hz: 120\n", "rate_hz: 120\nmax_gap_s: 0.25\n")
#: (kind, "cases" | "refused" | "valid") -> count, printed at the end of the module.
COUNTS: Counter[tuple[str, str]] = Counter()


class CaseTimeout(BaseException):  # noqa: N818 -- a BaseException, so no reader's except clause catches it
    """A case ran past CASE_LIMIT_S."""


def _on_alarm(signum: int, frame: FrameType | None) -> None:
    raise CaseTimeout(f"a case took more than {CASE_LIMIT_S} s")


def _check_recording(recording: Recording) -> None:
    times = recording.times_s
    assert times.ndim == 1 and np.all(np.isfinite(times)) and np.all(np.diff(times) > 0)
    assert recording.object_poses.shape[:1] == recording.joint_poses.shape[:1] == times.shape
    if recording.gaze is not None:
        gaze_times = recording.gaze.times_s
        assert np.all(np.isfinite(gaze_times)) and np.all(np.diff(gaze_times) >= 0)


def _check_segments(segments: Segments) -> None:
    assert isinstance(segments, Segments)
    assert np.all(np.isfinite(segments.boundaries_s)) and np.all(np.diff(segments.boundaries_s) > 0)


def _check_predictions(predictions: Predictions) -> None:
    assert isinstance(predictions, Predictions)
    if predictions.recognition is not None:
        assert np.all(np.isfinite(predictions.recognition.times_s))


def _check_feature_file(sessions: list[SessionFeatures]) -> None:
    for session in sessions:
        times = session.times_s
        assert np.all(np.isfinite(times)) and np.all(np.diff(times) > 0)
        assert session.features.values.shape == (times.size, 684) and session.label_ids.shape == times.shape
        assert np.isfinite(session.features.values).all()


def _check_import(result: ImportResult) -> None:
    _check_recording(result.recording)
    assert len(result.recording) > 0


READERS: dict[str, tuple[Callable[[Path], Any], Callable[[Any], None]]] = {
    "session": (read_recording, _check_recording),
    "predictions": (read_predictions, _check_predictions),
    "labels": (lambda p: read_labels_csv(p, duration_s=2.0), _check_segments),
    "scene": (load_scene, lambda scene: None if isinstance(scene, Scene) else pytest.fail("not a Scene")),
    "motive": (read_motive_csv, lambda take: None if np.all(np.isfinite(take.times_s)) else pytest.fail("NaN times")),
    "table": (lambda p: import_pose_table(p).recording, _check_recording),
    "pupil": (read_pupil_gaze_csv, lambda gaze: None if np.all(np.isfinite(gaze.timestamps_s)) else pytest.fail("NaN")),
    "bag map": (load_bag_map, lambda bag_map: None),
    "model": (load_model, lambda model: None if isinstance(model, Recognizer) else pytest.fail("not a model")),
    "features": (read_feature_file, _check_feature_file),
}


def _read(kind: str, path: Path) -> None:
    """Read ``path`` as ``kind``; a valid result passes its checks, a refusal is one line, within the limit."""
    read, check = READERS[kind]
    _run_case(kind, lambda: read(path), check)


def _run_case(kind: str, call: Callable[[], Any], check: Callable[[Any], None]) -> None:
    """``call()``: its result passes ``check`` or it raises HaraInputError of one line, within the limit."""
    COUNTS[kind, "cases"] += 1
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, CASE_LIMIT_S)
    faulthandler.dump_traceback_later(BACKSTOP_S, exit=True)
    started = time.perf_counter()
    try:
        with warnings.catch_warnings():  # NumPy's noise would reach the user beside the one line
            warnings.simplefilter("error", RuntimeWarning)
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            result = call()
    except HaraInputError as exc:
        message = str(exc)
        assert message.strip() and "\n" not in message, f"not one line: {message!r}"
        COUNTS[kind, "refused"] += 1
    else:
        check(result)
        COUNTS[kind, "valid"] += 1
    finally:
        faulthandler.cancel_dump_traceback_later()
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert time.perf_counter() - started < CASE_LIMIT_S


@pytest.fixture(scope="module", autouse=True)
def _print_counts() -> Iterator[None]:
    yield
    for kind in dict.fromkeys(kind for kind, _ in COUNTS):
        if COUNTS[kind, "cases"]:
            print(f"\nfuzz {kind}: {COUNTS[kind, 'cases']} cases, {COUNTS[kind, 'refused']} refused in one line, "
                  f"{COUNTS[kind, 'valid']} valid results")


def _tiny_model(path: Path) -> None:
    rng = np.random.default_rng(1)
    values = rng.normal(size=(60, 684)).astype(np.float32)
    data = Dataset(vocabulary=LabelVocabulary(("rest", "work"), "rest"), sessions=(SessionInfo("s"),),
                   session_ids=np.zeros(60, dtype=np.int64), times_s=np.arange(60) / 10,
                   label_ids=(values[:, 0] > 0).astype(np.int64), computed={"svm684": SvmFeatures.from_values(values)})
    create("hgb", max_iter=2, max_leaf_nodes=3).fit(data).save(path)


@pytest.fixture(scope="module")
def valid(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One small valid file of each kind."""
    folder = tmp_path_factory.mktemp("valid")
    paths = {kind: folder / name for kind, name in [
        ("session", "s.h5"), ("predictions", "p.h5"), ("labels", "l.csv"), ("scene", "scene.yaml"),
        ("motive", "take.csv"), ("table", "poses.csv"), ("pupil", "gaze_positions.csv"), ("bag map", "map.yaml"),
        ("model", "m.hara-model"), ("features", "f.h5")]}
    recording = make_recording(36)
    write_recording(paths["session"], recording)
    times = np.arange(6) / 10.0
    ids = np.array([0, 0, 1, 1, 3, 0])
    write_predictions(paths["predictions"], Predictions(LabelVocabulary(), "svm",
                                                        recognition=Recognition(times, np.eye(8)[ids], ids)))
    write_labels_csv(paths["labels"], Segments.from_labels([0.0, 0.5, 1.2, 2.0], ["null", "reaching", "placing"]))
    paths["scene"].write_text((REPO / "src" / "hara" / "data" / "thesis_scene.yaml").read_text())
    first_frames = "".join(MOTIVE_SAMPLE.read_text().splitlines(keepends=True)[:16])  # the header and 9 frames
    paths["motive"].write_text(first_frames.replace("Total Exported Frames,120", "Total Exported Frames,9", 1))
    rng = np.random.default_rng(2)
    rows = ["time_s,body,x,y,z,qx,qy,qz,qw"]
    for frame in range(5):
        for body in ("cup", "bowl"):
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            rows.append(",".join([f"{frame / 100:.3f}", body, *(f"{v:.4f}" for v in [*rng.uniform(-1, 1, 3), *q])]))
    paths["table"].write_text("\n".join(rows) + "\n")
    header = ("gaze_timestamp,world_index,confidence,norm_pos_x,norm_pos_y,base_data,gaze_point_3d_x,"
              "gaze_point_3d_y,gaze_point_3d_z,eye_center0_3d_x,eye_center0_3d_y,eye_center0_3d_z,gaze_normal0_x,"
              "gaze_normal0_y,gaze_normal0_z,eye_center1_3d_x,eye_center1_3d_y,eye_center1_3d_z,gaze_normal1_x,"
              "gaze_normal1_y,gaze_normal1_z")
    gaze_rows = [f"{100.5 + k / 200},0,0.9,0.5,0.5,x,0,0,500,10,0,-20,0,0,1,,,,,," for k in range(5)]
    paths["pupil"].write_text("\n".join([header, *gaze_rows]) + "\n")
    paths["bag map"].write_text(BAG_MAP)
    _tiny_model(paths["model"])
    write_feature_file(paths["features"], [compute_session_features(paths["session"], rate_hz=20.0)], rate_hz=20.0)
    for kind, path in paths.items():  # every valid file reads as valid
        _read(kind, path)
        COUNTS[kind, "cases"] -= 1
        COUNTS[kind, "valid"] -= 1
    return paths


# -- damage of bytes (every kind) --------------------------------------------------------------------------------

def global_heaps(data: bytes) -> list[tuple[int, int]]:
    """The byte spans [start, end) of an HDF5 file's global heap collections ("GCOL", version 1, 8-byte size)."""
    spans, at = [], data.find(b"GCOL")
    while at >= 0 and at + 16 <= len(data):
        if data[at + 4] == 1:
            spans.append((at, at + struct.unpack_from("<Q", data, at + 8)[0]))
        at = data.find(b"GCOL", at + 4)
    return spans


@st.composite
def byte_damage(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` cut at a drawn offset, with drawn bits flipped, or with a drawn span of garbage."""
    size = len(data)
    how = draw(st.sampled_from(["cut", "flip", "garbage"]))
    if how == "cut":
        return data[: draw(st.integers(0, size - 1))]
    damaged = bytearray(data)
    if how == "flip":
        flips = draw(st.lists(st.tuples(st.integers(0, size - 1), st.integers(0, 7)), min_size=1, max_size=8))
        for at, bit in flips:
            damaged[at] ^= 1 << bit
        return bytes(damaged)
    start = draw(st.integers(0, size - 1))
    garbage = draw(st.binary(min_size=1, max_size=64))
    damaged[start:start + len(garbage)] = garbage
    return bytes(damaged)


# -- damage of text (CSV and YAML) -------------------------------------------------------------------------------

ODD_NUMBERS = ["nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e12", "-1", "0", "", "1e-320", "0x10", "1_000"]
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


@st.composite
def text_damage(draw: st.DrawFn, data: bytes) -> bytes:
    """A number replaced by an odd value, or two lines swapped, or (as for every kind) damaged bytes."""
    text = data.decode("utf-8")
    how = draw(st.sampled_from(["number", "swap", "bytes"]))
    numbers = list(NUMBER.finditer(text))
    if how == "number" and numbers:
        match = numbers[draw(st.integers(0, len(numbers) - 1))]
        odd = draw(st.sampled_from(ODD_NUMBERS))
        return (text[: match.start()] + odd + text[match.end():]).encode("utf-8")
    lines = text.splitlines(keepends=True)
    if how == "swap" and len(lines) > 2:
        first, second = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
        lines[first], lines[second] = lines[second], lines[first]
        return "".join(lines).encode("utf-8")
    return draw(byte_damage(data))


# -- damage of HDF5 structure ------------------------------------------------------------------------------------

#: Kinds whose files are binary (damaged as bytes only); the others are text.
BINARY_KINDS = ("session", "predictions", "model", "features")
BINARY_IMPORTS = ("pupil-raw", "rosbag-mcap", "rosbag-ros1", "xdf")


def _members(path: Path) -> tuple[list[str], list[tuple[str, str]]]:
    """The datasets and the (object, attribute) pairs of an HDF5 file, in a fixed order."""
    datasets: list[str] = []
    attributes: list[tuple[str, str]] = [("/", name) for name in sorted(h5py.File(path, "r").attrs)]

    def visit(name: str, item: Any) -> None:
        if isinstance(item, h5py.Dataset):
            datasets.append(name)
        attributes.extend((name, attr) for attr in sorted(item.attrs))

    with h5py.File(path, "r") as handle:
        handle.visititems(visit)
    return sorted(datasets), attributes


ODD_ARRAYS: list[Callable[[np.ndarray], Any]] = [
    lambda a: np.array(b"text"),
    lambda a: np.array([b"a", b"b"]),
    lambda a: np.zeros(a.shape, dtype=np.complex128),
    lambda a: np.float64(1.0),
    lambda a: np.zeros((2, 2, 2, 2)),
    lambda a: a[: a.shape[0] // 2] if a.ndim else a,
    lambda a: np.zeros((0, *a.shape[1:]), dtype=a.dtype),
    lambda a: np.zeros(a.shape, dtype=[("x", "<f8"), ("y", "<i4")]) if a.ndim else np.zeros(1),
]
ODD_VALUES = [np.nan, np.inf, -np.inf, 1e12, -1e12, 1e308, -1.0, 0.0]


@st.composite
def hdf5_damage(draw: st.DrawFn, path: Path) -> Callable[[h5py.File], None]:
    """An edit of a valid HDF5 file: drop or retype a dataset or attribute, odd values, shuffled rows."""
    datasets, attributes = _members(path)
    how = draw(st.sampled_from(["drop dataset", "retype dataset", "odd value", "shuffle", "drop attribute",
                                "retype attribute", "group for dataset"]))
    if how in ("drop attribute", "retype attribute"):
        owner, attr = attributes[draw(st.integers(0, len(attributes) - 1))]
        new = draw(st.sampled_from([np.int64(-3), np.float64(np.nan), b"\xff\xfe", "x" * 300, np.arange(3), "{"]))

        def edit_attribute(handle: h5py.File) -> None:
            if how == "drop attribute":
                del handle[owner].attrs[attr]
            else:
                handle[owner].attrs[attr] = new
        return edit_attribute
    name = datasets[draw(st.integers(0, len(datasets) - 1))]
    odd = draw(st.sampled_from(ODD_ARRAYS))
    value = draw(st.sampled_from(ODD_VALUES))
    at = draw(st.integers(0, 10**6))
    seed = draw(st.integers(0, 2**16))

    def edit_dataset(handle: h5py.File) -> None:
        array = handle[name][()]
        if how == "odd value" or how == "shuffle":
            if not isinstance(array, np.ndarray) or array.size == 0 or array.dtype.kind not in "fiu":
                return
            if how == "odd value":
                flat = array.astype(np.float64).reshape(-1)
                flat[at % flat.size] = value
                array = flat.reshape(array.shape)
            else:
                array = np.random.default_rng(seed).permutation(array)
        elif how == "retype dataset":
            array = odd(np.asarray(array))
        del handle[name]
        if how == "group for dataset":
            handle.create_group(name)
        elif how != "drop dataset":
            handle.create_dataset(name, data=array)
    return edit_dataset


# -- the tests ---------------------------------------------------------------------------------------------------

def _write(folder: Path, name: str, data: bytes) -> Path:
    path = folder / name
    path.write_bytes(data)
    return path


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("cases")


@pytest.mark.parametrize("kind", list(READERS))
@FUZZ
@given(data=st.data())
def test_damaged_bytes_are_read_or_refused_in_one_line(kind, data, valid, cases):
    source = valid[kind]
    original = source.read_bytes()
    strategy = byte_damage(original) if kind in BINARY_KINDS else text_damage(original)
    _read(kind, _write(cases, source.name, data.draw(strategy, label="damaged bytes")))


@pytest.mark.parametrize("kind", ["session", "predictions", "features"])
@FUZZ
@given(data=st.data())
def test_damaged_hdf5_structure_is_read_or_refused_in_one_line(kind, data, valid, cases):
    source = valid[kind]
    edit = data.draw(hdf5_damage(source), label="edit")
    path = _write(cases, source.name, source.read_bytes())
    with h5py.File(path, "r+") as handle:
        edit(handle)
    _read(kind, path)


@pytest.fixture(scope="module")
def valid_imports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One small valid input of each importer of the importer contract, each in a folder of its own."""
    folder = tmp_path_factory.mktemp("imports")
    inputs = {}
    for name, case in IMPORTERS.items():
        (folder / name).mkdir()
        inputs[name] = case.make(folder / name)
        _check_import(case.run(inputs[name]))
    return inputs


@pytest.mark.parametrize("name", list(IMPORTERS))
@FUZZ
@given(data=st.data())
def test_damaged_imports_are_imported_or_refused_in_one_line(name, data, valid_imports, cases):
    case, source = IMPORTERS[name], valid_imports[name]
    folder = cases / f"import-{name}"
    shutil.rmtree(folder, ignore_errors=True)
    shutil.copytree(source.parent, folder)
    copied = folder / source.name
    damaged = case.damaged(copied)
    original = damaged.read_bytes()
    strategy = byte_damage(original) if name in BINARY_IMPORTS else text_damage(original)
    damaged.write_bytes(data.draw(strategy, label="damaged bytes"))
    _run_case(f"import {name}", lambda: case.run(copied), _check_import)


def _damaged_heap(valid: Path, cases: Path, name: str) -> Path:
    """``valid`` with the size of the last object of its first global heap collection turned
    from 2 to 258 bytes (as a fuzz case found): libhdf5's walk then lands on empty free space."""
    data = bytearray(valid.read_bytes())
    (start, _), *_ = global_heaps(bytes(data))
    at, last = start + 16, start + 16  # walk the heap objects (index u16, refs u16, reserved u32, size u64, data)
    while struct.unpack_from("<H", data, at)[0] != 0:
        last, at = at, at + 16 + -(-struct.unpack_from("<Q", data, at + 8)[0] // 8) * 8
    data[last + 9] ^= 1
    return _write(cases, name, bytes(data))


def test_a_damaged_global_heap_is_refused_not_looped_on(valid, cases):
    path = _damaged_heap(valid["predictions"], cases, "hang.h5")
    code = ("import sys\nfrom hara.errors import HaraInputError\nfrom hara.predictions import read_predictions\n"
            "try:\n    read_predictions(sys.argv[1])\nexcept HaraInputError as exc:\n    print(exc)\n")
    try:  # in a subprocess: were the check to fail, libhdf5's loop could not be interrupted here
        shown = subprocess.run([sys.executable, "-c", code, str(path)], timeout=60, check=True,
                               capture_output=True, text=True).stdout
    except subprocess.TimeoutExpired:
        pytest.fail("read_predictions hung on a damaged global heap")
    assert shown == (f"{path}: the predictions file is damaged (its global heap collection at byte 2048 has an empty "
                     f"object at byte 2616 (libhdf5 would loop on it for ever)).\n")


def test_a_global_heap_running_past_its_end_is_refused(valid, cases):
    data = bytearray(valid["session"].read_bytes())
    (start, end), *_ = global_heaps(bytes(data))
    struct.pack_into("<Q", data, start + 16 + 8, end - start)  # the first object as long as the collection
    path = _write(cases, "long.h5", bytes(data))
    with pytest.raises(HaraInputError, match=rf"long.h5: the recording is damaged \(its global heap collection at byte "
                                             rf"{start} has object 1 at byte {start + 16}, {end - start} bytes long, "
                                             r"running past the collection's end\)\.$"):
        read_recording(path)


def test_a_damaged_symbol_table_of_a_predictions_file_is_refused(valid, cases):
    data = valid["predictions"].read_bytes()
    assert b"SNOD" in data
    path = _write(cases, "snod.h5", data.replace(b"SNOD", b"XNOD"))  # h5py raised RuntimeError here
    with pytest.raises(HaraInputError, match=r"snod.h5: the predictions file is damaged \(.*symbol table"):
        read_predictions(path)


@pytest.mark.parametrize(("field", "value", "message"), [
    (10, 99, r"That compression method is not supported"),  # zipfile raised NotImplementedError
    (8, 1, r"encrypted"),  # the general-purpose flags: bit 0 marks the member encrypted (zipfile: RuntimeError)
])
def test_a_model_file_with_a_damaged_zip_directory_is_refused(valid, cases, field, value, message):
    data = bytearray(valid["model"].read_bytes())
    entry = data.find(b"PK\x01\x02")  # the first member's entry in the central directory
    struct.pack_into("<H", data, entry + field, value)
    path = _write(cases, "zip.hara-model", bytes(data))
    with pytest.raises(HaraInputError, match=rf"zip.hara-model: the model file is damaged \(.*{message}"):
        load_model(path)
