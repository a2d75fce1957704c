"""Controllers say when they cannot work (issue 10): an unstable tick map at construction or
after precision learning, NaN or negative torque limits, non-finite reset states."""

import numpy as np
import pytest

import factorgraph_ai as fgai
from factorgraph_ai.models import AIC, UAIC
from factorgraph_ai.sims.arm2dof import simulate
from factorgraph_ai.sims.arm2dof.figure import GOAL


def test_a_rate_too_large_for_dt_is_refused_at_construction_with_the_largest_stable_dt():
    with pytest.raises(
        fgai.DivergenceError, match=r"latent 'mu'?'.*largest stable dt .* about ([0-9.e-]+) s"
    ) as err:
        AIC(preset="paper-2dof", kappa_mu=5000.0)
    limit = float(err.value.args[0].split("about ")[1].split(" s")[0])
    AIC(preset="paper-2dof", kappa_mu=5000.0, dt=0.95 * limit)  # just below the limit: builds
    with pytest.raises(fgai.DivergenceError):
        AIC(preset="paper-2dof", kappa_mu=5000.0, dt=1.05 * limit)


@pytest.mark.parametrize("make", [lambda: AIC(preset="paper-2dof"), lambda: UAIC(preset="paper-2dof")])
def test_the_paper_presets_build_stable_tick_maps(make):
    controller = make()
    radius, _ = controller._radius()
    assert radius < 1.0


@pytest.mark.parametrize("cls", [AIC, UAIC])
@pytest.mark.parametrize(
    "limits, words", [(np.nan, "NaN or inf"), (-1.0, "positive"), (0.0, "positive"), ("x", "text")]
)
def test_bad_torque_limits_are_refused(cls, limits, words):
    with pytest.raises(fgai.DataError, match=f"torque_limits.*{words}"):
        cls(preset="paper-2dof", torque_limits=limits)


@pytest.mark.parametrize("cls", [AIC, UAIC])
def test_non_finite_reset_states_are_refused(cls):
    controller = cls(preset="paper-2dof")
    with pytest.raises(fgai.DataError, match="reset: q0 contains NaN"):
        controller.reset([np.nan, 0.0])
    with pytest.raises(fgai.DataError, match="reset: dq0 contains NaN or inf"):
        controller.reset([0.0, 0.0], [np.inf, 0.0])


@pytest.mark.parametrize(
    "make",
    [
        lambda: AIC(preset="paper-2dof", learn_precision=True),
        lambda: UAIC(preset="paper-2dof", learn_precision=True),
        lambda: UAIC(preset="paper-2dof", variant="paper", learn_precision=True),
    ],
    ids=["AIC", "u-AIC matlab", "u-AIC paper"],
)
def test_precision_learning_on_the_paper_presets_stays_bounded(make):
    # before the rates were scaled to the learned precision, the rebuilt tick map crossed
    # spectral radius 1 at t = 2.0 s (AIC), 2.1 s (u-AIC, MATLAB) and 2.4 s (u-AIC, paper)
    controller = make()
    trajectory = simulate(controller, goal=GOAL, T=3.0)
    assert np.isfinite(trajectory.mu).all() and np.isfinite(trajectory.u).all()
    assert controller._radius()[0] < 1.0
    assert np.all(controller.sigma_y < 0.1)  # e^-3 of the configured 1 after 3 s of forgetting


@pytest.mark.parametrize("plant", ["arm2dof", "panda"])
@pytest.mark.parametrize("name", ["aic", "uaic"])
def test_a_variance_learned_down_to_the_sensors_keeps_the_tick_map_stable(plant, name):
    """The root cause, on both robots' presets: a learned variance 1e6 below its configuration
    (the encoders' true 1e-6 against the presets' 1) raises the curvature 1e6-fold. With the
    configured rates the tick map is then unstable; with the rates per unit of the configured
    precision (Controller._scaled_rates) its spectral radius stays where the configuration put it."""
    from factorgraph_ai.models import make_controller

    c = make_controller(name, plant, learn_precision=True)
    configured = c._radius()[0]
    c._configured_curvature = c._curvature()
    for key in ("sigma_y0", "sigma_y1"):
        c.sigma[key] = c.sigma[key] * 1e-6
    c.graph = c._build_graph()
    c.fe = c.graph.compile()
    c._build_tick()
    assert c._radius()[0] < 1.0 and c._radius()[0] <= max(configured, 1 - 1e-6) + 1e-6
    c._configured_curvature = None  # the configured rates on the learned graph: unstable
    c._build_tick()
    assert c._radius()[0] > 1.0


def test_the_u_aic_learned_variance_is_measured_against_its_filter_oracle():
    """The learner folds in (y_k - mu_k)^2 with mu_k the belief before tick k's update: an
    exponential filter of the readings with gain alpha per tick, so E (y - mu)^2 = 2 v / (2 - alpha)
    (v the true variance). With the rates per unit of configured precision, alpha =
    dt kappa (Pi_y0 + Pi_x0)_configured Pi_y0 / (Pi_y0 + Pi_x0)_learned ~ 0.4 on the Table I
    preset: the learned variance sits ~25 % above the truth. The seed's claim (within 10 %)
    is reported as measured by sims/faults/learning.py; this checks the measurement."""
    rng = np.random.default_rng(0)
    c = UAIC(preset="paper-2dof", variant="paper", learn_precision=dict(forgetting=0.99, every=20))
    c.reset(np.zeros(2))
    ratios = []
    for k in range(4000):
        c.step(rng.normal(0, 1e-3, 2), rng.normal(0, 1e-3, 2), np.zeros(2), np.zeros(2))
        if k >= 2000:
            ratios.append(c.sigma_y[0] / 1e-6)
    alpha = 1e-3 * 200.0 * 2.0 * (1e6 / np.mean(ratios)) / (1e6 / np.mean(ratios) + 1.0)
    assert np.mean(ratios) == pytest.approx(2 / (2 - alpha), rel=0.05)
    assert abs(np.mean(ratios) - 1.0) > 0.1  # so the within-10 % claim FAILS, by this much


def test_learned_variances_are_held_within_span_of_their_configuration():
    from factorgraph_ai.models.precision import PrecisionLearner

    learner = PrecisionLearner(np.array([1.0, 1.0]), forgetting=0.5, span=10.0)
    for _ in range(50):
        learner.update(np.array([0.0, 1e6]))
    assert np.allclose(learner.held(), [0.1, 10.0])
    with pytest.raises(fgai.DataError, match="span must be a number >= 1"):
        PrecisionLearner(np.ones(2), span=0.5)
