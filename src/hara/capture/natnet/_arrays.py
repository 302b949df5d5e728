"""Checks for the array fields of the message dataclasses, and an equality that understands arrays."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara.errors import HaraInputError


def as_array(value: Any, dtype: type | np.dtype, tail: tuple[int, ...], owner: str, name: str) -> NDArray[Any]:
    """``value`` as an array of ``dtype`` and shape ``(N, *tail)``; the array itself when it already is one."""
    if type(value) is np.ndarray and value.dtype == dtype and value.shape[1:] == tail and value.ndim == len(tail) + 1:
        return value
    try:
        array = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError, OverflowError) as error:
        raise HaraInputError(
            f"The '{name}' of a {owner} must be numbers of type {np.dtype(dtype)}. Got {value!r}."
        ) from error
    if array.ndim == 1 and len(tail) == 1 and array.size == 0:
        array = array.reshape(0, *tail)
    if array.ndim != len(tail) + 1 or array.shape[1:] != tail:
        shape = ", ".join(["N", *map(str, tail)])
        raise HaraInputError(f"The '{name}' of a {owner} must have shape ({shape}). Got shape {array.shape} instead.")
    return array


def as_vector(value: Any, size: int, owner: str, name: str) -> NDArray[np.float32]:
    """``value`` as a float32 array of shape ``(size,)``."""
    try:
        array = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError) as error:
        raise HaraInputError(f"The '{name}' of a {owner} must be {size} numbers. Got {value!r}.") from error
    if array.shape != (size,):
        raise HaraInputError(f"The '{name}' of a {owner} must be {size} numbers. Got shape {array.shape} instead.")
    return array


def check_same_length(owner: str, **arrays: NDArray[Any]) -> int:
    lengths = {name: len(array) for name, array in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise HaraInputError(f"The arrays of a {owner} must have one length. Got lengths {lengths} instead.")
    return next(iter(lengths.values()), 0)


def _values_equal(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a_array, b_array = np.asarray(a), np.asarray(b)
        if a_array.shape != b_array.shape or a_array.dtype != b_array.dtype:
            return False
        return bool(np.array_equal(a_array, b_array, equal_nan=a_array.dtype.kind in "fc"))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True  # NaN == NaN: the same value sent twice is the same message
    return a == b


def dataclass_equal(self: Any, other: Any) -> bool:
    """Field-by-field equality where arrays compare by shape, dtype and values (NaN equal to NaN)."""
    if type(self) is not type(other):
        return NotImplemented
    return all(
        _values_equal(getattr(self, field.name), getattr(other, field.name)) for field in dataclasses.fields(self)
    )
