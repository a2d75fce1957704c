"""``Nonlinear``: a user's function as a mean, on single nodes or on families.

It lives apart from _expr (affine expressions) and _family (families), which it builds on
both: a Nonlinear whose inputs include a family becomes a family expression, called once
per family. Keeping it here leaves no import circle between the two.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ._errors import ModelError
from ._expr import Expr, NonlinearPart, as_expr
from ._family import family_nonlinear


class Nonlinear(Expr):
    """A nonlinear mean ``fn(*inputs)``.

    ``fn`` receives one array per input, of shape ``[dim]`` or, for batched data,
    ``[B, dim]``, and must return ``[out]`` or ``[B, out]`` (numpy code written with
    ``...`` indexing does this for free). ``jacobian(*inputs)`` returns one matrix
    ``[..., out, dim_k]`` per input (a bare matrix when there is one input). Without it,
    the Jacobian is approximated by central finite differences, and the compiled
    printout says so.

    When an input is a family (``g.latent("x", 2, count=N)`` or a slice of one), ``fn``
    is called once on ``[count, dim]`` arrays (``[B, count, dim]`` for batches) and must
    return ``[count, out]``; ``jacobian`` then returns ``[..., count, out, dim_k]``.
    """

    def __new__(cls, fn, inputs=(), jacobian=None, name=None, dim=None):
        if any(getattr(i, "is_family", False) for i in inputs):
            return family_nonlinear(fn, list(inputs), jacobian, name, dim)
        return super().__new__(cls)

    def __init__(
        self,
        fn: Callable,
        inputs: Sequence,
        jacobian: Callable | None = None,
        name: str | None = None,
        dim: int | None = None,
    ):
        if not callable(fn):
            raise ModelError(f"Nonlinear needs a callable, got {type(fn).__name__}")
        inputs = tuple(as_expr(i, what="Nonlinear input") for i in inputs)
        if not inputs:
            raise ModelError("Nonlinear needs at least one input node")
        for inp in inputs:
            if not inp.is_affine:
                raise ModelError(
                    f"Nonlinear input '{inp.label}' is itself nonlinear; fold it into one function"
                )
        graph = Expr._merge_graph(*inputs)
        fname = name or getattr(fn, "__name__", "f")
        if fname == "<lambda>":
            fname = "f"
        label = f"{fname}({', '.join(i.label for i in inputs)})"
        if dim is None:
            try:
                out = np.asarray(fn(*[np.zeros(i.dim) for i in inputs]), dtype=float)
            except Exception as exc:  # the user's function; report it in their terms
                raise ModelError(
                    f"calling {label} on zeros to find its output size failed ({exc}); pass dim="
                ) from exc
            dim = int(np.atleast_1d(out).shape[-1])
        part = NonlinearPart(fn, inputs, jacobian, int(dim), label)
        super().__init__(graph, dim, {}, np.zeros(dim), ((np.eye(dim), part),), label, True)
