"""Packing named beliefs and inputs into flat vectors, with a leading batch axis.

Latents pack into ``z`` (each latent as its orders one after another: mu, mu', mu''),
observed and given inputs into ``w``, both in declaration order.
"""

from __future__ import annotations

import numpy as np

from ._errors import DataError, DimensionError
from ._expr import Expr, order_label


class Layout:
    def __init__(self, graph):
        self.graph_name = graph.name
        self.latents = graph.latents
        self.inputs = graph.inputs
        self.z_slices: dict[str, slice] = {}
        self.slot_slices: dict[tuple[str, int], slice] = {}
        offset = 0
        for node in self.latents:
            self.z_slices[node.name] = slice(offset, offset + node.size)
            for k in range(node.orders):
                self.slot_slices[(node.name, k)] = slice(offset + k * node.dim, offset + (k + 1) * node.dim)
            offset += node.size
        self.nz = offset
        self.w_slices: dict[str, slice] = {}
        offset = 0
        for node in self.inputs:
            self.w_slices[node.name] = slice(offset, offset + node.dim)
            self.slot_slices[(node.name, 0)] = slice(offset, offset + node.dim)
            offset += node.dim
        self.nw = offset
        self.latent_names = [n.name for n in self.latents]
        self.input_names = [n.name for n in self.inputs]

    def is_latent_slot(self, slot) -> bool:
        return slot[0] in self.z_slices

    def slot_label(self, index: int) -> str:
        """Which latent (and order) entry ``index`` of z belongs to, in paper notation."""
        for (name, k), sl in self.slot_slices.items():
            if name in self.z_slices and sl.start <= index < sl.stop:
                return order_label(name, k)
        raise IndexError(index)

    def expr_matrices(self, expr: Expr) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The affine part of expr as (Az [dim, nz], Aw [dim, nw], c [dim])."""
        az = np.zeros((expr.dim, self.nz))
        aw = np.zeros((expr.dim, self.nw))
        for slot, coef in expr.terms.items():
            sl = self.slot_slices[slot]
            if self.is_latent_slot(slot):
                az[:, sl] += coef
            else:
                aw[:, sl] += coef
        return az, aw, expr.const.copy()

    # -- packing ------------------------------------------------------------------------------
    def pack(self, values: dict, which: str) -> tuple[np.ndarray, int | None]:
        """Pack a dict into z or w; returns (array [nz] or [B, nz], batch size or None)."""
        nodes = self.latents if which == "beliefs" else self.inputs
        width = self.nz if which == "beliefs" else self.nw
        what = "beliefs" if which == "beliefs" else "data"
        if not isinstance(values, dict):
            raise DataError(f"{what} must be a dict from node name to array, got {type(values).__name__}")
        names = {n.name for n in nodes}
        missing = [n.name for n in nodes if n.name not in values]
        extra = [k for k in values if k not in names]
        if missing:
            raise DataError(
                f"{what} for graph '{self.graph_name}' miss {', '.join(repr(m) for m in missing)}; "
                f"expected keys: {', '.join(repr(n) for n in names) or 'none'}"
            )
        if extra:
            kinds = "latents" if which == "beliefs" else "observed or given inputs"
            raise DataError(
                f"{what} for graph '{self.graph_name}' have unknown key(s) "
                f"{', '.join(repr(e) for e in extra)}; "
                f"its {kinds} are: {', '.join(repr(n) for n in names) or 'none'}"
            )
        arrays = []
        batch = None
        for node in nodes:
            arr = np.asarray(values[node.name], dtype=float)
            if arr.ndim == 0 and node.size == 1:
                arr = arr.reshape(1)
            if arr.ndim not in (1, 2) or arr.shape[-1] != node.size:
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
        slices = self.z_slices if which == "beliefs" else self.w_slices
        return {name: z[..., sl].copy() for name, sl in slices.items()}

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
                value = np.asarray(rate[node.name], dtype=float)
                if value.ndim == 0:
                    value = np.full(node.size, float(value))
                elif value.shape == (node.dim,):
                    value = np.tile(value, node.orders)
                elif value.shape != (node.size,):
                    raise DimensionError(
                        f"rate['{node.name}'] has shape {value.shape}; give a scalar, {node.dim} values "
                        f"(one per component) or {node.size} (per component and order)"
                    )
                out[self.z_slices[node.name]] = value
        else:
            value = np.asarray(rate, dtype=float)
            if value.ndim != 0:
                raise DimensionError("rate must be a scalar or a dict of per-latent rates")
            out[:] = float(value)
        if not np.all(np.isfinite(out)) or np.any(out < 0):
            raise DataError("rates must be finite and non-negative")
        return out

    def motion_matrix(self) -> np.ndarray:
        """D: shifts each latent's generalised orders up by one (D mu = mu', D mu' = mu'', ...)."""
        d = np.zeros((self.nz, self.nz))
        for node in self.latents:
            for k in range(node.orders - 1):
                lo = self.slot_slices[(node.name, k)]
                hi = self.slot_slices[(node.name, k + 1)]
                d[lo, hi] = np.eye(node.dim)
        return d
