"""Class 3, values not references: copy.copy, copy.deepcopy and a pickle round trip of every
registry controller, taken mid-run after a generated number of ticks of generated readings,
give the next actions the original gives (exactly), and stepping the copy leaves the original
as it was."""

from __future__ import annotations

import copy
import pickle

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from factorgraph_ai.models import CONTROLLERS, JointDynamics, make_controller

from .common import EXAMPLES, count


def _feedforward(q, dq, goal, goal_velocity=None):  # module level, so a controller holding it pickles
    return np.zeros_like(q)


def _build(name: str):
    entry = CONTROLLERS[name]
    plant = "arm2dof" if "arm2dof" in entry.presets else "panda"
    options: dict = {}
    if "feedforward" in entry.requires:
        options["feedforward"] = (_feedforward, 1.0)
    if "dynamics" in entry.requires:
        n = 2 if plant == "arm2dof" else 7
        options["dynamics"] = JointDynamics(np.eye(n), 0.5)
    return make_controller(name, plant, **options)


COPIES = {
    "copy": copy.copy,
    "deepcopy": copy.deepcopy,
    "pickle": lambda c: pickle.loads(pickle.dumps(c)),
}


@settings(EXAMPLES, max_examples=48)
@given(
    st.sampled_from(sorted(CONTROLLERS)),
    st.sampled_from(sorted(COPIES)),
    st.integers(1, 12),
    st.integers(0, 2**31),
)
def test_a_copy_mid_run_acts_as_the_original(name, how, ticks, seed):
    rng = np.random.default_rng(seed)
    original = _build(name)
    n = original.n
    original.reset(rng.normal(size=n) * 0.1, np.zeros(n))
    goal = rng.normal(size=n) * 0.3
    for _ in range(ticks):
        original.step(rng.normal(size=n) * 0.05, rng.normal(size=n) * 0.05, goal)
    try:
        twin = COPIES[how](original)
    except pickle.PicklingError as exc:  # a setting pickle cannot store: refused, named
        assert how == "pickle" and "module level" in str(exc)
        count("copies", "pickle: refused naming the setting")
        return
    readings = [(rng.normal(size=n) * 0.05, rng.normal(size=n) * 0.05) for _ in range(3)]
    # the copy runs first: a copy sharing buffers would move the original's beliefs too
    from_copy = [np.array(twin.step(y, dy, goal)) for y, dy in readings]
    from_original = [np.array(original.step(y, dy, goal)) for y, dy in readings]
    for a, b in zip(from_copy, from_original):
        np.testing.assert_array_equal(a, b)
    count("copies", f"{how}: identical next actions")
