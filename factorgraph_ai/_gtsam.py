"""The same problem solved by GTSAM, beside our mode and Laplace covariance.

Affine graphs become a GaussianFactorGraph of JacobianFactors (one key per latent, the
inputs clamped into the right-hand side), solved by elimination. Nonlinear graphs, and
affine factors over more than three latents (GTSAM's Python JacobianFactor takes at most
three keys), become CustomFactors in a NonlinearFactorGraph solved by Levenberg-Marquardt.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._determinacy import check_determined
from ._errors import GtsamError, ModelError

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

    ``graph`` is a FactorGraph (compiled once, and the compile is cached) or a FreeEnergy.
    Batched data ([B, ...]) are checked row by row, since GTSAM solves one problem at a time.
    """
    fe = graph.compile() if hasattr(graph, "compile") else graph
    check_determined(fe)  # our clear error before GTSAM's IndeterminantLinearSystemException
    w, batch = fe.pack_data(data)
    ours_mode = fe.mode(data, init=init)
    rows = [w] if batch is None else list(w)
    ours_cov = _our_covariance(fe, data, ours_mode, batch)
    z0 = None if init is None else fe.pack_beliefs(init)[0]
    linear = fe.is_affine and _all_small(fe)
    solved = [_solve(fe, row, linear, _row(z0, i)) for i, row in enumerate(rows)]
    names = fe.layout.latent_names
    gtsam_mode = {n: np.stack([s[0][n] for s in solved]) for n in names}
    gtsam_cov = {n: np.stack([s[1][n] for s in solved]) for n in names}
    if batch is None:
        gtsam_mode = {n: v[0] for n, v in gtsam_mode.items()}
        gtsam_cov = {n: v[0] for n, v in gtsam_cov.items()}
    count = sum(f.members for f in graph_factors(fe))
    method = (
        f"GaussianFactorGraph of {count} JacobianFactors"
        if linear
        else f"NonlinearFactorGraph of {count} factors (CustomFactors where nonlinear), Levenberg-Marquardt"
    )
    return GtsamCheck(fe.graph.name, method, ours_mode, gtsam_mode, ours_cov, gtsam_cov)


def graph_factors(fe):
    return [f for f, _ in fe.terms]


def _our_covariance(fe, data, ours_mode, batch):
    if fe.is_affine:
        cov = fe.covariance(data)
        if batch is not None:
            cov = {n: np.broadcast_to(c, (batch,) + c.shape).copy() for n, c in cov.items()}
        return cov
    if batch is None or not fe.is_sparse:
        return fe.covariance(data, beliefs=ours_mode)
    rows = [
        fe.covariance({k: v[i] for k, v in data.items()}, beliefs={k: v[i] for k, v in ours_mode.items()})
        for i in range(batch)
    ]
    return {n: np.stack([r[n] for r in rows]) for n in rows[0]}


def _all_small(fe) -> bool:
    """Whether every factor member touches at most three keys (the Python JacobianFactor's limit)."""
    lay = fe.layout
    key_of = np.empty(lay.nz, dtype=np.int64)
    k = 0
    for node in lay.latents:
        sl = lay.z_slices[node.name]
        key_of[sl] = k + np.arange(sl.stop - sl.start) // node.size
        k += node.count if node.is_family else 1
    coo = fe.assembly.A.tocoo()
    member_of_row = np.empty(fe.m, dtype=np.int64)
    for factor, rows in fe.terms:
        member_of_row[rows] = rows.start + np.arange(rows.stop - rows.start) // factor.dim
    pairs = np.unique(np.stack([member_of_row[coo.row], key_of[coo.col]]), axis=1)
    return (
        bool(np.all(np.unique(pairs[0], return_counts=True)[1] <= _MAX_JACOBIAN_KEYS)) if pairs.size else True
    )


def _row(z0, i):
    if z0 is None:
        return None
    return z0 if z0.ndim == 1 else z0[i]


@dataclass
class GtsamProblem:
    """A graph and its data as GTSAM objects, to carry the model on in GTSAM (iSAM2, other solvers).

    ``graph`` is a ``gtsam.GaussianFactorGraph`` (``linear``: affine, every factor member on at
    most three keys) or a ``gtsam.NonlinearFactorGraph``; ``initial`` the ``gtsam.Values`` a
    nonlinear solver starts from (``init``, else zeros); ``keys`` maps each latent to its GTSAM
    keys, one per member of a family. :meth:`unpack` turns GTSAM's solution back into arrays.
    """

    graph: Any
    initial: Any
    keys: dict[str, list[int]]
    linear: bool
    families: frozenset[str] = frozenset()

    def unpack(self, values: Any) -> dict[str, np.ndarray]:
        """Latent name -> array ([count, size] for a family) from GTSAM ``Values`` or ``VectorValues``."""
        read = values.at if self.linear else values.atVector
        out = {}
        for name, keys in self.keys.items():
            rows = [np.asarray(read(k)).copy() for k in keys]
            out[name] = np.stack(rows) if name in self.families else rows[0]
        return out


def to_gtsam(graph: Any, data: dict, init: dict | None = None) -> GtsamProblem:
    """The GTSAM factor graph, initial Values and key map of ``graph`` with ``data`` (one problem:
    no batch axis). ``gtsam_check`` solves exactly this."""
    fe = graph.compile() if hasattr(graph, "compile") else graph
    check_determined(fe)
    w, batch = fe.pack_data(data)
    if batch is not None:
        raise ModelError(
            f"to_gtsam takes one problem; the data of graph '{fe.graph.name}' has a batch of {batch}"
        )
    z0 = None if init is None else fe.pack_beliefs(init)[0]
    return _build(fe, w, fe.is_affine and _all_small(fe), z0)


def _key_map(fe) -> tuple[dict[str, list[int]], frozenset[str]]:
    keys, families, key = {}, set(), 0
    for node in fe.layout.latents:
        members = node.count if node.is_family else 1
        keys[node.name] = list(range(key, key + members))
        if node.is_family:
            families.add(node.name)
        key += members
    return keys, frozenset(families)


def _build(fe, w, linear: bool, z0) -> GtsamProblem:
    import gtsam

    from ._gtsam_members import MemberCutter

    cutter = MemberCutter(fe, w)
    members = [m for factor, rows in fe.terms for m in cutter.members(factor, rows) if m.keys]
    keys, families = _key_map(fe)
    if linear:
        gfg = gtsam.GaussianFactorGraph()
        for member in members:
            gfg.add(_jacobian_factor(gtsam, member))
        return GtsamProblem(gfg, gtsam.Values(), keys, True, families)
    nfg = _nonlinear_graph(gtsam, fe, members)
    return GtsamProblem(nfg, _initial(gtsam, fe, z0), keys, False, families)


def _solve(fe, w, linear: bool, z0):
    try:
        problem = _build(fe, w, linear, z0)
        if linear:
            return _solve_linear(fe, problem.graph)
        return _solve_nonlinear(fe, problem)
    except ModelError:
        raise
    except Exception as exc:  # GTSAM's own exceptions, in our terms
        raise GtsamError(_gtsam_failure(fe, exc)) from exc


def _gtsam_failure(fe, exc: Exception) -> str:
    """GTSAM's message with the latent and the factors on it, when it names a variable key."""
    keys, _ = _key_map(fe)
    text = " ".join(str(exc).split()) or type(exc).__name__
    found = re.search(r"variable (\d+)", text)
    latent = next((n for n, ks in keys.items() if found and int(found.group(1)) in ks), None)
    if latent is None:
        names = ", ".join(f"'{f.name}'" for f, _ in fe.terms)
        return f"GTSAM could not solve graph '{fe.graph.name}' (factors {names}): {text}"
    factors = ", ".join(f"'{f.name}'" for f, _ in fe.terms if latent in f.node_names())
    return (
        f"GTSAM could not solve graph '{fe.graph.name}' near latent '{latent}' (factors on it: "
        f"{factors or 'none'}): {text}"
    )


def _jacobian_factor(gtsam, member):
    blocks = np.split(member.A, np.cumsum(member.sizes)[:-1], axis=1)
    args = []
    for key, block in zip(member.keys, blocks):
        args += [key, np.ascontiguousarray(block)]
    # whitened rows: the error |A x - b|^2 with b = -b0 and a unit noise model
    return gtsam.JacobianFactor(*args, -member.b0, gtsam.noiseModel.Unit.Create(member.A.shape[0]))


def _with_big_stack(fn):
    """Run fn in a thread with a 512 MB stack: GTSAM's recursive elimination overflows 8 MB
    at about 10^5 variables."""
    import threading

    result: dict = {}

    def target():
        try:
            result["value"] = fn()
        except BaseException as exc:  # handed back to the caller's thread
            result["error"] = exc

    old = threading.stack_size(512 * 1024 * 1024)
    try:
        thread = threading.Thread(target=target)
        thread.start()
        thread.join()
    finally:
        threading.stack_size(old)
    if "error" in result:
        raise result["error"]
    return result["value"]


def _solve_linear(fe, gfg):
    import gtsam

    def run():
        solution = gfg.optimize()
        return solution, gtsam.Marginals(gfg, solution)

    solution, marginals = _with_big_stack(run)
    return _collect(fe, lambda k: solution.at(k), marginals)


def _collect(fe, value_of, marginals):
    """Per-latent arrays ([count, ...] for families) of GTSAM's values and marginal blocks."""
    mode, cov = {}, {}
    key = 0
    for node in fe.layout.latents:
        members = node.count if node.is_family else 1
        values = [np.asarray(value_of(key + t)).copy() for t in range(members)]
        blocks = [np.asarray(marginals.marginalCovariance(key + t)).copy() for t in range(members)]
        mode[node.name] = np.stack(values) if node.is_family else values[0]
        cov[node.name] = np.stack(blocks) if node.is_family else blocks[0]
        key += members
    return mode, cov


def _custom_factor(gtsam, member):
    def error(this, values, jacobians):
        x = np.concatenate([values.atVector(k) for k in member.keys])
        if jacobians is not None:
            jac = member.jacobian(x)
            for j, block in enumerate(np.split(jac, np.cumsum(member.sizes)[:-1], axis=1)):
                jacobians[j] = np.ascontiguousarray(block)
        return member.residual(x)

    return gtsam.CustomFactor(
        gtsam.noiseModel.Unit.Create(member.A.shape[0]), gtsam.KeyVector(member.keys), error
    )


def _nonlinear_graph(gtsam, fe, members):
    nfg = gtsam.NonlinearFactorGraph()
    zero = gtsam.Values()
    for k, size in enumerate(_key_sizes(fe)):
        zero.insert(k, np.zeros(size))
    for member in members:
        if member.parts or len(member.keys) > _MAX_JACOBIAN_KEYS:
            nfg.add(_custom_factor(gtsam, member))
        else:  # an affine factor stays a JacobianFactor, linearised at zero
            nfg.add(gtsam.LinearContainerFactor(_jacobian_factor(gtsam, member), zero))
    return nfg


def _initial(gtsam, fe, z0):
    initial = gtsam.Values()
    start = np.zeros(fe.layout.nz) if z0 is None else z0
    offset = 0
    for k, size in enumerate(_key_sizes(fe)):
        initial.insert(k, start[offset : offset + size].copy())
        offset += size
    return initial


def _solve_nonlinear(fe, problem):
    import gtsam

    nfg, initial = problem.graph, problem.initial
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-15)
    params.setAbsoluteErrorTol(1e-15)
    params.setMaxIterations(200)
    result = gtsam.LevenbergMarquardtOptimizer(nfg, initial, params).optimize()
    marginals = gtsam.Marginals(nfg, result)
    return _collect(fe, lambda k: result.atVector(k), marginals)


def _key_sizes(fe) -> list[int]:
    sizes = []
    for node in fe.layout.latents:
        sizes += [node.size] * (node.count if node.is_family else 1)
    return sizes
