"""Every controller's run gives the numbers the code gave before the control loop was made
faster (issue 15): 2000 Panda ticks of each controller, the u-AIC pushed and held, and a
batched, recorded 2-DOF run, pinned to 1e-12 in tests/sims/data/pinned_runs.npz
(written by ``python -m tests.sims.pinned_runs`` from the code before the change: commit
1a6b0e6, which already had issue 12's defaults, the predict-correct reading and joint 6's
Kp of 4)."""

import numpy as np
import pytest

from . import pinned_runs


@pytest.fixture(scope="module")
def pinned():
    with np.load(pinned_runs.PATH) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize("name", pinned_runs.run_names())
def test_the_run_gives_the_pinned_numbers(name, pinned):
    run, fields, axis = pinned_runs.run_by_name(name)
    now = pinned_runs.pinned_arrays(run, fields, axis)
    then = {key.split(":", 1)[1]: value for key, value in pinned.items() if key.split(":", 1)[0] == name}
    assert sorted(now) == sorted(then)
    for key, value in then.items():
        np.testing.assert_allclose(now[key], value, rtol=1e-12, atol=1e-12, err_msg=f"{name}: {key}")
