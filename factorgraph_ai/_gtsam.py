"""The same problem solved by GTSAM, beside our mode and Laplace covariance.

Affine graphs become a GaussianFactorGraph of JacobianFactors (one key per latent, the
inputs clamped into the right-hand side), solved by elimination. Nonlinear graphs, and
affine factors over more than three latents (GTSAM's Python JacobianFactor takes at most
three keys), become CustomFactors in a NonlinearFactorGraph solved by Levenberg-Marquardt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._determinacy import check_determined
from ._errors import ModelError

_MAX_JACOBIAN_KEYS = 3


@dataclass
class GtsamCheck:
    graph_name: str
    method: str
    ours_mode: dict
    gtsam_mode: dict
    ours_covariance: dict
    gtsam_covariance: dict

    @property
    def max_mode_difference(self) -> float:
        return max(
            (float(np.max(np.abs(self.ours_mode[k] - self.gtsam_mode[k]))) for k in self.ours_mode),
            default=0.0,
        )

    @property
    def max_covariance_difference(self) -> float:
        return max(
            (
                float(np.max(np.abs(self.ours_covariance[k] - self.gtsam_covariance[k])))
                for k in self.ours_covariance
            ),
            default=0.0,
        )

    def agrees(self, tol: float = 1e-8) -> bool:
        return self.max_mode_difference <= tol and self.max_covariance_difference <= tol

    def __str__(self):
        lines = [
            f"GTSAM cross-check of '{self.graph_name}' ({self.method})",
            f"{'latent':<10}{'entry':>6}{'ours mode':>16}{'GTSAM MAP':>16}{'ours var':>14}{'GTSAM var':>14}",
        ]
        for name in self.ours_mode:
            ours = np.atleast_2d(self.ours_mode[name])[0]
            theirs = np.atleast_2d(self.gtsam_mode[name])[0]
            cov_o = self.ours_covariance[name].reshape((-1,) + self.ours_covariance[name].shape[-2:])[0]
            cov_g = self.gtsam_covariance[name].reshape((-1,) + self.gtsam_covariance[name].shape[-2:])[0]
            for i in range(ours.shape[0]):
                lines.append(
                    f"{name:<10}{i:>6}{ours[i]:>16.9g}{theirs[i]:>16.9g}"
                    f"{cov_o[i, i]:>14.6g}{cov_g[i, i]:>14.6g}"
                )
        lines.append(
            f"largest |mode difference| = {self.max_mode_difference:.3g}, "
            f"largest |covariance difference| = {self.max_covariance_difference:.3g}"
        )
        return "\n".join(lines)


def gtsam_check(graph, data, init: dict | None = None) -> GtsamCheck:
    """GTSAM's MAP and marginal covariances next to ``mode`` and ``covariance``.

    Batched data ([B, dim]) are checked row by row, since GTSAM solves one problem at a time.
    """
    fe = graph.compile()
    check_determined(fe)  # our clear error before GTSAM's IndeterminantLinearSystemException
    w, batch = fe.pack_data(data)
    ours_mode = fe.mode(data, init=init)
    ours_cov = fe.covariance(data, beliefs=None if fe.is_affine else ours_mode)
    linear = fe.is_affine and all(len(_latents_of(fe, sl)) <= _MAX_JACOBIAN_KEYS for _, sl in fe.terms)
    rows = [w] if batch is None else list(w)
    z0 = None if init is None else fe.pack_beliefs(init)[0]
    solved = [
        (_solve_linear(fe, row) if linear else _solve_nonlinear(fe, row, _row(z0, i)))
        for i, row in enumerate(rows)
    ]
    names = fe.layout.latent_names
    gtsam_mode = {n: np.stack([s[0][n] for s in solved]) for n in names}
    gtsam_cov = {n: np.stack([s[1][n] for s in solved]) for n in names}
    if batch is None:
        gtsam_mode = {n: v[0] for n, v in gtsam_mode.items()}
        gtsam_cov = {n: v[0] for n, v in gtsam_cov.items()}
    elif fe.is_affine:
        ours_cov = {n: np.broadcast_to(c, (batch,) + c.shape).copy() for n, c in ours_cov.items()}
    method = (
        f"GaussianFactorGraph of {len(fe.terms)} JacobianFactors"
        if linear
        else f"NonlinearFactorGraph of {len(fe.terms)} CustomFactors, Levenberg-Marquardt"
    )
    return GtsamCheck(graph.name, method, ours_mode, gtsam_mode, ours_cov, gtsam_cov)


def _row(z0, i):
    if z0 is None:
        return None
    return z0 if z0.ndim == 1 else z0[i]


def _latents_of(fe, rows: slice) -> list[int]:
    """Indices of the latents whose columns are nonzero in these residual rows."""
    used = []
    for k, sl in enumerate(fe.layout.z_slices.values()):
        if np.any(fe.A[rows, sl] != 0) or any(
            np.any(t.rows[rows] != 0) and _term_uses(t, sl) for t in fe.nonlinear
        ):
            used.append(k)
    return used


def _term_uses(term, sl) -> bool:
    return any(np.any(ez[:, sl] != 0) for ez, _, _ in term.inputs)


def _noise_model(gtsam, precision: np.ndarray, diagonal: bool):
    if diagonal:
        return gtsam.noiseModel.Diagonal.Precisions(np.diag(precision).copy())
    return gtsam.noiseModel.Gaussian.Information(precision)


def _solve_linear(fe, w):
    import gtsam

    lay = fe.layout
    slices = list(lay.z_slices.values())
    gfg = gtsam.GaussianFactorGraph()
    for factor, rows in fe.terms:
        keys = _latents_of(fe, rows)
        if not keys:
            continue  # a factor on inputs only: a constant in F, nothing to solve
        b = -(fe.B[rows] @ w + fe.c[rows])  # JacobianFactor error is A z - b
        blocks = [fe.A[rows, slices[k]] for k in keys]
        precision = factor.noise.precision
        if factor.noise.is_diagonal:
            model = _noise_model(gtsam, precision, diagonal=True)
        else:
            # the Python JacobianFactor takes only diagonal models: whiten with Pi = L L'
            whiten = np.linalg.cholesky(precision).T
            blocks = [whiten @ blk for blk in blocks]
            b = whiten @ b
            model = gtsam.noiseModel.Unit.Create(factor.dim)
        args = []
        for k, blk in zip(keys, blocks):
            args += [k, blk]
        gfg.add(gtsam.JacobianFactor(*args, b, model))
    solution = gfg.optimize()
    marginals = gtsam.Marginals(gfg, solution)
    mode = {name: np.asarray(solution.at(k)).copy() for k, name in enumerate(lay.latent_names)}
    cov = {
        name: np.asarray(marginals.marginalCovariance(k)).copy() for k, name in enumerate(lay.latent_names)
    }
    return mode, cov


def _solve_nonlinear(fe, w, z0):
    import gtsam

    lay = fe.layout
    slices = list(lay.z_slices.values())
    nfg = gtsam.NonlinearFactorGraph()
    for factor, rows in fe.terms:
        keys = _latents_of(fe, rows)
        if not keys:
            continue

        def error(this, values, jacobians, rows=rows, keys=keys):
            z = np.zeros(lay.nz)
            for k in keys:
                z[slices[k]] = values.atVector(k)
            r = fe.residual(z, w)[rows]
            if jacobians is not None:
                jz, _ = fe.jacobians(z, w)
                for j, k in enumerate(keys):
                    jacobians[j] = np.ascontiguousarray(jz[rows, slices[k]])
            return r

        model = _noise_model(gtsam, factor.noise.precision, factor.noise.is_diagonal)
        nfg.add(gtsam.CustomFactor(model, gtsam.KeyVector(keys), error))
    initial = gtsam.Values()
    start = np.zeros(lay.nz) if z0 is None else z0
    for k, sl in enumerate(slices):
        initial.insert(k, start[sl].copy())
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-15)
    params.setAbsoluteErrorTol(1e-15)
    params.setMaxIterations(200)
    try:
        result = gtsam.LevenbergMarquardtOptimizer(nfg, initial, params).optimize()
        marginals = gtsam.Marginals(nfg, result)
    except RuntimeError as exc:  # GTSAM's own failure, in our terms
        raise ModelError(f"GTSAM could not solve graph '{fe.graph.name}': {exc}") from exc
    mode = {name: np.asarray(result.atVector(k)).copy() for k, name in enumerate(lay.latent_names)}
    cov = {
        name: np.asarray(marginals.marginalCovariance(k)).copy() for k, name in enumerate(lay.latent_names)
    }
    return mode, cov
