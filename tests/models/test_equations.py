"""The compiled graphs reproduce the hand-written update equations to 1e-9 over 2000
ticks of a random, noisy input sequence."""

import numpy as np
import pytest

from factorgraph_ai.models import AIC, DEFAULT_PREDICTION, UAIC

from .reference import aic_reference, uaic_matlab_reference, uaic_paper_reference

TICKS = 2000


def random_inputs(seed, n=2):
    rng = np.random.default_rng(seed)
    t = np.arange(TICKS) * 1e-3
    y_q = -np.pi / 2 + 0.5 * np.sin(3 * t)[:, None] * np.ones(n) + rng.normal(0, 0.01, (TICKS, n))
    y_dq = 1.5 * np.cos(3 * t)[:, None] * np.ones(n) + rng.normal(0, 0.01, (TICKS, n))
    goal = np.where(t[:, None] < 1.0, [-0.2, 0.3], [0.4, -0.5])[:, :n]
    goal_v = rng.normal(0, 0.1, (TICKS, n))
    return y_q, y_dq, goal, goal_v


def run(controller, y_q, y_dq, goal, goal_v=None):
    controller.reset(np.full(y_q.shape[1], -np.pi / 2))
    out = []
    for k in range(len(y_q)):
        u = controller.step(y_q[k], y_dq[k], goal[k], None if goal_v is None else goal_v[k])
        out.append((controller.mu.copy(), controller.mu_p.copy(), u.copy()))
    return out


def assert_same(ours, ref, tol=1e-9):
    for k, (a, b) in enumerate(zip(ours, ref)):
        for x, y, what in zip(a, b, ("mu", "mu'", "u")):
            scale = 1.0 + np.max(np.abs(y))
            assert np.max(np.abs(x - y)) <= tol * scale, f"tick {k}: {what} differs: {x} vs {y}"


@pytest.mark.parametrize("seed", [0, 1])
def test_aic_matches_the_authors_equations(seed):
    y_q, y_dq, goal, _ = random_inputs(seed)
    ref = aic_reference(y_q, y_dq, goal, np.full(2, -np.pi / 2))
    assert_same(run(AIC(preset="paper-2dof"), y_q, y_dq, goal), ref)


@pytest.mark.parametrize("seed", [0, 1])
def test_uaic_matlab_variant_matches_the_script(seed):
    y_q, y_dq, goal, _ = random_inputs(seed)
    ref = uaic_matlab_reference(y_q, y_dq, goal, np.full(2, -np.pi / 2))
    assert_same(run(UAIC(preset="paper-2dof"), y_q, y_dq, goal), ref)


@pytest.mark.parametrize("prediction", ["belief", "predict-correct"])
@pytest.mark.parametrize("seed", [0, 1])
def test_uaic_paper_variant_matches_the_papers_equations(seed, prediction):
    y_q, y_dq, goal, goal_v = random_inputs(seed)
    ref = uaic_paper_reference(
        y_q, y_dq, goal, goal_v, np.full(2, -np.pi / 2), sigma_x=(0.5, 2.0), prediction=prediction
    )
    ctrl = UAIC(
        2,
        variant="paper",
        prediction=prediction,
        sigma_x0=0.5,
        sigma_x1=2.0,
        kappa_mu=200.0,
        Kp=250.0,
        Kd=100.0,
        Ki=1.5,
        integral_clamp=30.0,
    )
    assert_same(run(ctrl, y_q, y_dq, goal, goal_v), ref)


def test_batched_controller_equals_loop():
    y_q, y_dq, goal, goal_v = random_inputs(3)
    B = 4
    rng = np.random.default_rng(0)
    offsets = rng.normal(0, 0.1, (B, 2))
    for make in (
        lambda: AIC(preset="paper-2dof"),
        lambda: UAIC(preset="paper-2dof"),
        lambda: UAIC(2, Kp=50.0, Kd=10.0, Ki=0.1, smoothing=0.5, control_cost=2.0),
    ):
        batched = make().reset(np.full((B, 2), -np.pi / 2))
        singles = [make().reset(np.full(2, -np.pi / 2)) for _ in range(B)]
        for k in range(200):
            ub = batched.step(y_q[k] + offsets, y_dq[k] + offsets, goal[k] + offsets, goal_v[k] + offsets)
            for i, c in enumerate(singles):
                assert np.allclose(
                    ub[i],
                    c.step(
                        y_q[k] + offsets[i],
                        y_dq[k] + offsets[i],
                        goal[k] + offsets[i],
                        goal_v[k] + offsets[i],
                    ),
                    rtol=1e-12,
                    atol=1e-10,
                )
        assert np.allclose(batched.free_energy, [c.free_energy for c in singles])


def test_prediction_is_a_paper_variant_option_with_a_clear_error():
    from factorgraph_ai import DataError

    assert UAIC(2).prediction == DEFAULT_PREDICTION
    with pytest.raises(DataError, match="prediction must be one of"):
        UAIC(2, prediction="kalman")
    with pytest.raises(DataError, match="variant='paper' only"):
        UAIC(preset="paper-2dof", prediction="belief")
