"""Requests that would exhaust the machine are refused before anything is allocated or built
(issue 19, part 3): a feature rate of 1e9 Hz, JSON nested 100,000 deep, a model file that
inflates 1,000 times, a model of 100,000,000 ensemble members."""

from __future__ import annotations

import fractions
import hashlib
import io
import json
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hara import resources
from hara.cli import main
from hara.errors import HaraInputError
from hara.json_text import MAX_DEPTH, json_depth, parse_json
from hara.models.container import (
    CHECKSUM_MEMBER,
    CONFIG_MEMBER,
    FORMAT_NAME,
    FORMAT_VERSION,
    read_model_file,
    write_model_file,
)
from hara.recording_file import write_recording
from hara_testing import make_recording


def test_features_at_1e9_hz_are_refused_saying_what_they_would_need(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    session = tmp_path / "s.h5"
    write_recording(session, make_recording(240))  # 2 s
    out = tmp_path / "features.h5"
    start = time.monotonic()
    status = main(["features", str(session), "--rate", "1e9", "--out", str(out), "--no-cache"])
    _, err = capsys.readouterr()
    assert status == 2 and err.count("\n") == 1
    assert f"{session}: 1991666667 feature samples at 1e+09 Hz over 2.0 s would need 14.8 TiB of memory" in err
    assert "this machine has" in err and "Choose a lower --rate." in err
    assert time.monotonic() - start < 10 and not out.exists()


def test_check_memory_compares_with_the_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(resources, "physical_memory_bytes", lambda: 1024**3)
    resources.check_memory(1024**3, what="x", advice="ask for less")  # exactly fits
    with pytest.raises(HaraInputError, match=r"^x would need 1.5 GiB of memory; this machine has 1.0 GiB. "
                                             r"Ask for less.$"):
        resources.check_memory(1.5 * 1024**3, what="x", advice="ask for less")
    monkeypatch.setattr(resources, "physical_memory_bytes", lambda: None)
    resources.check_memory(1e30, what="x", advice="ask for less")  # unknown memory: nothing to compare


def test_the_machine_reports_its_memory() -> None:
    memory = resources.physical_memory_bytes()
    assert memory is not None and memory > 256 * 1024**2


@pytest.mark.parametrize(("count", "text"), [(0, "0 bytes"), (1023, "1023 bytes"), (1536, "1.5 KiB"),
                                             (5 * 1024**3, "5.0 GiB"), (3 * 1024**5, "3.0 PiB")])
def test_format_bytes(count: int, text: str) -> None:
    assert resources.format_bytes(count) == text


# --------------------------------------------------------------------------------------
# JSON nesting


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def test_json_nesting_is_bounded() -> None:
    assert json_depth(json.loads(nested(MAX_DEPTH))) == MAX_DEPTH
    assert parse_json(nested(MAX_DEPTH), source="x") == json.loads(nested(MAX_DEPTH))
    assert json_depth({"a": [1, {"b": 2}], "c": 3}) == 3 and json_depth(7) == 0
    with pytest.raises(HaraInputError, match="^x nests deeper than 64 levels.$"):
        parse_json(nested(MAX_DEPTH + 1), source="x")
    with pytest.raises(HaraInputError, match="^x nests deeper than 64 levels.$"):
        parse_json(nested(200_000), source="x")  # json.loads itself would raise RecursionError
    with pytest.raises(HaraInputError, match=r"^x is not JSON \("):
        parse_json(b"\xff{", source="x")


def raw_model_file(path: Path, members: dict[str, bytes]) -> None:
    """A zip of ``members`` with fresh checksums, as a careful forger would write it."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
        digests = {name: hashlib.sha256(data).hexdigest() for name, data in members.items()}
        archive.writestr(CHECKSUM_MEMBER, json.dumps(digests))


def test_a_deeply_nested_model_config_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "deep.hara-model"
    config = '{"format": "hara-model", "format_version": 1, "x": ' + nested(100_000) + "}"
    raw_model_file(path, {CONFIG_MEMBER: config.encode()})
    with pytest.raises(HaraInputError, match=r"deep.hara-model: the model file's config.json nests deeper than 64"):
        read_model_file(path)


def test_deeply_nested_checksums_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "deep.hara-model"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr(CONFIG_MEMBER, "{}")
        archive.writestr(CHECKSUM_MEMBER, nested(100_000))
    with pytest.raises(HaraInputError, match=r"deep.hara-model: the model file's checksums.json nests deeper"):
        read_model_file(path)


# --------------------------------------------------------------------------------------
# Sizes in the model file


def test_a_model_file_that_inflates_a_thousand_times_is_refused_before_reading(tmp_path: Path) -> None:
    """200 MiB of zeros deflate to 0.2 MiB; the members are refused from the zip's directory alone."""
    path = tmp_path / "bomb.hara-model"
    config = json.dumps({"format": FORMAT_NAME, "format_version": FORMAT_VERSION}).encode()
    chunk, digest = bytes(1024**2), hashlib.sha256()
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        archive.writestr(CONFIG_MEMBER, config)
        with archive.open("blobs/weights", "w", force_zip64=True) as member:
            for _ in range(200):
                member.write(chunk)
                digest.update(chunk)
        archive.writestr(CHECKSUM_MEMBER, json.dumps({CONFIG_MEMBER: hashlib.sha256(config).hexdigest(),
                                                      "blobs/weights": digest.hexdigest()}))
    assert path.stat().st_size < 2 * 1024**2
    start = time.monotonic()
    with pytest.raises(HaraInputError, match=r"bomb.hara-model: the model file's members would inflate to 200.0 MiB "
                                             r"from [0-9.]+ KiB on disk \(more than 100 times\)"):
        read_model_file(path)
    assert time.monotonic() - start < 1.0


def test_a_small_model_file_that_compresses_well_still_loads(tmp_path: Path) -> None:
    path = tmp_path / "zeros.hara-model"
    write_model_file(path, _contents({"zeros": np.zeros(1_000_000)}))  # 8 MB of zeros: about 8 kB on disk
    assert path.stat().st_size < 100_000
    assert read_model_file(path).arrays["zeros"].shape == (1_000_000,)


def _contents(arrays: dict[str, np.ndarray]):  # noqa: ANN202
    from hara.models.container import ModelFile

    return ModelFile(config={"model": "x"}, arrays=arrays)


# --------------------------------------------------------------------------------------
# The LSTM's ensemble members and weights


torch = pytest.importorskip("torch", reason="the LSTM recognizers need torch")


@pytest.fixture(scope="module")
def lstm_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from hara.data.inputs import SEQUENCE, InputKind, input_kind
    from hara.features.sequences import sequence_inputs
    from hara.labels import LabelVocabulary
    from hara.models import create

    recording = make_recording(1200, seed=2)
    times = np.linspace(recording.times_s[11], recording.times_s[-1], 120)

    class Data:
        label_ids = np.arange(120) % 3
        vocabulary = LabelVocabulary()

        def inputs(self, kind: InputKind | str) -> object:
            assert input_kind(kind) is SEQUENCE
            return sequence_inputs(recording, times)

        def __len__(self) -> int:
            return 120

    path = tmp_path_factory.mktemp("lstm") / "lstm.hara-model"
    create("lstm", seed=0, max_epochs=1, progress_bar=False, device="cpu", threads=1).fit(Data()).save(path)
    return path


def test_a_hundred_million_members_are_refused_before_building_them(lstm_file: Path, tmp_path: Path) -> None:
    from hara.models import load_model

    contents = read_model_file(lstm_file)
    contents.config["state"]["architecture"]["members"] = 100_000_000
    path = tmp_path / "many.hara-model"
    write_model_file(path, contents)  # fresh checksums
    start = time.monotonic()
    with pytest.raises(HaraInputError, match=r"many.hara-model: the network weights hold \d+ bytes, too few for "
                                             r"100000000 members of \d+ bytes each"):
        load_model(path)
    assert time.monotonic() - start < 10
    assert load_model(lstm_file).network_ is not None  # the original still loads


def test_weights_that_are_not_plain_tensors_are_refused_in_one_line(lstm_file: Path, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from hara.models import load_model

    contents = read_model_file(lstm_file)
    buffer = io.BytesIO()
    state = torch.load(io.BytesIO(contents.blobs["weights"]), weights_only=True)
    torch.save({**state, "extra": fractions.Fraction(1, 3)}, buffer)  # a class the weights-only loader refuses
    contents.blobs["weights"] = buffer.getvalue()
    path = tmp_path / "pickled.hara-model"
    write_model_file(path, contents)
    with pytest.raises(HaraInputError, match=r"pickled.hara-model: the network weights cannot be read \(they hold a "
                                             r"fractions.Fraction, and only plain tensors are loaded, since anything "
                                             r"else could run code\)\.$") as raised:
        load_model(path)
    assert "\n" not in str(raised.value)
    session = tmp_path / "s.h5"
    write_recording(session, make_recording(240))
    status = main(["predict", str(session), "--model", str(path), "--out", str(tmp_path / "out")])
    _, err = capsys.readouterr()
    assert status == 2 and err.count("\n") == 1 and "only plain tensors are loaded" in err
