"""Packing named beliefs and inputs into flat vectors, with a leading batch axis.

Latents pack into ``z`` (each latent as its orders one after another: mu, mu', mu''),
observed and given inputs into ``w``, both in declaration order. A family packs its
members one after another (member-major), so ``x`` of count N and dim d is N*d entries
and its data array ``[N, d]`` (or ``[B, N, d]``) is a reshape, not a copy.
"""

from __future__ import annotations

from operator import attrgetter

import numpy as np
import scipy.sparse as sp

from ._errors import DataError, DimensionError
from ._expr import order_label
from ._ranges import Ranges, SlotRanges
from .values import float_array

_F64 = np.dtype(np.float64)
_DTYPE, _NDIM, _IS_FAMILY = attrgetter("dtype"), attrgetter("ndim"), attrgetter("is_family")


class Layout:
    def __init__(self, graph):
        self.graph_name = graph.name
        self.latents = graph.latents
        self.inputs = graph.inputs
        self.nodes = dict(graph.nodes)
        self._starts: dict[str, int] = {}  # node name -> its first entry of z or w
        self._name_sets: dict[str, frozenset] = {}  # which -> the names pack expects (see _names)
        self.z_slices = self._place(self.latents, latent=True)
        self.w_slices = self._place(self.inputs, latent=False)
        self.nz, self.nw = self.z_slices.total, self.w_slices.total
        # (node name, order) -> slice, single nodes only
        self.slot_slices = SlotRanges((self.z_slices, self.w_slices), self.nodes)
        self.latent_names = [n.name for n in self.latents]
        self._vector_sizes: dict[bool, list] = {}  # see _sizes
        self._single_latents: tuple | None = None  # see single_latents

    def starts(self, names: list) -> np.ndarray:
        """The first entry of z (latents) or w (inputs) of each named node, as one int array:
        the column starts of a stacked block of single-node factors (see _assemble)."""
        return np.fromiter(map(self._starts.__getitem__, names), dtype=np.int64, count=len(names))

    def _place(self, nodes: list, latent: bool) -> Ranges:
        """The ranges of ``nodes`` one after another (a latent with all its orders, an input
        with order 0; a family member-major)."""
        index, bounds, offset, starts = {}, [0], 0, self._starts
        for i, node in enumerate(nodes):
            name = node.name
            index[name] = i
            starts[name] = offset
            offset += node.dim * (node.orders if latent else 1) * (node.count if node.is_family else 1)
            bounds.append(offset)
        return Ranges(index, bounds)

    def single_latents(self) -> tuple[dict, list]:
        """({block size: (names, first entries [K])} of the single latents, in declaration
        order; the family latents), formed once: the sparse marginals and their block pattern
        read them, and a graph declared node by node has 10^4 single latents."""
        if self._single_latents is None:
            names: dict[int, list] = {}
            families = []
            for node in self.latents:
                if node.is_family:
                    families.append(node)
                else:
                    names.setdefault(node.dim * node.orders, []).append(node.name)
            singles = {size: (group, self.starts(group)) for size, group in names.items()}
            self._single_latents = (singles, families)
        return self._single_latents

    def is_latent_slot(self, slot) -> bool:
        return slot[0] in self.z_slices.names

    def slot_start(self, slot) -> int:
        """The first entry of z (latent slot) or w (input slot) of a single node's ``slot``."""
        name, k = slot
        return self._starts[name] + k * self.nodes[name].dim

    def slot_columns(self, slot, index) -> np.ndarray:
        """Entries of z (latent slot) or w (input slot) of ``slot`` for each member in ``index``.

        Returns [len(index), dim], or [1, dim] for a single node (``index`` None)."""
        name, k = slot
        node = self.nodes[name]
        base = self._starts[name] + k * node.dim + np.arange(node.dim)
        if index is None:
            return base[None, :]
        return (np.asarray(index) * node.size)[:, None] + base

    def slot_label(self, index: int) -> str:
        """Which latent (and order) entry ``index`` of z belongs to, in paper notation: x, x', x[3]."""
        for name, sl in self.z_slices.items():
            if sl.start <= index < sl.stop:
                node = self.nodes[name]
                member, within = divmod(index - sl.start, node.size)
                label = node.member_name(member) if node.is_family else name
                return order_label(label, within // node.dim)
        raise IndexError(index)

    # -- packing ------------------------------------------------------------------------------
    def pack(self, values: dict, which: str) -> tuple[np.ndarray, int | None]:
        """Pack a dict into z or w; returns (array [nz] or [B, nz], batch size or None)."""
        nodes = self.latents if which == "beliefs" else self.inputs
        width = self.nz if which == "beliefs" else self.nw
        what = "beliefs" if which == "beliefs" else "data"
        if not isinstance(values, dict):
            raise DataError(f"{what} must be a dict from node name to array, got {type(values).__name__}")
        if values.keys() != self._names(which, nodes):  # one set comparison in C when the keys are right
            self._refuse_keys(values, nodes, what, which)
        arrays = self._single_vectors(values, which, nodes)
        if arrays is not None:  # every entry a float vector of its node's length, as read below
            packed = np.concatenate(arrays) if arrays else np.zeros(width)
            if not np.all(np.isfinite(packed)):
                raise DataError(self.describe_nonfinite(packed, which))
            return packed, None
        arrays = []
        batch = None
        for node in nodes:
            arr = values[node.name]
            if type(arr) is np.ndarray and arr.dtype is _F64 and arr.ndim == 1 and not node.is_family:
                if arr.shape[0] == node.size:  # a float vector of the right length: what float_array
                    arrays.append(arr)  # would return (concatenate copies it; finiteness below)
                    continue
            arr = float_array(arr, f"{what}['{node.name}']")
            if node.is_family:
                arr = _flatten_family(arr, node, what)
            elif arr.ndim == 0 and node.size == 1:
                arr = arr.reshape(1)
            if not node.is_family and (arr.ndim not in (1, 2) or arr.shape[-1] != node.size):
                shape = f"[{node.size}] or [B, {node.size}]"
                hint = (
                    f" (dim {node.dim} times {node.orders} orders, orders stacked: mu, mu', ...)"
                    if node.orders > 1
                    else ""
                )
                raise DimensionError(f"{what}['{node.name}'] has shape {arr.shape}; expected {shape}{hint}")
            if arr.ndim == 2:
                if batch is not None and arr.shape[0] != batch:
                    raise DimensionError(
                        f"{what}['{node.name}'] has batch size {arr.shape[0]}, other entries have {batch}"
                    )
                batch = arr.shape[0]
            arrays.append(arr)
        if batch is None:
            packed = np.concatenate(arrays) if arrays else np.zeros(width)
        else:
            packed = np.concatenate([np.broadcast_to(a, (batch, a.shape[-1])) for a in arrays], axis=-1)
        if not np.all(np.isfinite(packed)):
            raise DataError(self.describe_nonfinite(packed, which))
        return packed, batch

    def _single_vectors(self, values: dict, which: str, nodes: list) -> list | None:
        """The entries of ``values`` in the nodes' order when every one is a float64 vector of
        its single node's length (checked with a few C-level passes over 10^4 entries, not a
        loop body per node); None otherwise, and pack's per-node loop checks and converts."""
        sizes = self._sizes(which == "beliefs")
        if not sizes:
            return None
        slices = self.z_slices if which == "beliefs" else self.w_slices
        arrays = list(map(values.__getitem__, slices.names))  # the nodes' order, looked up in C
        if set(map(type, arrays)) != {np.ndarray} or set(map(_DTYPE, arrays)) != {_F64}:
            return None
        return arrays if set(map(_NDIM, arrays)) == {1} and list(map(len, arrays)) == sizes else None

    def _sizes(self, latent: bool) -> list:
        """Each latent's (or input's) packed length when none is a family, else []: what the
        C-level paths of pack and unpack need, formed on their first call."""
        sizes = self._vector_sizes.get(latent)
        if sizes is None:
            nodes = self.latents if latent else self.inputs
            single = not any(map(_IS_FAMILY, nodes))
            sizes = self._vector_sizes[latent] = [n.dim * n.orders for n in nodes] if single else []
        return sizes

    def _names(self, which: str, nodes: list) -> frozenset:
        """The names ``pack`` expects for ``which``, as a set formed once per layout."""
        names = self._name_sets.get(which)
        if names is None:
            names = self._name_sets[which] = frozenset(n.name for n in nodes)
        return names

    def _refuse_keys(self, values: dict, nodes: list, what: str, which: str) -> None:
        """The DataError naming the missing or unknown keys of ``values``."""
        names = {n.name for n in nodes}
        missing = [n.name for n in nodes if n.name not in values]
        extra = [k for k in values if k not in names]
        if missing:
            raise DataError(
                f"{what} for graph '{self.graph_name}' miss {', '.join(repr(m) for m in missing)}; "
                f"expected keys: {', '.join(repr(n) for n in names) or 'none'}"
            )
        kinds = "latents" if which == "beliefs" else "observed or given inputs"
        raise DataError(
            f"{what} for graph '{self.graph_name}' have unknown key(s) "
            f"{', '.join(repr(e) for e in extra)}; "
            f"its {kinds} are: {', '.join(repr(n) for n in names) or 'none'}"
        )

    def describe_nonfinite(self, packed: np.ndarray, which: str) -> str:
        slices = self.z_slices if which == "beliefs" else self.w_slices
        what = "beliefs" if which == "beliefs" else "data"
        bad = ~np.isfinite(packed)
        for name, sl in slices.items():
            cols = bad[..., sl]
            if cols.any():
                if packed.ndim == 2:
                    rows = np.flatnonzero(cols.any(axis=-1))
                    where = f" in batch row{'s' if len(rows) > 1 else ''} {', '.join(map(str, rows[:5]))}"
                    where += " ..." if len(rows) > 5 else ""
                else:
                    where = ""
                return (
                    f"{what}['{name}'] contains NaN or inf{where}; check the sensor or upstream computation"
                )
        return f"{what} contain NaN or inf"

    def unpack(self, z: np.ndarray, which: str = "beliefs") -> dict:
        """Named arrays from packed z or w: [size] per node, [count, size] per family."""
        slices = self.z_slices if which == "beliefs" else self.w_slices
        out = {}
        # unbatched: one copy of z and each node's entries a contiguous view of it (a copy per
        # node cost most of unpacking a graph declared node by node); no caller sees z itself
        private = z.copy() if z.ndim == 1 else None
        sizes = self._sizes(which == "beliefs") if private is not None else []
        if private is not None and sizes and sizes.count(sizes[0]) == len(sizes):
            return dict(zip(slices, private.reshape(len(sizes), sizes[0])))  # one size: [K, size]'s rows
        if private is not None and sizes:  # views zipped in C
            return dict(zip(slices, map(private.__getitem__, slices.slice_list())))
        for name, sl in slices.items():
            node = self.nodes[name]
            part = private[sl] if private is not None else z[..., sl].copy()
            if node.is_family:
                width = node.size if which == "beliefs" else node.dim
                part = part.reshape(z.shape[:-1] + (node.count, width))
            out[name] = part
        return out

    def rate_vector(self, rate) -> np.ndarray:
        """A descent rate per entry of z, from a scalar or a dict of per-latent scalars or vectors."""
        out = np.empty(self.nz)
        if isinstance(rate, dict):
            unknown = [k for k in rate if k not in self.z_slices]
            if unknown:
                raise DataError(f"rate has unknown latent(s) {unknown}; latents: {self.latent_names}")
            missing = [k for k in self.latent_names if k not in rate]
            if missing:
                raise DataError(f"rate misses latent(s) {missing}; give a rate for every latent")
            for node in self.latents:
                value = float_array(rate[node.name], f"rate['{node.name}']")
                if value.ndim == 0:
                    value = np.full(node.size, float(value))
                elif value.shape == (node.dim,):
                    value = np.tile(value, node.orders)
                elif value.shape != (node.size,):
                    raise DimensionError(
                        f"rate['{node.name}'] has shape {value.shape}; give a scalar, {node.dim} values "
                        f"(one per component) or {node.size} (per component and order)"
                    )
                out[self.z_slices[node.name]] = np.tile(value, _count(node))
        else:
            value = float_array(rate, "rate")
            if value.ndim != 0:
                raise DimensionError("rate must be a scalar or a dict of per-latent rates")
            out[:] = float(value)
        bad = ~np.isfinite(out) | (out < 0)
        if np.any(bad):
            names = [n.name for n in self.latents if np.any(bad[self.z_slices[n.name]])]
            raise DataError(
                f"the descent rate of {', '.join(map(repr, names))} must be finite and non-negative, "
                f"got {out[bad][0]!r}"
            )
        return out

    def motion_matrix(self, sparse: bool = False):
        """D: shifts each latent's generalised orders up by one (D mu = mu', D mu' = mu'', ...)."""
        rows, cols = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
        for node in self.latents:
            index = np.arange(node.count) if node.is_family else None
            for k in range(node.orders - 1):
                rows.append(self.slot_columns((node.name, k), index).ravel())
                cols.append(self.slot_columns((node.name, k + 1), index).ravel())
        r, c = np.concatenate(rows), np.concatenate(cols)
        d = sp.csr_matrix((np.ones(r.size), (r, c)), shape=(self.nz, self.nz))
        return d if sparse else d.toarray()


def _count(node) -> int:
    return node.count if node.is_family else 1


def _flatten_family(arr: np.ndarray, node, what: str) -> np.ndarray:
    """[count, width] or [B, count, width] data of a family, flattened to [count*width] or [B, ...]."""
    width = node.size if node.kind == "latent" else node.dim
    if arr.ndim == 1 and node.count * width == arr.shape[0] == node.count and width == 1:
        arr = arr[:, None]
    if arr.ndim not in (2, 3) or arr.shape[-2:] != (node.count, width):
        raise DataError(
            f"{what}['{node.name}'] has shape {arr.shape}, but '{node.name}' is a family of "
            f"{node.count} members of dim {width}: expected [{node.count}, {width}] "
            f"(or [B, {node.count}, {width}] for a batch)"
        )
    return arr.reshape(arr.shape[:-2] + (node.count * width,))
