"""Which latents the factors leave undetermined, found before GTSAM or a solve would fail."""

from __future__ import annotations

import numpy as np

from ._errors import IndeterminateError
from ._expr import order_label


def undetermined_latents(fe) -> list[str]:
    """Labels (x, x', u, ...) of latent entries that no factor pins down."""
    lay = fe.layout
    used = set()
    for factor, _ in fe.terms:
        used |= factor.residual.slots()
    labels = [
        order_label(name, k)
        for (name, k) in lay.slot_slices
        if name in lay.z_slices and (name, k) not in used
    ]
    if fe.is_affine and lay.nz:
        hess = fe.A.T @ fe.P @ fe.A
        eigval, eigvec = np.linalg.eigh(0.5 * (hess + hess.T))
        scale = max(1.0, float(np.max(np.abs(eigval))))
        for j in np.flatnonzero(eigval <= 1e-11 * scale):
            for i in np.flatnonzero(np.abs(eigvec[:, j]) > 1e-6):
                label = lay.slot_label(int(i))
                if label not in labels:
                    labels.append(label)
    return labels


def check_determined(fe) -> None:
    if fe.undetermined:
        names = ", ".join(f"'{n}'" for n in fe.undetermined)
        raise IndeterminateError(
            f"graph '{fe.graph.name}': latent(s) {names} are not determined by the factors "
            "(no factor touches them, or the Hessian is singular along them). Add a factor on each, "
            "for example a weak prior g.gaussian(node, mean=0.0, variance=1e6)"
        )
