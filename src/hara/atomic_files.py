"""Files replaced atomically: leftovers of killed writers, and renames that survive a power cut."""

from __future__ import annotations

import os
from pathlib import Path


def remove_stale_copies(path: Path, *, tag: str) -> None:
    """Remove the copies ``.<name>.<tag>-<pid>.tmp`` that writers killed while replacing ``path``
    left beside it (those whose process is gone)."""
    for leftover in path.parent.glob(f".{path.name}.{tag}-*.tmp"):
        pid = leftover.name.rsplit("-", 1)[-1].removesuffix(".tmp")
        if pid.isdigit() and not process_alive(int(pid)):
            leftover.unlink(missing_ok=True)


def process_alive(pid: int) -> bool:
    """Whether a process with this id runs (perhaps another user's)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, but another user's
        return True
    return True


def fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (a power cut right after it keeps the new name)."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:  # a folder that cannot be opened (some file systems): the rename still happened
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)


def write_text_atomically(path: Path, text: str, *, durable: bool = False) -> None:
    """Write ``text`` (UTF-8) to a temporary file beside ``path`` and rename it over ``path``, so that an
    interrupted write never leaves half a file; ``durable`` also syncs the file to disk before the rename.

    Raises
    ------
    OSError
        When the folder is not writable (the temporary file is removed).
    """
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with temporary.open("w", encoding="utf-8") as handle:
            handle.write(text)
            if durable:
                handle.flush()
                os.fsync(handle.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
