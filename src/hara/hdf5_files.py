"""HDF5 files opened through a reader that checks each global heap collection before libhdf5 decodes it.

A global heap collection ("GCOL") holds the variable-length data of a file: every text attribute
h5py writes lives in one. libhdf5 (2.0.0 and earlier) walks the objects of a collection by their
sizes, and an object of index 0 and size 0, which one damaged byte can make, never moves the
walk on: the library loops for ever, holding Python's lock, so no timer can interrupt it.

:func:`open_hdf5` hands h5py a file object instead of a path. libhdf5 reads a collection from
its first byte (collections bypass its metadata accumulator), so when a read starts with the
collection's signature the object walks the collection first, exactly as libhdf5 will. A
collection that would loop, or whose objects run past its end, is handed over with its
signature blanked out: libhdf5 then refuses it as damaged instead of looping, and
:func:`heap_damage` says what was wrong.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import h5py

from hara.errors import library_message

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
HEAP_SIGNATURE = b"GCOL\x01"  # the signature and version 1, the only version there is
HEAP_ALIGNMENT = 8


class HeapCheckingReader(io.FileIO):
    """A file whose reads check the global heap collections they return (see the module's text)."""

    def __init__(self, path: str | Path, mode: str = "rb") -> None:
        super().__init__(path, mode)
        self.checked: set[int] = set()
        self.damage: str | None = None  # what was wrong with the first damaged collection
        self._length_size: int | None = None

    def readinto(self, buffer: Any) -> int:
        at = self.tell()
        count = super().readinto(buffer)
        if count is None or count < len(HEAP_SIGNATURE) or at in self.checked:
            return count or 0
        view = memoryview(buffer).cast("B")
        if bytes(view[:len(HEAP_SIGNATURE)]) == HEAP_SIGNATURE:
            problem = self.heap_problem(at)
            if problem is None:
                self.checked.add(at)
            else:
                self.damage = self.damage or f"its global heap collection at byte {at} {problem}"
                view[:4] = b"\0\0\0\0"  # libhdf5 now stops at the signature
        return count

    def heap_problem(self, at: int) -> str | None:
        """What would stop libhdf5's walk over the collection at byte ``at`` ending where it should, or None."""
        length = self.length_size()
        header_size = 8 + length  # signature, version, 3 reserved bytes, the collection's size
        object_header_size = 8 + length  # index u16, references u16, 4 reserved bytes, the object's size
        header = os.pread(self.fileno(), header_size, at)
        if len(header) < header_size:
            return "is cut off by the file's end"
        size = int.from_bytes(header[8:], "little")
        file_size = os.fstat(self.fileno()).st_size
        if size < header_size or at + size > file_size:
            return f"says it is {size} bytes long, which {'runs past the file' if size >= header_size else 'is too short'}"
        chunk = os.pread(self.fileno(), size, at)
        if len(chunk) < size:
            return "is cut off by the file's end"
        place = header_size
        while place < size:
            if place + object_header_size > size:  # too small for an object: free space
                break
            index = int.from_bytes(chunk[place:place + 2], "little")
            object_size = int.from_bytes(chunk[place + 8:place + 8 + length], "little")
            need = object_size if index == 0 else object_header_size + -(-object_size // HEAP_ALIGNMENT) * HEAP_ALIGNMENT
            if need == 0:
                return f"has an empty object at byte {at + place} (libhdf5 would loop on it for ever)"
            if place + need > size:
                return f"has object {index} at byte {at + place}, {object_size} bytes long, running past the collection's end"
            place += need
        return None

    def length_size(self) -> int:
        """The file's "size of lengths" (bytes), from its superblock; 8 (h5py's) where it cannot be read."""
        if self._length_size is None:
            self._length_size = _length_size(self.fileno())
        return self._length_size


def _length_size(descriptor: int) -> int:
    """The superblock lies at byte 0 or after a user block of 512, 1024, 2048, ... bytes."""
    file_size = os.fstat(descriptor).st_size
    at = 0
    while at + 16 <= file_size:
        head = os.pread(descriptor, 16, at)
        if head[:8] == HDF5_SIGNATURE:
            version = head[8]
            size = head[14] if version in (0, 1) else head[10]
            return size if size in (2, 4, 8, 16) else 8
        at = 512 if at == 0 else at * 2
    return 8


class CheckedFile(h5py.File):
    """An :class:`h5py.File` over a :class:`HeapCheckingReader`, which it closes with itself."""

    reader: HeapCheckingReader

    def close(self) -> None:
        try:
            super().close()
        finally:
            reader = getattr(self, "reader", None)
            if reader is not None:
                reader.close()


def open_hdf5(path: str | Path, mode: str = "r", **options: Any) -> CheckedFile:
    """``h5py.File(path, mode, **options)``, its global heap collections checked as they are read.

    ``mode`` is "r" or "r+"; errors are those of h5py (and of opening the file).
    """
    if mode not in ("r", "r+"):
        raise ValueError(f"open_hdf5 opens files for reading (mode 'r' or 'r+'), not with mode {mode!r}")
    reader = HeapCheckingReader(path, "rb" if mode == "r" else "rb+")
    try:
        root = CheckedFile(reader, mode, **options)
    except BaseException:
        reader.close()
        raise
    root.reader = reader
    return root


def heap_damage(root: h5py.File | None) -> str | None:
    """What the reader of ``root`` (from :func:`open_hdf5`) found wrong with a global heap collection, or None."""
    reader = getattr(root, "reader", None)
    return reader.damage if isinstance(reader, HeapCheckingReader) else None


def damage_message(root: h5py.File | None, error: BaseException) -> str:
    """Why reading ``root`` failed with ``error``, for a one-line refusal: the damaged global heap
    its reader found (libhdf5's own message then only says the signature was bad), else the error's."""
    return heap_damage(root) or library_message(error)


def open_with_access(path: str | Path, access: Any, flags: int) -> CheckedFile:
    """Like :func:`open_hdf5` for a file access property list of one's own (``h5py.h5p.PropFAID``)
    and ``h5py.h5f`` open flags, e.g. to read a file a crashed SWMR writer left open."""
    reader = HeapCheckingReader(path, "rb")
    try:
        access.set_fileobj_driver(h5py.h5fd.fileobj_driver, reader)
        root = CheckedFile(h5py.h5f.open(os.fsencode(str(path)), flags, fapl=access))
    except BaseException:
        reader.close()
        raise
    root.reader = reader
    return root
