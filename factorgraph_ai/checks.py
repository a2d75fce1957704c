"""The one validation layer for numbers a user gives: the API, ``--set``, ``--config``, specs, flags.

Every number that reaches a run passes one of these, which name the input and its allowed
range instead of failing later in numpy, Optuna or a loop that never ends:

- :func:`number`: a real number, finite, representable in float64 (``1`` followed by 400 zeros
  is refused, not an OverflowError), within ``[low, high]`` (open ends where asked);
- :func:`count`: a whole number (a count, a seed) within its range; ``True`` is not a count;
- :func:`numbers`: every number inside a nested value (a ``--set`` list, a TOML table);
- :func:`truth`: a real ``True`` / ``False`` (``"no"`` is not False, ``"yes"`` is not True);
- :func:`agrees`: a setting that must equal the plant's (the controller's ``dt``);
- :func:`within_budget`: an up-front size estimate against a stated budget, refused unless
  the user confirms (``--yes``), naming the estimate;
- :func:`number_flag`, :func:`count_flag`: the same as argparse types, naming the flag.

Each raises ``error`` (a :class:`DataError` unless the caller's own error class is given,
e.g. a spec's), so the message reaches the user in the caller's terms.
"""

from __future__ import annotations

import argparse
import math
import numbers as _abc
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ._errors import DataError, ModelError

__all__ = [
    "number",
    "count",
    "numbers",
    "truth",
    "agrees",
    "within_budget",
    "number_flag",
    "count_flag",
    "BudgetError",
    "FLOAT_MAX",
]

#: the largest finite float64; a number beyond it cannot be computed with
FLOAT_MAX = float(np.finfo(np.float64).max)


class BudgetError(ModelError):
    """A run whose size estimate is over the stated budget, and the user did not confirm it."""


def _range_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    if low is None and high is None:
        return "any finite number"
    if high is None:
        return f"{'>' if low_open else '>='} {low:g}"
    if low is None:
        return f"{'<' if high_open else '<='} {high:g}"
    return f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def _as_float(value: Any, name: str, allowed: str, error: type[Exception]) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise error(f"{name} is {value!r}, a truth value; give a number ({allowed})")
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if not isinstance(value, _abc.Real):
        raise error(f"{name} is {value!r} ({type(value).__name__}); give a number ({allowed})")
    try:
        result = float(value)
    except OverflowError:
        raise error(
            f"{name} is a {len(str(abs(value)))}-digit number, beyond float64 "
            f"(at most {FLOAT_MAX:.3g}); give a number {allowed}"
        ) from None
    if not math.isfinite(result):
        raise error(f"{name} is {result}; give a finite number ({allowed})")
    return result


def number(
    value: Any,
    name: str,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    error: type[Exception] = DataError,
) -> float:
    """``value`` as a finite float within the range, or ``error`` naming ``name`` and the range."""
    allowed = _range_text(low, high, low_open, high_open)
    result = _as_float(value, name, allowed, error)
    below = low is not None and (result <= low if low_open else result < low)
    above = high is not None and (result >= high if high_open else result > high)
    if below or above:
        raise error(f"{name} is {result:g}; it must be {allowed}")
    return result


def count(
    value: Any, name: str, low: int = 1, high: int | None = None, *, error: type[Exception] = DataError
) -> int:
    """``value`` as a whole number within ``[low, high]``; 3.0 is taken as 3, 2.5 and True are not."""
    must = f"a whole number >= {low}" if high is None else f"between {low} and {high} (a whole number)"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, _abc.Real):
        raise error(f"{name} takes a whole number, not {value!r}; it must be {must}")
    if isinstance(value, _abc.Integral):
        result = int(value)
    else:
        as_float = _as_float(value, name, must, error)
        if not as_float.is_integer():
            raise error(f"{name} takes a whole number, not {as_float:g}; it must be {must}")
        result = int(as_float)
    if result < low or (high is not None and result > high):
        shown = str(result) if len(str(result)) < 30 else f"a {len(str(abs(result)))}-digit number"
        raise error(f"{name} must be {must}, not {shown}")
    return result


def numbers(value: Any, name: str, *, error: type[Exception] = DataError) -> Any:
    """Check every number inside ``value`` (nested lists and tables) is finite and fits float64;
    returns ``value`` unchanged (text and truth values are left to the setting's own check)."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            numbers(item, f"{name}.{key}", error=error)
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            numbers(item, f"{name}[{i}]", error=error)
    elif isinstance(value, _abc.Real) and not isinstance(value, (bool, np.bool_)):
        _as_float(value, name, "a finite number", error)
    return value


def truth(value: Any, name: str, *, error: type[Exception] = DataError) -> bool:
    """A real True or False; text such as "no" or "yes" is refused rather than read by truthiness."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise error(f"{name} is {value!r}; give true or false")


def agrees(
    value: Any, name: str, expected: float, owner: str, *, error: type[Exception] = DataError
) -> float:
    """A setting that must equal its plant's (``dt``): refused when it differs, naming both."""
    given = number(value, name, 0.0, low_open=True, error=error)
    if not math.isclose(given, expected, rel_tol=1e-9, abs_tol=0.0):
        raise error(
            f"{name} = {given:g} differs from {owner}'s {expected:g}: the controller would integrate at "
            f"another rate than the plant steps; leave {name} out (it takes {owner}'s)"
        )
    return given


def within_budget(
    estimate: float, budget: float, what: str, *, confirmed: bool = False, how: str = "pass --yes"
) -> None:
    """Refuse a run whose ``estimate`` (in the unit ``what`` names) is over ``budget``, unless
    ``confirmed``; the message gives both numbers and how to confirm."""
    if estimate > budget and not confirmed:
        raise BudgetError(
            f"this run needs about {estimate:.3g} {what}, over the budget of {budget:.3g}; "
            f"reduce it, or {how} to run it anyway"
        )


def _flag_type(check: Callable[[str], Any]) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        try:
            return check(text)
        except DataError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def _parse_number(text: str, flag: str) -> float:
    try:
        return float(text) if not text.strip().lstrip("+-").isdigit() else int(text)
    except ValueError:
        raise DataError(f"{flag} takes a number, not {text!r}") from None


def number_flag(
    flag: str,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> Any:
    """An argparse type: a finite number within the range, the error naming ``flag``."""

    def check(text: str) -> float:
        value = _parse_number(text, flag)
        return number(value, flag, low, high, low_open=low_open, high_open=high_open)

    return _flag_type(check)


def count_flag(flag: str, low: int = 1, high: int | None = None) -> Any:
    """An argparse type: a whole number within ``[low, high]``, the error naming ``flag``."""

    def check(text: str) -> int:
        try:
            value = int(text.strip())
        except ValueError:  # also past Python's 4300-digit limit of int("...")
            raise DataError(f"{flag} takes a whole number, not {text[:40]!r}") from None
        return count(value, flag, low, high)

    return _flag_type(check)
