"""Compiled kernels: numba's ``njit`` with one policy, and the NumPy reference when it cannot compile.

Every compiled kernel of hara is a plain Python function decorated with :func:`kernel`. It is
compiled on its first call with ``nogil=True`` (so the live loop's threads run kernels in
parallel) and ``cache=True`` (the machine code is kept in ``__pycache__``, so a started
``hara live`` does not stall on compilation after the first run on a machine).

Each kernel has a NumPy reference elsewhere in hara (the readable definition that tests
compare it against). :func:`compiled_or_reference` calls the kernel; when numba is missing,
the kernel fails to compile on this machine, or ``HARA_COMPILED=0`` is set, it warns once
(naming the kernel and the cause) and runs the reference instead, never a traceback.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

try:  # numba is a dependency; a machine where it does not import still runs the reference path
    import numba
    from numba.core.errors import NumbaError
except ImportError:  # pragma: no cover - exercised by the fallback test through HARA_COMPILED
    numba = None  # type: ignore[assignment]
    NumbaError = RuntimeError  # type: ignore[misc,assignment]

#: Set to 0 to run every kernel's NumPy reference instead (the fallback path; for tests and comparisons).
ENVIRONMENT_VARIABLE = "HARA_COMPILED"

Result = TypeVar("Result")
_ANSI_CODES = re.compile(r"\x1b\[[0-9;]*m")
_failed: dict[str, str] = {}


class CompileWarning(UserWarning):
    """A compiled kernel could not be used on this machine; hara runs its NumPy reference."""


def enabled() -> bool:
    """Whether compiled kernels are used (numba imports and ``HARA_COMPILED`` is not 0)."""
    return numba is not None and os.environ.get(ENVIRONMENT_VARIABLE, "1").strip() not in ("0", "false", "no")


def kernel(function: Callable[..., Any]) -> Any:
    """``function`` compiled lazily by numba (nopython, ``nogil``, ``cache``, fastmath off: the
    arithmetic is IEEE, so a kernel may match its reference bit for bit); ``function`` itself
    without numba."""
    if numba is None:  # pragma: no cover
        return function
    return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(function)


def failed_kernels() -> dict[str, str]:
    """The kernels that failed to compile in this process, with their causes."""
    return dict(_failed)


def compiled_or_reference(name: str, compiled: Callable[[], Result], reference: Callable[[], Result]) -> Result:
    """``compiled()``, or ``reference()`` when kernels are off or ``name`` failed to compile (warned once).

    Parameters
    ----------
    name : str
        The kernel's name in the warning.
    compiled, reference : callable
        Zero-argument calls of the compiled kernel and of its NumPy reference.
    """
    if not enabled():
        return reference()
    if name in _failed:
        return reference()
    try:
        return compiled()
    except NumbaError as error:
        cause = " ".join(_ANSI_CODES.sub("", str(error)).split())[:300]  # numba colours its messages
        _failed[name] = cause
        warnings.warn(f"hara: the compiled kernel {name!r} does not compile on this machine ({cause}); "
                      "using the NumPy reference path (slower, same results).", CompileWarning, stacklevel=2)
        return reference()
