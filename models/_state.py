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


def _encode(value: Any, owners: list[np.ndarray]) -> Any:
    if isinstance(value, np.ndarray):
        return _locate(value, owners) or value
    if isinstance(value, list):
        return [_encode(v, owners) for v in value]
    if isinstance(value, tuple) and type(value) is tuple:
        return tuple(_encode(v, owners) for v in value)
    if isinstance(value, dict) and type(value) is dict:
        return {k: _encode(v, owners) for k, v in value.items()}
    return value


def _decode(value: Any, owners: list[np.ndarray]) -> Any:
    if isinstance(value, _View):
        owner = owners[value.owner]
        view = np.ndarray(value.shape, owner.dtype, buffer=owner, offset=value.offset, strides=value.strides)
        view.flags.writeable = value.writeable
        return view
    if isinstance(value, list):
        return [_decode(v, owners) for v in value]
    if isinstance(value, tuple) and type(value) is tuple:
        return tuple(_decode(v, owners) for v in value)
    if isinstance(value, dict) and type(value) is dict:
        return {k: _decode(v, owners) for k, v in value.items()}
    return value


class ViewState:
    """Mixin: pickling and copying that rebuild views of :meth:`_view_owners` on the copy."""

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
