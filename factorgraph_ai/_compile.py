"""The compiled free energy: every factor stacked into fixed matrices.

With r = A z + B w + c (all factors' residuals stacked) and P the block-diagonal
precision, F = 1/2 r' P r + 1/2 sum ln|Sigma|. For an affine graph A, B, c are
constant, so the gradient, the Hessian and the exact mode are fixed affine maps of
(z, w), built once here. Nonlinear parts add C fn(inputs) to r and are linearised
where needed (Gauss-Newton).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._descent import AffineStep, conditional_mode, descend, descent_step
from ._determinacy import check_determined, undetermined_latents
from ._errors import DataError
from ._layout import Layout


@dataclass
class _NonlinearTerm:
    rows: np.ndarray  # C placed in the stacked residual: [m, out]
    part: object  # NonlinearPart
    inputs: list  # (Ez [d, nz], Ew [d, nw], e [d]) per input


@dataclass(frozen=True)
class GradientMaps:
    """dF/dz = z @ zz.T + w @ zw.T + z0 and dF/dw = z @ wz.T + w @ ww.T + w0 (affine graphs)."""

    zz: np.ndarray
    zw: np.ndarray
    z0: np.ndarray
    wz: np.ndarray
    ww: np.ndarray
    w0: np.ndarray


class FreeEnergy:
    """F(beliefs, data) of a factor graph; numbers in, numbers out, batch axis optional."""

    def __init__(self, graph):
        self.graph = graph
        self.layout = layout = Layout(graph)
        rows_a, rows_b, rows_c, blocks, nonlinear = [], [], [], [], []
        self.terms = []  # (factor, row slice)
        m = 0
        for factor in graph.factors:
            res = factor.residual
            az, aw, c = layout.expr_matrices(res)
            rows_a.append(az)
            rows_b.append(aw)
            rows_c.append(c)
            blocks.append(factor.noise.precision)
            self.terms.append((factor, slice(m, m + factor.dim)))
            for coef, part in res.nonlinear:
                placed = np.zeros((sum(f.dim for f in graph.factors), part.dim))
                placed[m : m + factor.dim] = coef  # already negated: r = target - mean
                nonlinear.append(_NonlinearTerm(placed, part, [layout.expr_matrices(i) for i in part.inputs]))
            m += factor.dim
        self.m = m
        self.A = np.vstack(rows_a) if rows_a else np.zeros((0, layout.nz))
        self.B = np.vstack(rows_b) if rows_b else np.zeros((0, layout.nw))
        self.c = np.concatenate(rows_c) if rows_c else np.zeros(0)
        self.P = _block_diag(blocks, m)
        # contiguous transposes: z @ A.T on a transposed view is several times slower per tick
        self._AT, self._BT = np.ascontiguousarray(self.A.T), np.ascontiguousarray(self.B.T)
        self._term_cache = {}
        self.log_norm = 0.5 * sum(f.noise.logdet_covariance for f in graph.factors)
        self.nonlinear = nonlinear
        self.is_affine = not nonlinear
        self.undetermined = undetermined_latents(self)
        if self.is_affine:
            self.maps = self._maps_of_rows(np.arange(m))
            self.H = self.maps.zz
            if not self.undetermined:
                self.H_inv = np.linalg.inv(self.H)
                self.H_inv = 0.5 * (self.H_inv + self.H_inv.T)
                # mode(w) = w @ mode_w.T + mode_0: fixed once here
                self.mode_w = -self.H_inv @ self.maps.zw
                self.mode_0 = -self.H_inv @ self.maps.z0

    # -- packing -------------------------------------------------------------------------------
    def pack_beliefs(self, beliefs: dict) -> np.ndarray:
        return self.layout.pack(beliefs, "beliefs")

    def pack_data(self, data: dict) -> np.ndarray:
        return self.layout.pack(data, "data")

    def _pack(self, beliefs, data):
        z, bz = self.pack_beliefs(beliefs)
        w, bw = self.pack_data(data)
        if bz is not None and bw is not None and bz != bw:
            raise DataError(
                f"beliefs have batch size {bz} but data have {bw}; use the same B, or no batch axis"
            )
        return z, w

    # -- residuals and Jacobians ---------------------------------------------------------------
    def residual(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        r = z @ self._AT + w @ self._BT + self.c
        for term in self.nonlinear:
            out = np.asarray(term.part.fn(*self._inputs(term, z, w)), dtype=float)
            r = r + out @ term.rows.T
        return r

    @staticmethod
    def _inputs(term, z, w):
        return [z @ ez.T + w @ ew.T + e for ez, ew, e in term.inputs]

    def jacobians(self, z: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dr/dz [..., m, nz] and dr/dw [..., m, nw]; constant matrices for affine graphs."""
        if self.is_affine:
            return self.A, self.B
        batch = np.broadcast_shapes(z.shape[:-1], w.shape[:-1])
        jz = np.broadcast_to(self.A, batch + self.A.shape).copy()
        jw = np.broadcast_to(self.B, batch + self.B.shape).copy()
        for term in self.nonlinear:
            inputs = self._inputs(term, z, w)
            for (ez, ew, _), jac in zip(term.inputs, _input_jacobians(term, inputs)):
                jr = term.rows @ jac  # [..., m, d]
                jz = jz + jr @ ez
                jw = jw + jr @ ew
        return jz, jw

    def term_quadratic(self, name: str, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        """r' Pi r of one factor on packed arrays, e.g. the sensory prediction error eps' Pi eps."""
        if self.is_affine:
            wz, ww, wc = self.whitened_maps(name)
            rw = z @ wz + w @ ww + wc
            return np.sum(rw * rw, axis=-1)
        sl = self.term_rows(name)
        r = self.residual(z, w)[..., sl]
        return np.sum((r @ self.P[sl, sl]) * r, axis=-1)

    def term_rows(self, name: str) -> slice:
        """The rows of the stacked residual that belong to factor ``name`` (its term of F)."""
        for factor, sl in self.terms:
            if factor.name == name:
                return sl
        raise DataError(
            f"graph '{self.graph.name}' has no factor '{name}'; factors: {[f.name for f, _ in self.terms]}"
        )

    # -- the free energy and its derivatives ---------------------------------------------------
    def value(self, beliefs: dict, data: dict) -> float | np.ndarray:
        """F = sum over factors of 1/2 r' Pi r + 1/2 ln|Sigma|; a float, or [B] for batches."""
        z, w = self._pack(beliefs, data)
        return self._value(z, w)

    def _value(self, z, w):
        if self.is_affine:  # whitened once: r' P r = |z A'L + w B'L + c L|^2 with P = L L'
            wz, ww, wc = self.whitened_maps(None)
            rw = z @ wz + w @ ww + wc
            f = 0.5 * np.sum(rw * rw, axis=-1) + self.log_norm
        else:
            r = self.residual(z, w)
            f = 0.5 * np.sum((r @ self.P) * r, axis=-1) + self.log_norm
        return float(f) if np.ndim(f) == 0 else f

    def whitened_maps(self, name: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The whitened residual maps ``(A'L, B'L, cL)`` of all terms (``name=None``) or of one factor.

        With P = L L' (Cholesky of the precision), the whitened residual of packed beliefs ``z``
        [.., nz] and inputs ``w`` [.., nw] is ``rw = z @ A'L + w @ B'L + cL``, and
        F = 1/2 |rw|^2 + log_norm. Controllers read F and each factor's prediction error from
        one product per tick. Cached; affine graphs only."""
        if name not in self._term_cache:
            sl = slice(None) if name is None else self.term_rows(name)
            chol = np.linalg.cholesky(self.P[sl, sl])
            self._term_cache[name] = (
                np.ascontiguousarray(self.A[sl].T @ chol),
                np.ascontiguousarray(self.B[sl].T @ chol),
                self.c[sl] @ chol,
            )
        return self._term_cache[name]

    def gradient(self, beliefs: dict, data: dict, wrt=None) -> dict:
        """dF/d(name) for each latent (default) or each name in ``wrt`` (latents or inputs)."""
        z, w = self._pack(beliefs, data)
        names = self.layout.latent_names if wrt is None else list(wrt)
        for name in names:
            self.graph.node(name)
        gz, gw = self._gradient(z, w)
        out = {}
        for name in names:
            if name in self.layout.z_slices:
                out[name] = gz[..., self.layout.z_slices[name]]
            else:
                out[name] = gw[..., self.layout.w_slices[name]]
        return out

    def _gradient(self, z, w):
        r = self.residual(z, w)
        e = r @ self.P
        jz, jw = self.jacobians(z, w)
        if self.is_affine:
            return e @ jz, e @ jw
        return np.einsum("...m,...mn->...n", e, jz), np.einsum("...m,...mn->...n", e, jw)

    def hessian(self, beliefs: dict | None = None, data: dict | None = None) -> np.ndarray:
        """d2F/dz2 over the packed latents (see ``layout``); Gauss-Newton J' Pi J where nonlinear."""
        if self.is_affine:
            return self.H.copy()
        if beliefs is None or data is None:
            raise DataError("a nonlinear graph's Hessian depends on the point: pass beliefs and data")
        z, w = self._pack(beliefs, data)
        return self._gn_hessian(z, w)

    def _gn_hessian(self, z, w):
        jz, _ = self.jacobians(z, w)
        return np.swapaxes(jz, -1, -2) @ self.P @ jz

    # -- inference -------------------------------------------------------------------------------
    def mode(
        self,
        data: dict,
        init: dict | None = None,
        tol: float = 1e-12,
        max_iter: int = 100,
        fixed: dict | None = None,
    ) -> dict:
        """The exact minimiser over the latents: closed form if affine, Gauss-Newton otherwise.

        ``fixed`` holds some latents at given values and minimises over the others
        (affine graphs), e.g. the action's mode given the state belief.
        """
        if fixed:
            return self._conditional_mode_dict(data, fixed)
        check_determined(self)
        w, _ = self.pack_data(data)
        if self.is_affine:
            return self.layout.unpack(w @ self.mode_w.T + self.mode_0)
        z0 = np.zeros(self.layout.nz) if init is None else self.pack_beliefs(init)[0]
        return self.layout.unpack(self._gauss_newton(z0, w, tol, max_iter))

    def _conditional_mode_dict(self, data, fixed):
        free = [n for n in self.layout.latent_names if n not in fixed]
        step = self.conditional_mode(free)
        w, bw = self.pack_data(data)
        filled = dict(fixed)
        for name in free:
            filled[name] = np.zeros(self.graph.node(name).size)
        z, _ = self._pack(filled, data)
        return self.layout.unpack(step(z, w))

    def _gauss_newton(self, z, w, tol, max_iter):
        z = np.broadcast_to(z, np.broadcast_shapes(z.shape[:-1], w.shape[:-1]) + (self.layout.nz,)).copy()
        f = np.asarray(self._value(z, w))
        for _ in range(max_iter):
            r = self.residual(z, w)
            jz, _ = self.jacobians(z, w)
            jtp = np.swapaxes(jz, -1, -2) @ self.P
            step = np.linalg.solve(jtp @ jz, (jtp @ r[..., None]))[..., 0]
            scale = np.ones(f.shape)
            for _ in range(40):  # backtrack where the full step does not lower F
                trial = z - scale[..., None] * step
                f_trial = np.asarray(self._value(trial, w))
                worse = ~(f_trial <= f + 1e-15 * np.abs(f))
                if not worse.any():
                    break
                scale = np.where(worse, 0.5 * scale, scale)
            z, f = trial, f_trial
            if np.max(np.abs(scale[..., None] * step)) <= tol * (1.0 + np.max(np.abs(z))):
                break
        return z

    def covariance(
        self, data: dict | None = None, joint: bool = False, beliefs: dict | None = None
    ) -> dict | np.ndarray:
        """Laplace covariance, the inverse Hessian: per-latent marginal blocks, or the joint matrix.

        For a nonlinear graph it is taken at ``beliefs`` (default: the mode for ``data``).
        """
        check_determined(self)
        if self.is_affine:
            cov = self.H_inv
        else:
            if data is None:
                raise DataError("a nonlinear graph's covariance depends on the data: pass data")
            if beliefs is None:
                beliefs = self.mode(data)
            z, w = self._pack(beliefs, data)
            cov = np.linalg.inv(self._gn_hessian(z, w))
        if joint:
            return cov.copy()
        return {name: cov[..., sl, sl].copy() for name, sl in self.layout.z_slices.items()}

    def descend(self, beliefs: dict, data: dict, rate, dt: float, steps: int = 1) -> dict:
        """The paper's gradient flow: mu <- mu + dt (D mu - rate dF/dmu), ``steps`` times."""
        z, w = self._pack(beliefs, data)
        return self.layout.unpack(descend(self, z, w, rate, dt, steps))

    def descent_step(self, rate, dt: float, terms=None) -> AffineStep:
        """One precomposed descent step on packed arrays, z <- z @ MT + w @ NT + n0 (affine graphs).

        ``terms`` descends the gradient of the named factors only (default: all of F).
        """
        return descent_step(self, rate, dt, terms)

    def conditional_mode(self, free) -> AffineStep:
        """The step that sets the ``free`` latents to their exact mode given the rest (affine graphs)."""
        return conditional_mode(self, list(free))

    def gradient_maps(self, terms=None) -> GradientMaps:
        """The affine maps of the gradient, for controllers that fold them into one tick.

        ``terms`` restricts them to the named factors' terms (default: all of F).
        """
        if not self.is_affine:
            raise DataError(f"graph '{self.graph.name}' has nonlinear means; its gradient is not a fixed map")
        if terms is None:
            return self.maps
        return self._maps_of_rows(np.concatenate([np.arange(self.m)[self.term_rows(t)] for t in terms]))

    def _maps_of_rows(self, rows) -> GradientMaps:
        a, b, c = self.A[rows], self.B[rows], self.c[rows]
        p = self.P[np.ix_(rows, rows)]  # block diagonal: whole factors keep their own block
        ap, bp = a.T @ p, b.T @ p
        return GradientMaps(ap @ a, ap @ b, ap @ c, bp @ a, bp @ b, bp @ c)

    # -- printing --------------------------------------------------------------------------------
    def __str__(self):
        lay = self.layout
        lat = ", ".join(
            f"{n.name}[{n.dim}{'x' + str(n.orders) + ' orders' if n.orders > 1 else ''}]" for n in lay.latents
        )
        inp = ", ".join(f"{n.name}[{n.dim}] ({n.kind})" for n in lay.inputs)
        kind = "affine" if self.is_affine else "nonlinear"
        lines = [
            f"FreeEnergy '{self.graph.name}' ({kind}, {len(self.terms)} terms); latents: {lat}; "
            f"inputs: {inp or 'none'}"
        ]
        width = max((len(f.name) for f, _ in self.terms), default=0)
        for factor, _ in self.terms:
            eps = _paren(factor.target, factor.mean)
            term = f"1/2 {eps}' Pi {eps} + 1/2 ln|Sigma|"
            lines.append(f"  {factor.name:<{width}}  {term}   [{factor.noise.describe()}]")
            for _, part in factor.mean.nonlinear:
                how = "finite differences" if part.jacobian is None else "user-supplied"
                lines.append(f"  {'':<{width}}  Jacobian of {part.label}: {how}")
        return "\n".join(lines)

    def __repr__(self):
        return f"<FreeEnergy '{self.graph.name}': {len(self.terms)} terms>"


def _paren(target, mean) -> str:
    """The residual in paper notation, e.g. (y - x) or (u - 2*(goal - x))."""
    if mean.label == "0":
        return f"({target.label})"
    return f"({target.label} - {mean._wrapped_label()})"


def _block_diag(blocks, m):
    out = np.zeros((m, m))
    i = 0
    for b in blocks:
        out[i : i + b.shape[0], i : i + b.shape[0]] = b
        i += b.shape[0]
    return out


def _input_jacobians(term, inputs):
    """d fn / d input_k for each input, [..., out, d_k]: the user's, or central differences."""
    part = term.part
    if part.jacobian is not None:
        jac = part.jacobian(*inputs)
        jacs = [jac] if len(inputs) == 1 and not isinstance(jac, (list, tuple)) else list(jac)
        return [
            np.asarray(j, dtype=float).reshape(np.shape(x)[:-1] + (part.dim, np.shape(x)[-1]))
            for j, x in zip(jacs, inputs)
        ]
    out = []
    for k, x in enumerate(inputs):
        cols = []
        for i in range(x.shape[-1]):
            h = 1e-6 * (1.0 + np.abs(x[..., i]))
            plus = [v.copy() for v in inputs]
            minus = [v.copy() for v in inputs]
            plus[k][..., i] += h
            minus[k][..., i] -= h
            diff = np.asarray(part.fn(*plus), dtype=float) - np.asarray(part.fn(*minus), dtype=float)
            cols.append(diff / (2.0 * h)[..., None])
        out.append(np.stack(cols, axis=-1))
    return out
