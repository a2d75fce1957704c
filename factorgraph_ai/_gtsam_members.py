"""Each factor member's own local problem, cut from the compiled sparse assembly for GTSAM.

GTSAM has one key per latent (one per member of a latent family). A member of a factor
owns a few rows of the whitened residual; its local model is those rows' coefficients on
the keys they touch, its constant (inputs clamped), and its nonlinear parts with their
inputs' local maps. Rows are read straight from the CSR arrays: no factors x latents scan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass
class LocalPart:
    place: np.ndarray  # [d, out] whitened placement of this member's output
    part: object
    family: bool  # fn takes [1, d] arrays (a family part) rather than [d]
    inputs: list  # (E [din, local], e [din]) per input


@dataclass
class Member:
    keys: list  # GTSAM keys, in local column order
    sizes: list
    A: np.ndarray  # [d, local] whitened affine coefficients
    b0: np.ndarray  # [d] whitened constant (inputs clamped)
    parts: list  # LocalPart

    def residual(self, x: np.ndarray) -> np.ndarray:
        from ._nonlinear import call_part

        r = self.A @ x + self.b0
        for p in self.parts:
            inputs = [e_map @ x + e for e_map, e in p.inputs]
            r = r + p.place @ call_part(p.part, 1 if p.family else None, inputs)
        return r

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        from ._nonlinear import input_jacobians, shaped_inputs

        jac = self.A.copy()
        for p in self.parts:
            inputs = shaped_inputs(1 if p.family else None, [e_map @ x + e for e_map, e in p.inputs])
            for (e_map, _), jk in zip(p.inputs, input_jacobians(p.part, inputs)):
                jac = jac + p.place @ jk.reshape(jk.shape[-2:]) @ e_map
        return jac


class _Rows:
    """Row ranges of a CSR matrix as (row, col, value) arrays, without scipy's slicing overhead."""

    def __init__(self, matrix: sp.csr_matrix):
        matrix = matrix.tocsr()
        self.indptr, self.indices, self.data = matrix.indptr, matrix.indices, matrix.data

    def get(self, r0: int, r1: int):
        lo, hi = self.indptr[r0], self.indptr[r1]
        rows = np.repeat(np.arange(r1 - r0), np.diff(self.indptr[r0 : r1 + 1]))
        return rows, self.indices[lo:hi], self.data[lo:hi]


class MemberCutter:
    """Cuts Member models out of a compiled FreeEnergy for one data row ``w``."""

    def __init__(self, fe, w: np.ndarray):
        asm, lay = fe.assembly, fe.layout
        self.col_key = np.empty(lay.nz, dtype=np.int64)
        self.col_off = np.empty(lay.nz, dtype=np.int64)
        self.key_size: list[int] = []
        for node in lay.latents:
            sl = lay.z_slices[node.name]
            local = np.arange(sl.stop - sl.start)
            self.col_key[sl] = len(self.key_size) + local // node.size
            self.col_off[sl] = local % node.size
            self.key_size += [node.size] * (node.count if node.is_family else 1)
        self.a_rows = _Rows(asm.W @ asm.A)
        self.b0 = asm.W @ (asm.B @ w + asm.c)
        self.terms = [
            (t, _Rows(asm.W @ t.place), [(_Rows(ez), ew @ w + e, d) for ez, ew, e, d in t.inputs])
            for t in asm.nonlinear
        ]
        self.by_factor: dict[str, list] = {}
        for t in self.terms:
            self.by_factor.setdefault(t[0].factor, []).append(t)

    def members(self, factor, rows: slice):
        """One Member per member of ``factor`` (rows: its slice of the stacked residual)."""
        d = factor.dim
        for t in range(factor.members):
            yield self.member(factor.name, rows.start + t * d, d, t)

    def member(self, name: str, r0: int, d: int, t: int) -> Member:
        lr, cols, vals = self.a_rows.get(r0, r0 + d)
        pieces = [
            self._piece(term, place_rows, inputs, r0, d, t)
            for term, place_rows, inputs in self.by_factor.get(name, [])
        ]
        all_cols = np.concatenate([cols] + [c for _, _, ins in pieces for (_, c, _), _ in ins])
        keys = sorted(set(self.col_key[all_cols].tolist()))
        start = np.cumsum([0] + [self.key_size[k] for k in keys])
        offsets = dict(zip(keys, start[:-1].tolist()))

        def local(c):
            return np.array([offsets[k] for k in self.col_key[c].tolist()], dtype=np.int64) + self.col_off[c]

        a = np.zeros((d, start[-1]))
        np.add.at(a, (lr, local(cols)), vals)
        parts = []
        for place, term, ins in pieces:
            maps = []
            for (er, ec, ev), const in ins:
                e_map = np.zeros((const.shape[0], start[-1]))
                np.add.at(e_map, (er, local(ec)), ev)
                maps.append((e_map, const))
            parts.append(LocalPart(place, term.part, term.count is not None, maps))
        return Member(keys, [self.key_size[k] for k in keys], a, self.b0[r0 : r0 + d], parts)

    @staticmethod
    def _piece(term, place_rows, inputs, r0: int, d: int, t: int):
        """This member's placement of one nonlinear part, and its inputs' rows."""
        out = term.part.dim
        prow, pcol, pval = place_rows.get(r0, r0 + d)
        place = np.zeros((d, out))
        place[prow, pcol % out] = pval
        t_in = t if term.count is not None else 0
        ins = [
            (rows.get(t_in * din, (t_in + 1) * din), const[t_in * din : (t_in + 1) * din])
            for rows, const, din in inputs
        ]
        return place, term, ins
