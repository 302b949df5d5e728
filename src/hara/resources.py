"""How much memory this machine has, for refusing a request before allocating what it cannot hold."""

from __future__ import annotations

import os

from hara.errors import HaraInputError


def physical_memory_bytes() -> int | None:
    """The machine's physical memory in bytes; None where the system does not say."""
    try:
        pages, page_size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None
    return int(pages * page_size) if pages > 0 and page_size > 0 else None


def check_memory(need_bytes: float, *, what: str, advice: str) -> None:
    """Refuse a request that would need more than the machine's physical memory.

    Parameters
    ----------
    need_bytes : float
        What the request would allocate, bytes.
    what : str
        The request, starting the message: "s.h5: 6e10 samples at 1e+09 Hz".
    advice : str
        How to ask for less: "choose a lower --rate".

    Raises
    ------
    HaraInputError
        ``"<what> would need 447 GiB of memory; this machine has 8.0 GiB. <advice>."``
    """
    total = physical_memory_bytes()
    if total is not None and need_bytes > total:
        raise HaraInputError(f"{what} would need {format_bytes(need_bytes)} of memory; this machine has "
                             f"{format_bytes(total)}. {advice[:1].upper()}{advice[1:]}.")


def format_bytes(count: float) -> str:
    """``1536`` -> ``'1.5 KiB'``; binary units up to PiB."""
    units = ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    value, index = float(count), 0
    while abs(value) >= 1024 and index < len(units) - 1:
        value, index = value / 1024, index + 1
    return f"{value:.0f} bytes" if index == 0 else f"{value:.1f} {units[index]}"
