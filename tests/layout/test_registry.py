"""The one controller registry: every command's choices come from it and each entry builds
the controller its preset names."""

import argparse

import numpy as np
import pytest

from factorgraph_ai import ModelError
from factorgraph_ai.cli import build_parser
from factorgraph_ai.models import (
    AIC,
    CONTROLLERS,
    PID,
    UAIC,
    JointDynamics,
    controller_names,
    load_preset,
    make_controller,
)


def _choices(argv_prefix):
    parser = build_parser()
    action = parser
    for word in argv_prefix:
        sub = next(a for a in action._actions if isinstance(a, argparse._SubParsersAction))
        action = sub.choices[word]
    return next(a.choices for a in action._actions if a.dest == "controller")


@pytest.mark.parametrize("experiment", ["tracking", "interaction", "collision"])
def test_the_panda_commands_offer_exactly_the_registry(experiment):
    assert list(_choices(["panda", experiment])) == list(controller_names("panda"))


def test_bench_panda_offers_exactly_the_registry():
    assert list(_choices(["bench", "panda"])) == list(controller_names("panda"))


def test_presets_are_the_ones_the_entry_names():
    aic = make_controller("aic", "arm2dof")
    assert isinstance(aic, AIC)
    np.testing.assert_array_equal(aic.kappa_mu, load_preset("AIC", "paper-2dof")["kappa_mu"])
    uaic = make_controller("uaic", "panda")
    assert isinstance(uaic, UAIC) and uaic.n == 7 and uaic.variant == "paper"
    assert make_controller("uaic", "arm2dof").variant == "matlab"
    assert make_controller("uaic", "arm2dof", variant="paper").variant == "paper"  # options override
    assert make_controller("uaic-smooth", "panda").extensions["smoothing"] == 1.0
    assert make_controller("uaic-cc", "panda").extensions["control_cost"] == 1.0
    assert isinstance(make_controller("pid", "panda"), PID)


def test_every_entry_builds_on_every_plant_it_names():
    def f_ol(mu, mu_p, goal, goal_velocity):
        return np.zeros(7)

    for name, entry in CONTROLLERS.items():
        for plant in entry.presets:
            extra = {"feedforward": (f_ol, 1.0)} if "feedforward" in entry.requires else {}
            if "dynamics" in entry.requires:  # the horizon u-AIC plans with the plant's inertia
                extra["dynamics"] = JointDynamics(np.eye(7 if plant == "panda" else 2))
            assert make_controller(name, plant, **extra) is not None, (name, plant)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: make_controller("lqr"), "unknown controller 'lqr'"),
        (lambda: make_controller("pid", "arm2dof"), "no tuning for plant 'arm2dof'"),
        (lambda: make_controller("uaic-ff", "panda"), "needs feedforward"),
        (
            lambda: make_controller("aic", "panda", variant="paper"),
            "has no setting 'variant'; its settings are: n_joints, orders",
        ),
        (lambda: controller_names("quadrotor"), "unknown plant 'quadrotor'"),
    ],
)
def test_bad_requests_name_what_is_wrong(call, message):
    with pytest.raises(ModelError, match=message):
        call()
