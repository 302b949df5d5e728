# Interface used by the LSTM recognizers (issue 7): keep it stable.
"""The model file: a zip of JSON and plain arrays, never pickle.

Loading a model file never runs code from it. The zip holds::

    config.json          the model's name, parameters, labels, inputs, hara version, state
    arrays/<name>.npy    numeric arrays (NumPy .npy, read with allow_pickle=False)
    blobs/<name>         opaque bytes a model interprets itself, e.g. a safetensors file or
                         ``torch.save(state_dict)`` bytes read back with ``torch.load(weights_only=True)``
    checksums.json       SHA-256 of every other member

:func:`write_model_file` and :func:`read_model_file` handle the container; what goes into
``config.json`` is up to :class:`hara.models.base.Recognizer`. A file whose members do not
match ``checksums.json`` (edited or damaged after it was written) is refused; so is a
member the checksums do not list. The checksums guard against accidental damage and
careless edits; they do not make a file from an untrusted source trustworthy, which the
format achieves by holding no code.

Before any member is read, the zip's directory is checked: the members together may inflate
to at most :data:`MAX_INFLATION` times the file's size on disk (or :data:`INFLATION_FLOOR_BYTES`)
and never to more than the machine's memory, so a small file cannot make the reader allocate
gigabytes. JSON members nest at most 64 levels deep (:mod:`hara.json_text`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara import __version__
from hara.errors import HaraInputError
from hara.json_text import parse_json
from hara.resources import check_memory, format_bytes

FORMAT_NAME = "hara-model"
FORMAT_VERSION = 1
CONFIG_MEMBER = "config.json"
CHECKSUM_MEMBER = "checksums.json"
ARRAY_PREFIX = "arrays/"
BLOB_PREFIX = "blobs/"
#: The largest member a reader accepts (a guard against zip bombs), bytes.
MAX_MEMBER_BYTES = 8 * 1024**3
#: How much larger than the file its members may be, all together, once inflated. A model's
#: arrays and weights compress 1.1-10 times; a zip bomb's zeros about 1,000 times.
MAX_INFLATION = 100
#: What the members may hold in all whatever the file's size, bytes (a small file of a small
#: model may compress its JSON more than :data:`MAX_INFLATION` times).
INFLATION_FLOOR_BYTES = 64 * 1024**2


@dataclass(frozen=True)
class ModelFile:
    """The parts of a model file.

    Attributes
    ----------
    config : dict
        JSON data; :func:`write_model_file` adds ``format``, ``format_version`` and
        ``hara_version``.
    arrays : dict of str to ndarray
        Named numeric arrays (no object dtype); names are file names without ``/``.
    blobs : dict of str to bytes
        Named byte strings.
    """

    config: dict[str, Any]
    arrays: dict[str, NDArray[Any]] = field(default_factory=dict)
    blobs: dict[str, bytes] = field(default_factory=dict)


def _check_name(name: str, what: str) -> None:
    if not name or "/" in name or "\\" in name or name.startswith(".") or not name.isprintable():
        raise HaraInputError(f"A model file {what} name must be a plain file name. Got {name!r} instead.")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_model_file(path: str | Path, contents: ModelFile, *, force: bool = False) -> None:
    """Write a model file (the file appears only when complete).

    Raises
    ------
    HaraInputError
        When the file exists and ``force`` is False, its folder is missing, the config is
        not JSON data, a name is not a plain file name or an array holds Python objects.
    """
    path = Path(path)
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    if path.is_dir():
        raise HaraInputError(f"{path}: is a folder, not a model file.")
    if not path.parent.is_dir():
        raise HaraInputError(f"{path}: the folder {path.parent} does not exist.")
    config = dict(contents.config)
    config.update({"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "hara_version": __version__})
    try:
        config_bytes = json.dumps(config, indent=1, allow_nan=False).encode()
    except (TypeError, ValueError) as exc:
        raise HaraInputError(f"A model's config must be plain JSON data ({exc}).") from exc
    members: dict[str, bytes] = {CONFIG_MEMBER: config_bytes}
    for name, array in contents.arrays.items():
        _check_name(name, "array")
        array = np.asarray(array)
        if array.dtype.hasobject:
            raise HaraInputError(f"The model array {name!r} holds Python objects; model files hold numbers only.")
        buffer = io.BytesIO()
        np.save(buffer, array, allow_pickle=False)
        members[f"{ARRAY_PREFIX}{name}.npy"] = buffer.getvalue()
    for name, blob in contents.blobs.items():
        _check_name(name, "blob")
        members[f"{BLOB_PREFIX}{name}"] = bytes(blob)
    checksums = {member: _sha256(data) for member, data in members.items()}
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(temporary, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
            for member, data in members.items():
                archive.writestr(member, data)
            archive.writestr(CHECKSUM_MEMBER, json.dumps(checksums, indent=1))
        os.replace(temporary, path)
    finally:
        if temporary.exists():
            temporary.unlink()


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> bytes:
    if info.file_size > MAX_MEMBER_BYTES:
        raise HaraInputError(f"{path}: the member {info.filename!r} is too large ({info.file_size} bytes).")
    try:
        return archive.read(info)
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError, NotImplementedError, RuntimeError) as exc:
        # A bad CRC raises BadZipFile; a flip that breaks the deflate stream itself, zlib.error; one in the
        # compression method, NotImplementedError; one in the flags that marks the member encrypted, RuntimeError.
        raise HaraInputError(f"{path}: the model file is damaged ({info.filename}: {exc}).") from exc


def _check_sizes(infos: list[zipfile.ZipInfo], path: Path) -> None:
    """Refuse members that would inflate far beyond the file's size, or beyond the machine's memory,
    before any of them is read."""
    total = sum(info.file_size for info in infos)
    on_disk = path.stat().st_size
    if total > max(MAX_INFLATION * on_disk, INFLATION_FLOOR_BYTES):
        raise HaraInputError(
            f"{path}: the model file's members would inflate to {format_bytes(total)} from {format_bytes(on_disk)} "
            f"on disk (more than {MAX_INFLATION} times); a model file does not compress that much, so it is "
            "damaged or not a hara model."
        )
    check_memory(total, what=f"{path}: the model file's members", advice="load it on a larger machine")


def read_model_file(path: str | Path) -> ModelFile:
    """Read and verify a model file.

    Raises
    ------
    HaraInputError
        When the file is missing, not a hara model file (a pickle, say), of a newer format
        version, damaged, or modified after it was written (a member that does not match
        its checksum, a missing or an unlisted member); the message names the file.
    """
    path = Path(path)
    if not path.exists():
        raise HaraInputError(f"{path}: no such model file.")
    if path.is_dir():
        raise HaraInputError(f"{path}: is a folder, not a model file.")
    if not zipfile.is_zipfile(path):
        raise HaraInputError(
            f"{path}: not a hara model file (a model file is a zip written by `hara train`; "
            "pickled models are not read, since loading them could run code)."
        )
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise HaraInputError(f"{path}: the model file is damaged ({exc}).") from exc
    with archive:
        infos = {info.filename: info for info in archive.infolist()}
        if CONFIG_MEMBER not in infos or CHECKSUM_MEMBER not in infos:
            raise HaraInputError(f"{path}: a zip file, but not a hara model file (it has no {CONFIG_MEMBER} "
                                 f"and {CHECKSUM_MEMBER}).")
        _check_sizes(list(infos.values()), path)
        checksums = parse_json(_read_member(archive, infos[CHECKSUM_MEMBER], path),
                               source=f"{path}: the model file's {CHECKSUM_MEMBER}")
        if not isinstance(checksums, dict) or not all(isinstance(v, str) for v in checksums.values()):
            raise HaraInputError(f"{path}: the model file's {CHECKSUM_MEMBER} is damaged (not an object of "
                                 "member names and digests).")
        for member in infos:
            if member != CHECKSUM_MEMBER and member not in checksums:
                raise HaraInputError(f"{path}: the model file was modified after it was written: "
                                     f"{member!r} is not one of its members.")
        members: dict[str, bytes] = {}
        for member, digest in checksums.items():
            if member not in infos:
                raise HaraInputError(f"{path}: the model file is incomplete: {member!r} is missing.")
            data = _read_member(archive, infos[member], path)
            if _sha256(data) != digest:
                raise HaraInputError(f"{path}: the model file was modified after it was written: "
                                     f"{member!r} does not match its checksum.")
            members[member] = data
    config = parse_json(members[CONFIG_MEMBER], source=f"{path}: the model file's {CONFIG_MEMBER}")
    if not isinstance(config, dict) or config.get("format") != FORMAT_NAME:
        raise HaraInputError(f"{path}: a zip file, but not a hara model file (its format is not {FORMAT_NAME!r}).")
    version = config.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
        raise HaraInputError(f"{path}: model file format version {version!r} is not supported; this hara "
                             f"(version {__version__}) reads versions up to {FORMAT_VERSION}.")
    arrays: dict[str, NDArray[Any]] = {}
    blobs: dict[str, bytes] = {}
    for member, data in members.items():
        if member.startswith(ARRAY_PREFIX) and member.endswith(".npy"):
            name = member[len(ARRAY_PREFIX):-len(".npy")]
            try:
                arrays[name] = np.load(io.BytesIO(data), allow_pickle=False)
            except ValueError as exc:
                raise HaraInputError(f"{path}: the array {name!r} is not a plain numeric array ({exc}).") from exc
        elif member.startswith(BLOB_PREFIX):
            blobs[member[len(BLOB_PREFIX):]] = data
        elif member != CONFIG_MEMBER:
            raise HaraInputError(f"{path}: the model file has an unexpected member {member!r}.")
    return ModelFile(config=config, arrays=arrays, blobs=blobs)


def require_arrays(arrays: Mapping[str, NDArray[Any]], names: tuple[str, ...], *, source: str) -> None:
    """Check that the model file's arrays include ``names``.

    Raises
    ------
    HaraInputError
        Naming the first missing array.
    """
    for name in names:
        if name not in arrays:
            raise HaraInputError(f"{source}: the model file lacks the array {name!r}.")
