"""Numbers from the user: one conversion that names the input instead of failing in numpy.

``np.asarray(value, dtype=float)`` turns a complex array into its real part with only a
warning, and fails on strings, ``None`` or ragged lists with messages that name no input.
Every number the toolkit takes (data, beliefs, noises, rates, coefficients) comes through
:func:`float_array`, which raises a DataError naming the input instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._errors import DataError

_NUMERIC_KINDS = "fiu"  # float, signed and unsigned integer (a truth value is not a number here)


def float_array(value: Any, what: str) -> np.ndarray:
    """``value`` as a float array, or a DataError naming ``what`` and what is wrong with it."""
    if value is None:
        raise DataError(f"{what} is None; give a number or an array of numbers")
    if isinstance(value, (str, bytes)):
        raise DataError(f"{what} is the text {value!r}; give a number or an array of numbers")
    if _holds_truth_value(value):  # numpy would read [1.0, True] as [1.0, 1.0] without a word
        raise DataError(f"{what} holds True/False; give numbers (1.0 and 0.0 if that is meant)")
    try:
        arr = np.asarray(value)
    except ValueError:  # numpy refuses ragged nested lists
        raise DataError(
            f"{what} is a ragged list (its rows differ in length); give a rectangular array"
        ) from None
    except OverflowError:  # a Python int beyond every numpy integer, inside a list
        raise DataError(f"{what} holds a number beyond the float64 range (about 1.8e308)") from None
    if arr.dtype.kind in _NUMERIC_KINDS:
        return arr.astype(float, copy=False)
    if arr.dtype.kind == "b":
        raise DataError(f"{what} is an array of True/False; give numbers (mask.astype(float) if meant)")
    if arr.dtype.kind == "c":
        raise DataError(f"{what} is complex; the toolkit works with real numbers (take .real if meant)")
    if arr.dtype.kind == "O":
        try:
            return arr.astype(float)
        except OverflowError:  # e.g. 10**400, a Python int no float64 holds
            raise DataError(f"{what} holds a number beyond the float64 range (about 1.8e308)") from None
        except (TypeError, ValueError):
            kinds = sorted({type(v).__name__ for v in arr.ravel()})
            raise DataError(f"{what} holds entries of type {', '.join(kinds)}; give numbers only") from None
    raise DataError(f"{what} has dtype {arr.dtype}; give numbers, not text or dates")


def _holds_truth_value(value: Any) -> bool:
    """A Python or numpy bool, or one inside nested lists and tuples (arrays are read by dtype)."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_holds_truth_value(v) for v in value)
    return False


def finite_array(value: Any, what: str) -> np.ndarray:
    """:func:`float_array`, also refusing NaN and inf (naming ``what``), and never a view of the
    caller's array: declared constants (means, targets, matrices) are values, so refilling the
    buffer they came from changes no factor."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value.copy()  # the common case: one copy, none of float_array's type checks
    else:
        arr = float_array(value, what)
        if isinstance(value, np.ndarray) and np.may_share_memory(arr, value):
            arr = arr.copy()
    if not np.isfinite(arr).all():
        raise DataError(f"{what} contains NaN or inf; give finite numbers")
    return arr
