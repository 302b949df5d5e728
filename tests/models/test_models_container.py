"""The model file container: round trip, and refusal of foreign, damaged and edited files."""

from __future__ import annotations

import io
import json
import pickle
import zipfile

import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.models.container import ModelFile, read_model_file, write_model_file


def _write(path, **config):
    contents = ModelFile(config={"model": "x", **config},
                         arrays={"weights": np.arange(6.0).reshape(2, 3), "ids": np.array([1, 2], dtype=np.int16)},
                         blobs={"state.safetensors": b"\x00\x01bytes"})
    write_model_file(path, contents)
    return contents


def _rewrite(path, change):
    """Copy the zip member by member, letting ``change(name, data)`` alter one."""
    with zipfile.ZipFile(path) as archive:
        members = {info.filename: archive.read(info) for info in archive.infolist()}
    members = change(members)
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def test_round_trip_keeps_config_arrays_and_blobs(tmp_path):
    path = tmp_path / "m.hara-model"
    _write(path, params={"C": 8.0})
    back = read_model_file(path)
    assert back.config["model"] == "x" and back.config["params"] == {"C": 8.0}
    assert back.config["format"] == "hara-model" and "hara_version" in back.config
    np.testing.assert_array_equal(back.arrays["weights"], np.arange(6.0).reshape(2, 3))
    assert back.arrays["ids"].dtype == np.int16
    assert back.blobs == {"state.safetensors": b"\x00\x01bytes"}


def test_write_refuses_existing_files_objects_and_bad_names(tmp_path):
    path = tmp_path / "m.hara-model"
    _write(path)
    with pytest.raises(HaraInputError, match="already exists; pass --force"):
        _write(path)
    with pytest.raises(HaraInputError, match="holds Python objects"):
        write_model_file(tmp_path / "o", ModelFile(config={}, arrays={"a": np.array([{}], dtype=object)}))
    with pytest.raises(HaraInputError, match="plain file name"):
        write_model_file(tmp_path / "n", ModelFile(config={}, arrays={"../a": np.zeros(1)}))
    with pytest.raises(HaraInputError, match="plain JSON data"):
        write_model_file(tmp_path / "j", ModelFile(config={"x": object()}))
    with pytest.raises(HaraInputError, match="does not exist"):
        write_model_file(tmp_path / "missing" / "m", ModelFile(config={}))


def test_a_pickle_is_refused_without_being_loaded(tmp_path):
    path = tmp_path / "model.pkl"
    path.write_bytes(pickle.dumps({"evil": "payload"}))
    with pytest.raises(HaraInputError, match="not a hara model file.*pickled models are not read"):
        read_model_file(path)


def test_missing_and_foreign_files(tmp_path):
    with pytest.raises(HaraInputError, match="no such model file"):
        read_model_file(tmp_path / "nothing")
    with pytest.raises(HaraInputError, match="is a folder"):
        read_model_file(tmp_path)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as archive:
        archive.writestr("readme.txt", "hello")
    with pytest.raises(HaraInputError, match="a zip file, but not a hara model file"):
        read_model_file(other)


def test_an_edited_array_is_refused(tmp_path):
    path = tmp_path / "m.hara-model"
    _write(path)

    def edit(members):
        buffer = io.BytesIO()
        np.save(buffer, np.full((2, 3), 99.0))
        members["arrays/weights.npy"] = buffer.getvalue()
        return members

    _rewrite(path, edit)
    with pytest.raises(HaraInputError, match=r"modified after it was written: 'arrays/weights\.npy' does not match"):
        read_model_file(path)


def test_an_edited_config_is_refused(tmp_path):
    path = tmp_path / "m.hara-model"
    _write(path)

    def edit(members):
        config = json.loads(members["config.json"])
        config["vocabulary"] = ["a", "b"]
        members["config.json"] = json.dumps(config).encode()
        return members

    _rewrite(path, edit)
    with pytest.raises(HaraInputError, match="'config.json' does not match its checksum"):
        read_model_file(path)


def test_added_and_removed_members_are_refused(tmp_path):
    path = tmp_path / "m.hara-model"
    _write(path)
    _rewrite(path, lambda m: {**m, "arrays/extra.npy": m["arrays/ids.npy"]})
    with pytest.raises(HaraInputError, match="'arrays/extra.npy' is not one of its members"):
        read_model_file(path)
    _write(path := tmp_path / "m2.hara-model")
    _rewrite(path, lambda m: {k: v for k, v in m.items() if k != "blobs/state.safetensors"})
    with pytest.raises(HaraInputError, match="incomplete: 'blobs/state.safetensors' is missing"):
        read_model_file(path)


def test_an_object_array_smuggled_in_with_fresh_checksums_is_refused(tmp_path):
    """Even a file whose checksums were recomputed cannot make np.load unpickle."""
    path = tmp_path / "m.hara-model"
    _write(path)

    def smuggle(members):
        buffer = io.BytesIO()
        np.save(buffer, np.array([{"x": 1}], dtype=object), allow_pickle=True)
        members["arrays/weights.npy"] = buffer.getvalue()
        import hashlib

        sums = json.loads(members["checksums.json"])
        sums["arrays/weights.npy"] = hashlib.sha256(members["arrays/weights.npy"]).hexdigest()
        members["checksums.json"] = json.dumps(sums).encode()
        return members

    _rewrite(path, smuggle)
    with pytest.raises(HaraInputError, match="'weights' is not a plain numeric array"):
        read_model_file(path)


def test_a_newer_format_version_is_refused(tmp_path):
    path = tmp_path / "m.hara-model"
    _write(path)

    def newer(members):
        import hashlib

        config = json.loads(members["config.json"])
        config["format_version"] = 99
        members["config.json"] = json.dumps(config).encode()
        sums = json.loads(members["checksums.json"])
        sums["config.json"] = hashlib.sha256(members["config.json"]).hexdigest()
        members["checksums.json"] = json.dumps(sums).encode()
        return members

    _rewrite(path, newer)
    with pytest.raises(HaraInputError, match="format version 99 is not supported"):
        read_model_file(path)


def _flipped_copies(path, member, tmp_path):
    """Copies of ``path`` with one bit flipped, for every byte of ``member``'s stored (deflated) data."""
    raw = path.read_bytes()
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo(member)
    # The local header is 30 bytes plus the name and its own extra field (not always the central directory's).
    name_length, extra_length = int.from_bytes(raw[info.header_offset + 26:info.header_offset + 28], "little"), \
        int.from_bytes(raw[info.header_offset + 28:info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_length + extra_length
    for position in range(start, start + info.compress_size):
        damaged = bytearray(raw)
        damaged[position] ^= 0x10
        copy = tmp_path / "flipped.hara-model"
        copy.write_bytes(damaged)
        yield position, copy


def _check_flips(path, tmp_path):
    original = read_model_file(path)
    refused = 0
    for position, copy in _flipped_copies(path, "arrays/weights.npy", tmp_path):
        try:
            back = read_model_file(copy)
        except HaraInputError as exc:
            assert str(exc).startswith(f"{copy}: the model file is damaged (arrays/weights.npy: "), (position, exc)
            refused += 1
        else:  # a flip in the padding bits of the deflate stream leaves the data as it was
            np.testing.assert_array_equal(back.arrays["weights"], original.arrays["weights"])
    return refused


def test_every_flipped_bit_in_stored_weights_is_refused_as_damage(tmp_path):
    """A zip whose members are stored, not deflated (as other zip tools write it): the CRC catches every flip."""
    path = tmp_path / "m.hara-model"
    _write(path)
    _rewrite(path, lambda members: members)  # zipfile's default: ZIP_STORED
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("arrays/weights.npy")
    assert info.compress_type == zipfile.ZIP_STORED
    assert _check_flips(path, tmp_path) == info.compress_size


def test_every_flipped_bit_in_deflated_weights_is_refused_or_harmless(tmp_path):
    """The file as hara writes it: each flip in the weights' deflated bytes is refused as damage, or changes nothing."""
    path = tmp_path / "m.hara-model"
    write_model_file(path, ModelFile(config={"model": "x"},
                                     arrays={"weights": np.random.default_rng(0).normal(size=(20, 30))}))
    _check_flips(path, tmp_path)
