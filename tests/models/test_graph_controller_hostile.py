"""Hostile input to GraphController, uaic_horizon, JointDynamics and the registry (found by an
independent probe): each gets a named ModelError instead of a raw numpy/Python crash or a silent
wrong plan."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai
from factorgraph_ai import models

FAST = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
NOT_SECONDS = st.one_of(
    st.floats(max_value=0.0),
    st.just(float("nan")),
    st.just(float("inf")),
    st.booleans(),
    st.text(max_size=3),
    st.none(),
)


def one_joint_graph():
    g = fgai.FactorGraph("one joint")
    x, u = g.latent("x", 2), g.latent("u", 1)
    y_q, y_dq, goal = g.observed("y_q", 1), g.observed("y_dq", 1), g.given("mu_g", 1)
    g.gaussian(y_q, mean=x[:1], variance=1.0, name="p(y_q|x)")
    g.gaussian(y_dq, mean=x[1:], variance=1.0, name="p(y_dq|x)")
    g.gaussian(x[:1], mean=goal, variance=1.0, name="p(x)")
    g.gaussian(u, mean=goal - x[:1], variance=1.0, name="p(u|x)")
    return g


ROLES = dict(sensors={"y_q": "y_q", "y_dq": "y_dq"}, actions=("u",), inputs={"mu_g": "goal"})


@pytest.mark.parametrize(
    "override, message",
    [
        (dict(sensors=None), "sensors must be a dict"),
        (dict(sensors="y_q"), "sensors must be a dict"),
        (dict(inputs=["mu_g"]), "inputs must be a dict"),
        (dict(actions="u"), r"write actions=\('u',\)"),
        (dict(actions=(1,)), "node names are strings"),
        (dict(plan=("x",)), "no latent is left to be a belief"),
        (dict(integral="I"), "integral must be one of Integral"),
        (dict(dt=True), "dt must be a positive number"),
    ],
)
def test_malformed_roles_are_role_errors(override, message):
    with pytest.raises(fgai.ModelError, match=message):
        models.GraphController(one_joint_graph(), **dict(ROLES, **override))


def test_a_missing_goal_is_named_not_a_compiler_error():
    c = models.GraphController(one_joint_graph(), **ROLES).reset(np.zeros((1, 1)))
    with pytest.raises(fgai.DataError, match="input 'goal' is None"):
        c.step(np.zeros((1, 1)), np.zeros((1, 1)), None)
    assert np.all(np.isfinite(c.step(np.zeros((1, 1)), np.zeros((1, 1)), np.ones((1, 1)))))


@FAST
@given(st.floats(-1e3, 0.0), st.floats(0.1, 10.0))
def test_an_inertia_that_is_not_positive_definite_is_refused(low, high):
    with pytest.raises(fgai.DataError, match="positive definite"):
        models.JointDynamics(np.diag([high, low])).discrete(0.01)


@pytest.mark.parametrize("inertia", [1.0, [1.0, 2.0], "M", np.ones((2, 3)), [[1.0, 2.0], [0.0, 1.0]]])
def test_an_inertia_that_is_no_mass_matrix_is_refused(inertia):
    with pytest.raises(fgai.DataError, match="JointDynamics.inertia"):
        models.JointDynamics(inertia).discrete(0.01)


@FAST
@given(NOT_SECONDS)
def test_a_step_that_is_no_positive_time_is_refused(h):
    with pytest.raises(fgai.DataError, match=r"step h \(s\) .*> 0"):
        models.JointDynamics(np.eye(2)).discrete(h)
    if h is None:  # plan_dt=None takes the default
        return
    with pytest.raises(fgai.DataError, match="plan_dt"):
        models.uaic_horizon(3, dynamics=models.JointDynamics(np.eye(7)), plan_dt=h)


@FAST
@given(st.floats(1e-3, 1.0), st.one_of(st.just(0.0), st.floats(1e-3, 2.0)))
def test_a_valid_inertia_discretises_to_the_exact_zero_order_hold(mass, damping):
    """Oracle: one joint, q'' = (u - d q') / m; the hold's velocity row is exp(-d h / m)."""
    h = 0.01
    A, B = models.JointDynamics([[mass]], damping=damping).discrete(h)
    decay = np.exp(-damping * h / mass)
    assert abs(A[1, 1] - decay) < 1e-9
    expected = h / mass if damping == 0 else (1 - decay) / damping
    assert abs(B[1, 0] - expected) < 1e-9 * max(1.0, expected)


@pytest.mark.parametrize("H", [True, 2.5, "3", 0, -1, None])
def test_a_horizon_that_is_no_whole_number_is_refused_not_truncated(H):
    with pytest.raises(models.RoleError, match="horizon H .*whole number"):
        models.uaic_horizon(H, dynamics=models.JointDynamics(np.eye(7)))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(dynamics="A, B"), "JointDynamics.* or a pair"),
        (dict(dynamics=(np.eye(14), "B")), "dynamics B"),
        (dict(predict_with_dynamics="yes"), "true or false"),
    ],
)
def test_malformed_horizon_options_are_named(kwargs, message):
    kwargs.setdefault("dynamics", models.JointDynamics(np.eye(7)))
    with pytest.raises(fgai.ModelError, match=message):
        models.uaic_horizon(3, **kwargs)


@pytest.mark.parametrize("spec", [None, 3, 1.5, ("os", "getcwd")])
def test_a_controller_spec_that_is_no_text_is_named(spec):
    with pytest.raises(fgai.ModelError, match="registry name or 'module:factory'"):
        models.resolve_controller(spec)


def test_a_factory_without_a_signature_is_named():
    name = models.resolve_controller("builtins:dict")
    with pytest.raises(fgai.ModelError, match="no signature"):
        models.make_controller(name, "panda")


@pytest.mark.parametrize("presets", [["panda"], "panda", 3])
def test_presets_that_are_no_mapping_are_named(presets):
    with pytest.raises(fgai.ModelError, match="presets must be a dict"):
        models.register_controller("hostile-presets", models.UAIC, presets=presets)


@pytest.mark.parametrize("feedforward", ["f", (1.0,), 3.0])
def test_a_feedforward_that_is_no_pair_is_named(feedforward):
    with pytest.raises(fgai.DataError, match="feedforward must be a pair"):
        models.make_controller("uaic-ff", "panda", feedforward=feedforward)


@FAST
@given(st.sampled_from(["nan", "neg"]), st.sampled_from(["x", "u"]))
def test_a_bad_descent_rate_names_its_latent(kind, latent):
    value = float("nan") if kind == "nan" else -1.0
    rate = {"x": 1.0, "u": 1.0, latent: value}
    g = one_joint_graph()
    fe = g.compile()
    with pytest.raises(fgai.DataError, match=f"descent rate of '{latent}'"):
        fe.layout.rate_vector(rate)


@FAST
@given(st.floats(-1e6, -1e-9))
def test_a_negative_integral_clamp_is_refused_not_applied(clamp):
    with pytest.raises(fgai.DataError, match="clamp must be >= 0"):
        models.make_controller("uaic", "panda", integral_clamp=clamp)
    with pytest.raises(fgai.DataError, match="clamp must be >= 0"):
        models.uaic_horizon(2, dynamics=models.JointDynamics(np.eye(7)), integral_clamp=clamp)
