"""Name -> slice maps whose slices are formed when read.

A graph declared node by node has 10^4 nodes and factors, and each slice object a plain dict
of them would keep is tracked by Python's cyclic garbage collector: compile left 60 000 such
objects behind, and the first collection after it walked them all (10 to 20 ms at 10^4
steps), as did every full collection after. These maps hold a dict of name -> position (str
and int, which the collector skips) and a list of boundaries, and behave as the dicts they
replace (``m[name]``, ``name in m``, ``list(m)``, ``m.items()``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


class Ranges(Mapping):
    """Consecutive ranges: the i-th name owns ``slice(bounds[i], bounds[i + 1])``."""

    def __init__(self, index: dict, bounds: list):
        self._index = index  # name -> position
        self._bounds = bounds  # [len(index) + 1] first entries, then the total

    def __getitem__(self, name) -> slice:
        i = self._index[name]
        return slice(self._bounds[i], self._bounds[i + 1])

    def start(self, name) -> int:
        return self._bounds[self._index[name]]

    @property
    def names(self) -> dict:
        """name -> position (read it, do not change it): membership tests at C speed, where
        ``name in ranges`` goes through Mapping's Python-level __contains__."""
        return self._index

    @property
    def total(self) -> int:
        """The end of the last range (the packed width)."""
        return self._bounds[-1]

    def __contains__(self, name) -> bool:
        return name in self._index

    def items(self):  # type: ignore[override]
        """(name, slice) in order, without a lookup per name (what unpacking 10^4 nodes reads)."""
        bounds = self._bounds
        return zip(self._index, map(slice, bounds, bounds[1:]))

    def slice_list(self) -> list:
        """Every range's slice, in order (formed in C: 10^4 nodes are unpacked per call)."""
        bounds = self._bounds
        return list(map(slice, bounds, bounds[1:]))

    def __iter__(self):
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)


class SlotRanges(Mapping):
    """``(node name, order) -> slice`` of every single node's slots (see Layout.slot_slices): a
    latent's order k is ``dim`` entries from ``start + k * dim``; an input has order 0 only."""

    def __init__(self, ranges: tuple, nodes: dict):
        self._ranges = ranges  # (z Ranges, w Ranges)
        self._nodes = nodes  # name -> Node or Family

    def __getitem__(self, slot) -> slice:
        name, k = slot
        node = self._nodes.get(name)
        z, w = self._ranges
        if node is None or node.is_family:
            raise KeyError(slot)
        orders = node.orders if name in z else 1
        if not isinstance(k, (int, np.integer)) or not 0 <= k < orders:
            raise KeyError(slot)
        start = (z if name in z else w).start(name) + k * node.dim
        return slice(start, start + node.dim)

    def __iter__(self):
        z, _ = self._ranges
        for name, node in self._nodes.items():
            if not node.is_family:
                yield from ((name, k) for k in range(node.orders if name in z else 1))

    def __len__(self) -> int:
        return sum(1 for _ in self)
