"""Controllers as values: copy, deepcopy and pickle that keep the views of the tick's buffers.

A running controller reads and writes its beliefs through numpy views of a few buffers (the
fused tick's three rows, see models/_tick.py), kept in lists for speed. ``copy.deepcopy`` and
pickle copy each view as an array of its own, so a copy's views would no longer see its
buffers: its next action would be computed from stale numbers. :class:`ViewState` stores each
such view as (owner, byte offset, shape, strides) instead and rebuilds it on the copy's own
buffers, so a copy, a deep copy and a pickle round trip all give the next action the
original gives. ``copy.copy`` is a deep copy too: two controllers sharing buffers would step
each other's beliefs.
"""

from __future__ import annotations

import copy
import pickle
import types
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["ViewState"]


@dataclass(frozen=True)
class _View:
    """Where a view sat in its owner: enough to rebuild it on the copy's owner."""

    owner: int
    offset: int
    shape: tuple[int, ...]
    strides: tuple[int, ...]
    writeable: bool


def _address(arr: np.ndarray) -> int:
    return int(arr.__array_interface__["data"][0])


def _locate(arr: np.ndarray, owners: list[np.ndarray]) -> _View | None:
    """The owner ``arr`` is a view into (same dtype, memory inside it), or None."""
    start = _address(arr)
    for k, owner in enumerate(owners):
        if arr is owner or arr.dtype != owner.dtype:
            continue
        base = _address(owner)
        if base <= start < base + max(owner.nbytes, 1) and np.shares_memory(arr, owner):
            return _View(k, start - base, arr.shape, arr.strides, arr.flags.writeable)
    return None


def _rebuild(value: Any, leaf: Callable[[Any], Any]) -> Any:
    """``value`` with ``leaf`` applied to everything that is not a list, a plain tuple or a
    plain dict; those are rebuilt around their items (the one walk encode and decode share)."""
    if isinstance(value, list):
        return [_rebuild(v, leaf) for v in value]
    if isinstance(value, tuple) and type(value) is tuple:
        return tuple(_rebuild(v, leaf) for v in value)
    if isinstance(value, dict) and type(value) is dict:
        return {k: _rebuild(v, leaf) for k, v in value.items()}
    return leaf(value)


def _encode(value: Any, owners: list[np.ndarray]) -> Any:
    """Every array inside ``value`` that is a view into one of ``owners``, as a :class:`_View`."""
    return _rebuild(value, lambda v: (_locate(v, owners) or v) if isinstance(v, np.ndarray) else v)


def _decode(value: Any, owners: list[np.ndarray]) -> Any:
    """:func:`_encode` undone: each :class:`_View` a view into its owner again."""
    return _rebuild(value, lambda v: _view_in(v, owners) if isinstance(v, _View) else v)


def _view_in(where: _View, owners: list[np.ndarray]) -> np.ndarray:
    owner = owners[where.owner]
    view = np.ndarray(where.shape, owner.dtype, buffer=owner, offset=where.offset, strides=where.strides)
    view.flags.writeable = where.writeable
    return view


def _local_function(value: Any, path: str, depth: int, seen: set[int]) -> tuple[str, str] | None:
    """(where, name) of a function pickle cannot store (a lambda or a local function) inside
    ``value``, looked for through containers and objects' attributes ``depth`` levels deep."""
    if id(value) in seen or depth < 0:
        return None
    seen.add(id(value))
    if isinstance(value, types.FunctionType):
        return (path, value.__qualname__) if "<" in value.__qualname__ else None
    if isinstance(value, dict):
        items: Any = value.items()
    elif isinstance(value, (list, tuple)):
        items = enumerate(value)
    elif hasattr(value, "__dict__") and not isinstance(value, (type, types.ModuleType, np.ndarray)):
        items = vars(value).items()
    else:
        return None
    for key, item in items:
        found = _local_function(item, f"{path}.{key}" if path else str(key), depth - 1, seen)
        if found:
            return found
    return None


def _refuse_local_functions(obj: Any) -> None:
    found = _local_function(vars(obj), "", 4, set())
    if found:
        raise pickle.PicklingError(
            f"{type(obj).__name__} cannot be pickled: its {found[0]} is the function {found[1]!r}, "
            "which pickle cannot store (a lambda or a local function); define it at module level "
            "to pickle the controller (copy.deepcopy works as it is)"
        )


def _blank(cls: type) -> Any:
    """An instance of ``cls`` without its ``__new__`` or ``__init__`` (the state comes next);
    a class whose ``__new__`` takes arguments (GraphController) copies too."""
    return object.__new__(cls)


class ViewState:
    """Mixin: pickling and copying that rebuild views of :meth:`_view_owners` on the copy."""

    def __reduce_ex__(self, protocol: Any) -> tuple:  # pickle (copy and deepcopy have their own)
        _refuse_local_functions(self)
        return (_blank, (type(self),), self.__getstate__())

    def __deepcopy__(self, memo: dict) -> Any:
        twin = _blank(type(self))
        memo[id(self)] = twin
        twin.__setstate__(copy.deepcopy(self.__getstate__(), memo))
        return twin

    def _view_owners(self) -> list[np.ndarray]:
        """The arrays whose views this object keeps (e.g. the tick's buffers); none by default."""
        return []

    def __getstate__(self) -> dict:
        owners = [o for o in self._view_owners() if isinstance(o, np.ndarray) and o.flags.c_contiguous]
        return {k: _encode(v, owners) for k, v in self.__dict__.items()}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)  # the owners (and any nested ViewState) are whole by now
        owners = [o for o in self._view_owners() if isinstance(o, np.ndarray) and o.flags.c_contiguous]
        for key, value in state.items():
            self.__dict__[key] = _decode(value, owners)

    def __copy__(self) -> Any:
        return copy.deepcopy(self)
