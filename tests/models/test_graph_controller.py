"""GraphController: the paper's controllers re-declared through it equal the built-ins, a user's
mass-spring model runs in simulate and the Gymnasium env, bad roles are named errors."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import factorgraph_ai as fgai
from factorgraph_ai.models import (
    AIC,
    CONTROLLERS,
    UAIC,
    ActionMode,
    ControllerProtocol,
    Descent,
    Exact,
    GraphController,
    RoleError,
    aic_as_graph,
    make_controller,
    register_controller,
    resolve_controller,
    uaic_as_graph,
)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _mass_spring():
    spec = importlib.util.spec_from_file_location("mass_spring", EXAMPLES / "mass_spring.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(("builtin", "declared"), [(UAIC, uaic_as_graph), (AIC, aic_as_graph)])
def test_the_paper_controllers_through_graph_controller_equal_the_built_ins(builtin, declared):
    from factorgraph_ai.sims import panda

    exp = panda.tracking_experiment((1,), T=2.0)  # 2000 ticks, noise on
    ours, theirs = declared("paper-panda"), builtin(preset="paper-panda")
    assert isinstance(ours.reset(np.zeros(7)), ControllerProtocol)
    a, b = panda.run(theirs, exp, seed=0), panda.run(ours, exp, seed=0)
    assert a["u"].shape[0] == 2000
    for key in ("u", "q", "mu", "mu_p", "free_energy", "spe"):
        np.testing.assert_allclose(b[key], a[key], rtol=0, atol=1e-12, err_msg=key)


def test_a_batch_runs_and_each_row_equals_its_own_run():
    ctrl, one = uaic_as_graph("paper-panda"), uaic_as_graph("paper-panda")
    rng = np.random.default_rng(1)
    q0 = rng.normal(size=(3, 7))
    ctrl.reset(q0)
    one.reset(q0[1])
    for _ in range(20):
        y = rng.normal(size=(3, 7))
        u = ctrl.step(y, 0 * y, np.zeros((3, 7)), np.zeros((3, 7))).copy()
        u1 = one.step(y[1], 0 * y[1], np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(u[1], u1, atol=1e-12)


def test_one_tick_is_the_paper_update_written_by_hand():
    # exact inference on x: the precision-weighted mean of sensors and prediction; u its PD mode
    ms = _mass_spring()
    ctrl = ms.mass_spring_controller(2.0, 0.5, 3.0, Kp=7.0, Kd=1.5, sigma_y=0.2, sigma_x=0.05)
    ctrl.reset([0.3], [-0.1])
    A, B = ms.mass_spring_matrices(2.0, 0.5, 3.0, 1e-3)
    x_hat = A @ np.array([0.3, -0.1]) + B @ np.zeros(1)
    y = np.array([0.31, -0.05])
    u = ctrl.step([y[0]], [y[1]], [0.5], [0.0])
    x = (y / 0.2 + x_hat / 0.05) / (1 / 0.2 + 1 / 0.05)
    integral = 0.5 - 0.3
    np.testing.assert_allclose(ctrl.mu, x[:1], atol=1e-14)
    np.testing.assert_allclose(
        u, 3.0 * x[0] + 7.0 * (0.5 - x[0]) + 1.5 * (0.0 - x[1]) + 0.0 * integral, atol=1e-12
    )


def test_a_nonlinear_graph_gets_a_gauss_newton_tick():
    g = fgai.FactorGraph("pendulum")
    x, u = g.latent("x", 2), g.latent("u", 1)
    y_q, y_dq, x_hat, goal = (
        g.observed("y_q", 1),
        g.observed("y_dq", 1),
        g.given("x_hat", 2),
        g.given("q_g", 1),
    )
    g.gaussian(y_q, mean=x[:1], variance=1e-2, name="p(y_q|x)")
    g.gaussian(y_dq, mean=x[1:], variance=1e-2, name="p(y_dq|x)")
    g.gaussian(x, mean=x_hat, variance=1e-2, name="p(x)")

    def jac(s):
        out = np.zeros(s.shape[:-1] + (1, 2))
        out[..., 0, 0] = -4.9 * np.sin(s[..., 0])
        return out

    grav = fgai.Nonlinear(lambda s: 4.9 * np.cos(s[..., :1]), inputs=[x], jacobian=jac)
    g.gaussian(u, mean=20.0 * (goal - x[:1]) + grav, variance=1.0, name="p(u|x)")
    rule = {"x_hat": lambda b: np.array([b["x"][0] + 1e-3 * b["x"][1], b["x"][1]])}
    ctrl = GraphController(g, sensors={"y_q": "y_q", "y_dq": "y_dq"}, actions=("u",), inputs={"q_g": "goal"},
                           predict=rule, inference=Exact())  # fmt: skip
    ctrl.reset([0.2], [0.0])
    assert type(ctrl).__name__ == "NonlinearGraphController" and isinstance(ctrl, ControllerProtocol)
    u = ctrl.step([0.25], [0.1], [0.5])
    data = {"y_q": [0.25], "y_dq": [0.1], "x_hat": [0.2, 0.0], "q_g": [0.5]}
    mode = g.compile().mode(data)
    np.testing.assert_allclose(u, mode["u"], atol=1e-9)
    np.testing.assert_allclose(ctrl.spe, (0.25 - mode["x"][0]) ** 2 / 1e-2, rtol=1e-9)


def _graph(plan_latent=False):
    g = fgai.FactorGraph("toy")
    x, u = g.latent("x", 2), g.latent("u", 1)
    y_q, y_dq, goal = g.observed("y_q", 1), g.observed("y_dq", 1), g.given("goal", 1)
    g.gaussian(y_q, mean=x[:1], variance=1.0, name="p(y_q|x)")
    g.gaussian(y_dq, mean=x[1:], variance=1.0, name="p(y_dq|x)")
    g.gaussian(u, mean=goal - x[:1], variance=1.0, name="p(u|x)")
    if plan_latent:
        v = g.latent("v", 2)
        g.gaussian(v[:1], mean=u, variance=1.0, name="p(v0|u)")  # v[1] is pinned by nothing
    return g


def _roles(**change):
    roles = dict(
        sensors={"y_q": "y_q", "y_dq": "y_dq"}, actions=("u",), inputs={"goal": "goal"}, inference=Exact()
    )
    roles.update(change)
    return roles


def test_the_toy_graph_with_good_roles_builds():
    ctrl = GraphController(_graph(), **_roles()).reset([0.1], [0.0])
    u = ctrl.step([0.2], [0.0], [1.0])
    np.testing.assert_allclose(u, 1.0 - 0.2, atol=1e-12)  # x = the reading (no prior), u = goal - q


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(sensors={"goal": "y_q", "y_dq": "y_dq"}), "node 'goal' is given, not observed"),
        (dict(sensors={"y_q": "y_q"}), "no node takes y_dq"),
        (dict(actions=("u", "w")), "has no node 'w'"),
        (dict(inputs={"goal": "setpoint"}), "takes one of"),
        (dict(inference="exact"), "inference must be one of"),
        (dict(actions=()), "needs action latents"),
    ],
)
def test_bad_roles_are_named_errors(change, message):
    with pytest.raises(RoleError, match=message):
        GraphController(_graph(), **_roles(**change))


def test_an_undetermined_plan_is_named():
    with pytest.raises(RoleError, match="the plan is undetermined"):
        GraphController(_graph(plan_latent=True), **_roles(plan=("v",)))


def test_an_action_that_no_factor_touches_is_named():
    g = _graph()
    g.latent("w", 1)
    with pytest.raises(RoleError, match="no factor touches 'w'"):
        GraphController(g, **_roles(actions=("u", "w")))


def test_a_prediction_rule_of_the_wrong_shape_is_named():
    g = _graph()
    g.gaussian(g["x"], mean=g.given("x_hat", 2), variance=1.0, name="p(x)")
    with pytest.raises(
        RoleError, match=r"predict\['x_hat'\]: the rule returns shape \(1,\); 'x_hat' takes 2"
    ):
        GraphController(g, **_roles(predict={"x_hat": lambda b: b["x"][:1]}))


def test_a_given_input_without_a_role_is_named():
    g = _graph()
    g.gaussian(g["x"], mean=g.given("x_hat", 2), variance=1.0, name="p(x)")
    with pytest.raises(RoleError, match="given input 'x_hat' has no role"):
        GraphController(g, **_roles())


def test_register_controller_and_module_factory_reach_the_registry(monkeypatch):
    monkeypatch.setitem(sys.modules, "my_models", type(sys)("my_models"))
    sys.modules["my_models"].make = lambda: uaic_as_graph("paper-panda")
    name = resolve_controller("my_models:make")
    try:
        assert isinstance(make_controller(name, "panda"), GraphController)
        with pytest.raises(fgai.ModelError, match="registered already"):
            register_controller("uaic", lambda: None)
        with pytest.raises(fgai.ModelError, match="cannot import module 'nosuch'"):
            resolve_controller("nosuch:thing")
        with pytest.raises(fgai.ModelError, match="lacks the ControllerProtocol's reset, step"):
            make_controller(resolve_controller("os:getcwd"), "panda")
    finally:
        from factorgraph_ai.models import registry

        for key in ("my_models:make", "os:getcwd"):
            registry._REGISTRY.pop(key, None)


def test_fgai_panda_tracking_takes_module_factory(monkeypatch, capsys):
    from factorgraph_ai.cli import main

    monkeypatch.syspath_prepend(str(EXAMPLES))
    try:
        assert main(["panda", "tracking", "--controller", "mass_spring:panda_controller"]) == 0
    finally:
        from factorgraph_ai.models import registry

        registry._REGISTRY.pop("mass_spring:panda_controller", None)
    assert "rmse_after_4s" in capsys.readouterr().out


def test_descent_inference_with_an_unstable_rate_is_refused():
    with pytest.raises(fgai.DivergenceError, match="largest stable dt"):
        uaic_as_graph("paper-panda", kappa_mu=1e6)
    ctrl = GraphController(_graph(), **_roles(inference=Descent(100.0), action=ActionMode()))
    assert "registered" not in CONTROLLERS and ctrl.estimation_terms() == ["p(y_q|x)", "p(y_dq|x)"]


def test_a_rule_that_is_not_affine_runs_each_tick_on_the_last_beliefs():
    g = _graph()
    g.gaussian(g["x"], mean=g.given("x_hat", 2), variance=0.5, name="p(x)")
    ctrl = GraphController(g, **_roles(predict={"x_hat": lambda b: np.sin(b["x"])})).reset([0.4], [0.2])
    for y in (0.3, 0.1):
        before = ctrl.beliefs()["x"]
        ctrl.step([y], [0.0], [1.0])
        expected = (np.array([y, 0.0]) / 1.0 + np.sin(before) / 0.5) / (1.0 + 1 / 0.5)
        np.testing.assert_allclose(ctrl.beliefs()["x"], expected, atol=1e-14)
        np.testing.assert_allclose(ctrl.tick_data()["x_hat"], np.sin(before), atol=1e-15)
