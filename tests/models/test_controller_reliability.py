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
)
def test_precision_learning_on_the_paper_presets_raises_naming_the_learned_sensors(make):
    # measured on the 20 s run: the rebuilt tick map crosses spectral radius 1 at t = 2.0 s
    # (AIC), 2.1 s (u-AIC, MATLAB variant) and 2.4 s (u-AIC, paper variant)
    with pytest.raises(fgai.DivergenceError, match="learned sensor variances sigma_y0=.*sigma_y1="):
        simulate(make(), goal=GOAL, T=3.0)


def test_learned_variances_are_held_within_span_of_their_configuration():
    from factorgraph_ai.models.precision import PrecisionLearner

    learner = PrecisionLearner(np.array([1.0, 1.0]), forgetting=0.5, span=10.0)
    for _ in range(50):
        learner.update(np.array([0.0, 1e6]))
    assert np.allclose(learner.held(), [0.1, 10.0])
    with pytest.raises(fgai.DataError, match="span must be a number >= 1"):
        PrecisionLearner(np.ones(2), span=0.5)
