"""The runs whose results are pinned in tests/sims/data/pinned_runs.npz, and the generator.

``python -m tests.sims.pinned_runs`` rewrites the file from the code as it is; it was
first written from the code before the control loop's speed-up (issue 15), so the test
that reads it shows that the faster loop computes the same numbers.

Pinned per run: every 100th tick of each recorded array (and the last tick), plus each
array's column sums over all ticks, so that a change at any tick shows.
"""

from __future__ import annotations

import os

import numpy as np

PANDA_CONTROLLERS = ("aic", "uaic", "uaic-ff", "uaic-smooth", "uaic-cc", "pid", "impedance")
PANDA_FIELDS = ("q", "dq", "y_q", "y_dq", "u", "tau", "mu", "mu_p", "free_energy", "spe")
ARM_FIELDS = ("q", "dq", "u", "mu", "mu_p", "free_energy", "spe", "q_final", "dq_final")
ARM_RUNS = (("AIC", "matlab"), ("u-AIC", "matlab"), ("u-AIC", "paper"))
PANDA_TICKS = 2000
EVERY = 100
PATH = os.path.join(os.path.dirname(__file__), "data", "pinned_runs.npz")


def panda_run(name: str) -> dict:
    """2000 ticks of the tracking experiment (joint 1, sensor noise on, seed 3), read out every tick."""
    from factorgraph_ai.sims import panda

    exp = panda.tracking_experiment((1,), T=PANDA_TICKS * 1e-3)
    return panda.run(panda.panda_controller(name), exp, seed=3)


def panda_push_run() -> dict:
    """The u-AIC pushed, pulled and held (the disturbance path of the loop), 1500 ticks."""
    from factorgraph_ai.sims import panda
    from factorgraph_ai.sims.panda import experiments

    exp = experiments.interaction_experiment(T=1.5, push=(0.2, 0.5), pull=(0.6, 0.8), hold=(0.9, 1.3))
    return panda.run(panda.panda_controller("uaic"), exp, seed=5)


def arm_run(kind: str, variant: str) -> dict:
    """Six trials of the 2-DOF arm, batched, 3 s with a collision in two of them, recorded."""
    from factorgraph_ai.models import make_controller
    from factorgraph_ai.sims.arm2dof import simulate

    name = "aic" if kind == "AIC" else "uaic"
    controller = make_controller(name, "arm2dof", **({"variant": variant} if name == "uaic" else {}))
    goal = np.array([[-0.2, 0.3], [0.1, -0.4], [-1.0, 0.5], [0.4, 0.2], [-0.6, -0.1], [0.0, 0.7]])
    start = np.array([0.0, 0.0, 0.0, 0.0, 0.8, 1.1])
    duration = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.3])
    traj = simulate(controller, goal=goal, T=3.0, collision=(start, duration), seed=2)
    return {f: getattr(traj, f) for f in ARM_FIELDS}


def run_names() -> list[str]:
    names = [f"panda/{name}" for name in PANDA_CONTROLLERS] + ["panda/uaic-push"]
    return names + [f"arm2dof/{kind}-{variant}" for kind, variant in ARM_RUNS]


def run_by_name(name: str) -> tuple[dict, tuple[str, ...], int]:
    """A pinned run by name: (its arrays, the fields to pin, the tick axis)."""
    plant, which = name.split("/")
    if plant == "arm2dof":
        kind, variant = which.rsplit("-", 1)
        return arm_run(kind, variant), ARM_FIELDS, 1
    if which == "uaic-push":
        return panda_push_run(), PANDA_FIELDS, 0
    return panda_run(which), PANDA_FIELDS, 0


def pinned_arrays(run: dict, fields: tuple[str, ...], axis: int) -> dict[str, np.ndarray]:
    """The samples and column sums of ``fields`` that the file keeps for one run."""
    out = {}
    for f in fields:
        a = np.asarray(run[f], dtype=float)
        if a.ndim <= axis:  # a final state: kept whole
            out[f] = a
            continue
        ticks = a.shape[axis]
        keep = np.unique(np.r_[np.arange(0, ticks, EVERY), ticks - 1])
        out[f"{f}@samples"] = np.take(a, keep, axis=axis)
        out[f"{f}@sum"] = np.nansum(a, axis=axis)
    return out


def main() -> None:
    arrays = {}
    for name in run_names():
        run, fields, axis = run_by_name(name)
        for key, value in pinned_arrays(run, fields, axis).items():
            arrays[f"{name}:{key}"] = value
    np.savez_compressed(PATH, **arrays)
    print(f"wrote {len(arrays)} arrays to {PATH} ({os.path.getsize(PATH)} bytes)")


if __name__ == "__main__":
    main()
