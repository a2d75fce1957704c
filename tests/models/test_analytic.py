"""The paper's analytic results, each checked against the compiled models on random
parameters, with the paper's own numbers where it gives them.

1. AIC belief:   mu  -> (sigma_mu y + sigma_y mu_g - sigma_y mu') / (sigma_mu + sigma_y)      (eq. mu_convergence)
2. u-AIC belief: mu_x -> (sigma_x y + sigma_y x_hat) / (sigma_x + sigma_y), whatever the goal  (eq. mu_convergence_uAIC)
   and mu_u -> f*
3. action priors: feed-forward (eq. actions_openloop), control cost, smoothing
4. precision learning: biased for the AIC held away from its goal, unbiased for the u-AIC
5. the AIC as a PI controller when tau -> 0
7. GTSAM solves each controller's graph, at ticks of a closed-loop run, to the same mode
"""

import numpy as np
import pytest

import factorgraph_ai as fgai
from factorgraph_ai.models import AIC, UAIC, aic_graph, uaic_graph


def hold_and_minimise(fe, data, beliefs, free_slots):
    """Minimise the compiled (affine, quadratic) F over some packed entries, the others held.

    ``free_slots`` are (latent, order) pairs; one Newton step on a quadratic is exact:
    z_free <- z_free - H_ff^-1 dF/dz_free. (fe.mode(fixed=...) holds whole latents; the
    paper's eq. mu_convergence holds mu' while minimising over mu, one order of a latent.)
    """
    lay = fe.layout
    z, _ = fe.pack_beliefs(beliefs)
    grad = np.concatenate([fe.gradient(beliefs, data)[n] for n in lay.latent_names])
    idx = np.concatenate([np.arange(lay.nz)[lay.slot_slices[s]] for s in free_slots])
    h = fe.hessian()[np.ix_(idx, idx)]
    z = z.copy()
    z[idx] -= np.linalg.solve(h, grad[idx])
    return lay.unpack(z)


# -- 1. the AIC's biased belief ------------------------------------------------------------------


def aic_belief(y, mu_g, mu_p, sigma_y, sigma_mu):
    """eq. mu_convergence."""
    return (sigma_mu * y + sigma_y * mu_g - sigma_y * mu_p) / (sigma_mu + sigma_y)


def test_aic_belief_paper_numbers():
    """Collision figure, t = 4 s: y = -0.355, mu_g = -0.2, mu' = 0.053, unit variances -> -0.304."""
    fe = aic_graph(1, orders=2).compile()
    data = {"y_q": [-0.355], "y_dq": [0.0], "mu_g": [-0.2]}
    held = hold_and_minimise(fe, data, {"mu": [0.0, 0.053]}, [("mu", 0)])
    assert held["mu"][1] == 0.053
    assert abs(held["mu"][0] - (-0.304)) < 1e-3
    assert abs(held["mu"][0] - aic_belief(-0.355, -0.2, 0.053, 1.0, 1.0)) < 1e-12


@pytest.mark.parametrize("orders", [2, 3])
def test_aic_belief_random_parameters(orders):
    rng = np.random.default_rng(orders)
    for _ in range(25):
        sigma_y, sigma_mu = rng.uniform(0.05, 5.0, 2)
        y, mu_g, mu_p = rng.uniform(-2, 2, 3)
        fe = aic_graph(
            1,
            orders=orders,
            sigma_y0=sigma_y,
            sigma_y1=rng.uniform(0.1, 3),
            sigma_mu0=sigma_mu,
            sigma_mu1=rng.uniform(0.1, 3),
        ).compile()
        data = {"y_q": [y], "y_dq": [rng.normal()], "mu_g": [mu_g]}
        start = np.concatenate([[rng.normal(), mu_p], rng.normal(size=orders - 2)])
        held = hold_and_minimise(fe, data, {"mu": start}, [("mu", 0)])
        assert np.array_equal(held["mu"][1:], start[1:])
        assert held["mu"][0] == pytest.approx(aic_belief(y, mu_g, mu_p, sigma_y, sigma_mu), abs=1e-10)
        # dF/dmu = 0 there: the steady state of the paper's descent with mu' held, apart from
        # the motion term D mu = mu', which settles where kappa dF/dmu = mu', i.e. an offset
        # mu' / (kappa (1/sigma_y + 1/sigma_mu)) (2e-4 at the paper's kappa 200)
        kappa = 200.0
        dt = 1.0 / (kappa * (1 / sigma_y + 1 / sigma_mu))  # one step lands on the steady state
        rate = np.zeros(orders)
        rate[0] = kappa
        start[2:] = 0.0  # D mu' = mu'': mu' stays held only if mu'' = 0
        b = fe.descend({"mu": start}, data, rate={"mu": rate}, dt=dt * 0.5, steps=200)
        offset = mu_p / (kappa * (1 / sigma_y + 1 / sigma_mu))
        assert b["mu"][0] == pytest.approx(aic_belief(y, mu_g, mu_p, sigma_y, sigma_mu) + offset, abs=1e-10)


def test_aic_controller_belief_on_a_blocked_arm():
    """The Table I AIC (kappa_mu 200) on a joint held at y = -0.355 with goal -0.2: its belief
    settles on eq. mu_convergence of its own mu', up to the motion-term offset above, and
    mu' itself settles near the paper's 0.053 (at steady state (mu_g - y) / (3 + 3/kappa) = 0.0515)."""
    ctrl = AIC(1, kappa_mu=200.0, kappa_a=500.0).reset(np.array([-0.355]))
    for _ in range(8000):
        ctrl.step(np.array([-0.355]), np.array([0.0]), np.array([-0.2]))
    mu, mu_p = float(ctrl.mu[0]), float(ctrl.mu_p[0])
    assert mu_p == pytest.approx(0.155 / (3 + 3 / 200.0), abs=1e-6)
    assert mu == pytest.approx(aic_belief(-0.355, -0.2, mu_p, 1.0, 1.0) + mu_p / 400.0, abs=1e-6)
    assert abs(mu - (-0.304)) < 1e-3


# -- 2. the u-AIC's unbiased belief ---------------------------------------------------------------


def random_uaic(rng, **extra):
    p = dict(
        sigma_y0=rng.uniform(0.1, 3),
        sigma_y1=rng.uniform(0.1, 3),
        sigma_x0=rng.uniform(0.1, 3),
        sigma_x1=rng.uniform(0.1, 3),
        sigma_u=rng.uniform(0.1, 3),
        Kp=rng.uniform(0.5, 4),
        Kd=rng.uniform(0.0, 2),
        Ki=rng.uniform(0.0, 1),
    )
    p.update(extra)
    return p


def f_star(p, x, goal, goal_dot, integral):
    return p["Kp"] * (goal - x[0]) + p["Kd"] * (goal_dot - x[1]) + p["Ki"] * integral


def test_uaic_belief_is_the_sensor_prediction_average_whatever_the_goal():
    rng = np.random.default_rng(2)
    for _ in range(20):
        p = random_uaic(rng)
        fe = uaic_graph(1, variant="paper", **p).compile()
        y = rng.uniform(-2, 2, 2)
        x_hat = rng.uniform(-2, 2, 2)
        sy, sx = np.array([p["sigma_y0"], p["sigma_y1"]]), np.array([p["sigma_x0"], p["sigma_x1"]])
        expected = (sx * y + sy * x_hat) / (sx + sy)  # eq. mu_convergence_uAIC, per component
        beliefs = []
        for goal in rng.uniform(-3, 3, 4):
            data = {
                "y_q": y[:1],
                "y_dq": y[1:],
                "x_hat": x_hat,
                "mu_g": [goal],
                "mu_g_dot": [rng.normal()],
                "I": [rng.normal()],
            }
            m = fe.mode(data)
            assert m["x"] == pytest.approx(expected, abs=1e-12)
            assert m["u"][0] == pytest.approx(
                f_star(p, m["x"], goal, data["mu_g_dot"][0], data["I"][0]), abs=1e-12
            )
            # the paper's gradient flow on mu_x and mu_u converges to the same point
            lam = np.linalg.eigvalsh(fe.hessian())
            dt, rate = 1e-3, 1.0 / (1e-3 * lam.max())  # dt * rate * curvature <= 1: stable
            steps = int(40 * lam.max() / lam.min()) + 100
            b = fe.descend({"x": [0.0, 0.0], "u": [0.0]}, data, rate=rate, dt=dt, steps=steps)
            assert b["x"] == pytest.approx(expected, abs=1e-8)
            assert b["u"] == pytest.approx(m["u"], abs=1e-8)
            beliefs.append(b["x"])
        assert np.ptp(np.array(beliefs), axis=0).max() < 1e-8  # no goal moved mu_x


def test_uaic_controller_belief_ignores_the_goal_and_the_aic_does_not():
    """Same noisy readings, two different goals: the u-AIC's belief sequences are identical,
    the AIC's are not (its goal prior pulls the belief)."""
    rng = np.random.default_rng(3)
    ticks = 1500
    t = np.arange(ticks) * 1e-3
    y_q = 0.3 * np.sin(2 * t) + rng.normal(0, 0.01, ticks)
    y_dq = 0.6 * np.cos(2 * t) + rng.normal(0, 0.01, ticks)
    runs = {}
    for name, make in (
        ("uaic", lambda: UAIC(1, variant="paper", Kp=30.0, Kd=5.0, Ki=0.1, integral_clamp=10.0)),
        ("aic", lambda: AIC(1)),
    ):
        for goal in (-1.0, 1.5):
            c = make().reset(np.zeros(1))
            runs[name, goal] = np.array(
                [(c.step([y_q[k]], [y_dq[k]], [goal]), c.mu.copy())[1] for k in range(ticks)]
            )
    assert np.array_equal(runs["uaic", -1.0], runs["uaic", 1.5])
    assert np.abs(runs["aic", -1.0] - runs["aic", 1.5]).max() > 0.5


# -- 3. the action priors -------------------------------------------------------------------------


def weighted(pairs):
    """Precision-weighted average of (mean, variance) pairs: the mode of a product of Gaussians."""
    return sum(m / s for m, s in pairs) / sum(1 / s for _, s in pairs)


def test_action_priors_closed_forms_with_the_state_held():
    rng = np.random.default_rng(4)
    for _ in range(20):
        p = random_uaic(rng)
        s_u = p["sigma_u"]
        s_ol, s_cc, s_p = rng.uniform(0.1, 3, 3)
        x = rng.uniform(-1, 1, 2)
        base = {
            "y_q": [rng.normal()],
            "y_dq": [rng.normal()],
            "x_hat": rng.normal(size=2),
            "mu_g": [rng.normal()],
            "mu_g_dot": [rng.normal()],
            "I": [rng.normal()],
        }
        fs = f_star(p, x, base["mu_g"][0], base["mu_g_dot"][0], base["I"][0])
        f_ol, u_p = rng.normal(), rng.normal()

        def u_mode(data, **ext):
            return uaic_graph(1, variant="paper", **p, **ext).compile().mode(data, fixed={"x": x})["u"][0]

        # feed-forward, eq. actions_openloop: (f_ol sigma_u + f* sigma_ol) / (sigma_ol + sigma_u)
        ff = u_mode({**base, "u_ol": [f_ol]}, feedforward=(lambda *a: None, s_ol))
        assert ff == pytest.approx((f_ol * s_u + fs * s_ol) / (s_ol + s_u), abs=1e-12)
        # the same prior with an affine mean of the state inside the graph: f_ol(mu_x) = A mu_x + b
        a, b = rng.normal(size=(1, 2)), rng.normal(size=1)
        ff_affine = u_mode(base, feedforward=((a, b), s_ol))
        assert ff_affine == pytest.approx(((a @ x + b)[0] * s_u + fs * s_ol) / (s_ol + s_u), abs=1e-12)
        # control cost: f* sigma_cc / (sigma_cc + sigma_u)
        cc = u_mode(base, control_cost=s_cc)
        assert cc == pytest.approx(fs * s_cc / (s_cc + s_u), abs=1e-12)
        # smoothing: (f* sigma_p + u_p sigma_u) / (sigma_p + sigma_u)
        sm = u_mode({**base, "u_p": [u_p]}, smoothing=s_p)
        assert sm == pytest.approx((fs * s_p + u_p * s_u) / (s_p + s_u), abs=1e-12)
        # all three at once: the precision-weighted average of the four means
        every = u_mode(
            {**base, "u_ol": [f_ol], "u_p": [u_p]},
            feedforward=(lambda *a: None, s_ol),
            control_cost=s_cc,
            smoothing=s_p,
        )
        assert every == pytest.approx(weighted([(fs, s_u), (f_ol, s_ol), (0.0, s_cc), (u_p, s_p)]), abs=1e-12)


def frozen_run(ctrl, y_q, goal, ticks):
    ctrl.reset(np.array([y_q]))
    us = [ctrl.step(np.array([y_q]), np.array([0.0]), np.array([goal])).copy() for _ in range(ticks)]
    return np.array(us)[:, 0]


def controller_f_star(ctrl, goal):
    """f* at the controller's current beliefs and integral (its gains are per joint)."""
    g = ctrl.gains
    return float(
        g["Kp"][0] * (goal - ctrl.mu[0]) + g["Kd"][0] * (0.0 - ctrl.mu_p[0]) + g["Ki"][0] * ctrl.integral[0]
    )


def test_action_descend_converges_to_the_closed_forms_on_a_frozen_input():
    """UAIC(action="descend"): mu_u follows -kappa_u dF/dmu_u each tick; on a frozen input it
    settles on the same closed forms (the integral saturates at its clamp, so f* is constant)."""
    rng = np.random.default_rng(5)
    for _ in range(4):
        p = random_uaic(rng)
        s_u, (s_ol, s_cc, s_p) = p["sigma_u"], rng.uniform(0.2, 3, 3)
        y_q, goal, f_ol = rng.uniform(-1, 1), rng.uniform(-1, 1) + 2.0, rng.normal()
        common = dict(variant="paper", action="descend", integral_clamp=0.05, **p)

        def settle(**ext):
            s_ext = {"feedforward": s_ol, "control_cost": s_cc, "smoothing": s_p}
            precision = 1 / s_u + sum(1 / s_ext[k] for k in ext)
            ctrl = UAIC(1, kappa_u=0.2 / (1e-3 * precision), **common, **ext)  # 0.2 of the way per tick
            u = frozen_run(ctrl, y_q, goal, 400)
            assert abs(ctrl.mu[0] - y_q) < 1e-12 and abs(ctrl.mu_p[0]) < 1e-12  # the belief sits on y
            return u[-1], controller_f_star(ctrl, goal)

        u, fs = settle(feedforward=(lambda mu, dmu, g, gv: np.full(1, f_ol), s_ol))
        assert u == pytest.approx((f_ol * s_u + fs * s_ol) / (s_ol + s_u), abs=1e-9)
        u, fs = settle(control_cost=s_cc)
        assert u == pytest.approx(fs * s_cc / (s_cc + s_u), abs=1e-9)
        # smoothing's u_p is the previous action, so it settles on f* itself
        u, fs = settle(smoothing=s_p)
        assert u == pytest.approx(fs, abs=1e-9)


def test_smoothing_is_a_first_order_filter_tick_by_tick():
    """action="mode": each tick mu_u = (f*_k sigma_p + u_{k-1} sigma_u) / (sigma_p + sigma_u), the
    closed form above with u_p the action of the previous tick."""
    rng = np.random.default_rng(6)
    p = random_uaic(rng)
    s_p = 0.3
    ctrl = UAIC(1, variant="paper", smoothing=s_p, integral_clamp=2.0, **p).reset(np.zeros(1))
    u_prev = 0.0
    for k in range(300):
        goal = 0.5 if k < 150 else -0.5
        mu_before, integral_before = ctrl.mu.copy(), ctrl.integral.copy()
        u = ctrl.step(rng.normal(0.1, 0.05, 1), rng.normal(0, 0.05, 1), np.array([goal]))[0]
        # the paper variant acts on the updated belief; the integral was advanced from the old one
        assert np.allclose(ctrl.integral, np.clip(integral_before + goal - mu_before, -2, 2))
        fs = controller_f_star(ctrl, goal)
        assert u == pytest.approx((fs * s_p + u_prev * p["sigma_u"]) / (s_p + p["sigma_u"]), abs=1e-10)
        u_prev = u


# -- 4. biased precision learning -----------------------------------------------------------------

NOISE_STD = 0.1  # true sensor variance 0.01


def learned_variance_ratio(ctrl, ticks=20000, average=10000, seed=0):
    """Plant frozen at q = 0 (a blocked joint), goal 1; noisy readings, learning on. Returns
    the learned sigma_y (averaged over the last ``average`` ticks) over the true variance,
    for [position, velocity]."""
    rng = np.random.default_rng(seed)
    ctrl.reset(np.zeros(1))
    acc = np.zeros(2)
    for k in range(ticks):
        ctrl.step(rng.normal(0, NOISE_STD, 1), rng.normal(0, NOISE_STD, 1), np.array([1.0]))
        if k >= ticks - average:
            acc += ctrl.sigma_y[:, 0]
    return acc / average / NOISE_STD**2


def test_precision_learning_biased_for_the_aic_unbiased_for_the_uaic():
    """dF/dsigma_y = 0 gives sigma_y = mean (y - mu)^2: the variance around the belief.

    AIC: its belief sits between y and the goal (eq. mu_convergence), so (y - mu)^2 holds the
    squared bias b^2 on top of the noise. In the scalar analysis b = sigma_y d / (sigma_mu + sigma_y)
    (d = goal distance), so sigma_y = b(sigma_y)^2 + sigma_true: a fixed point near the true
    variance exists only when the goal prior is loose, sigma_mu > ~2 d std (0.2 here). With the
    paper's sigma_mu = 1 the AIC ends only ~10 % high; with a confident goal prior,
    sigma_mu = 0.1, the estimate runs away toward d^2: ~78x the true variance.

    u-AIC: the learner uses y_k - mu_k with mu_k the belief before tick k's update, which has
    not seen the noise n_k. The belief is an exponential filter of y with gain
    alpha = dt kappa_mu / sigma_y, so mu_k carries its own error of variance alpha v / (2 - alpha),
    independent of n_k: E (y - mu)^2 = 2 v / (2 - alpha), and the fixed point is
    sigma_y = v + dt kappa_mu / 2. The estimate is systematically HIGH by dt kappa_mu / (2 v):
    2.5 % at kappa_mu = 0.5 (measured ~1.6 % +- 1.5 % over seeds), well inside 10 %.

    Rates: dt kappa_mu / sigma_y = 0.05 per tick at the true variance (stable).
    """
    learn = dict(forgetting=0.999, every=100)
    aic = learned_variance_ratio(
        AIC(1, kappa_mu=0.5, kappa_a=1.0, sigma_mu0=0.1, sigma_mu1=0.1, learn_precision=learn)
    )
    uaic = learned_variance_ratio(UAIC(1, variant="paper", kappa_mu=0.5, Kp=1.0, learn_precision=learn))
    assert aic[0] > 2.0, aic  # the position variance is learned around a biased belief
    assert abs(uaic[0] - 1.0) < 0.10, uaic
    assert abs(uaic[0] - (1 + 1e-3 * 0.5 / (2 * NOISE_STD**2))) < 0.05  # the predicted +2.5 %
    assert abs(uaic[1] - 1.0) < 0.10, uaic  # the velocity sensor too


# -- 5. the AIC as a PI controller ------------------------------------------------------------------

H = 1e-3


def mass_damper(controller_step, goal=1.0, seconds=3.0, m=1.0, b=2.0):
    """m q'' = u - b q', explicit Euler (h = 1 ms), the torque of tick k applied at tick k+1 as in
    the paper's simulations; noise-free readings. Returns the torque sequence."""
    q, dq, u = 0.0, 0.0, 0.0
    us = []
    for _ in range(int(round(seconds / H))):
        u_next = float(controller_step(np.array([q]), np.array([dq]), np.array([goal]))[0])
        q, dq = q + H * dq, dq + H * (u - b * dq) / m
        u = u_next
        us.append(u)
    return np.array(us)


def pi_controller(kp, ki):
    """u' = Ki e + Kp e', e = mu_g - y, e' = -y_dq for a fixed goal (the incremental form of a PI).
    It starts one tick late: the AIC's belief starts on the reading, mu = q(0), so its first
    action increment is zero; from the second tick on its belief sits on the goal."""
    state = {"u": 0.0, "k": 0}

    def step(y_q, y_dq, goal):
        if state["k"] > 0:
            state["u"] += H * (ki * (goal[0] - y_q[0]) - kp * y_dq[0])
        state["k"] += 1
        return np.array([state["u"]])

    return step


def aic_vs_pi(tau, rng):
    kp, ki = rng.uniform(4, 12), rng.uniform(1, 4)  # P = kappa_a Pi_y1, I = kappa_a Pi_y0
    kappa_a = rng.uniform(2, 10)
    pi_y0, pi_y1 = ki / kappa_a, kp / kappa_a
    # the goal prior's curvature on mu is ~1/tau^2: kappa_mu dt / tau^2 = 1 lands the belief on
    # its steady state in one tick (stable: below 2)
    ctrl = AIC(
        1, tau=tau, kappa_mu=tau**2 / H, kappa_a=kappa_a, sigma_y0=1 / pi_y0, sigma_y1=1 / pi_y1, dt=H
    ).reset(np.zeros(1))
    u_aic = mass_damper(ctrl.step)
    u_pi = mass_damper(pi_controller(kp, ki))
    # tolerance from tau: the belief's steady state is mu - mu_g = tau^2 sigma_mu0 Pi_y0 (y - mu_g)
    # to first order, and mu' = kappa_mu tau Pi_y1 y_dq = tau^3 / dt Pi_y1 y_dq; each tick the two
    # laws differ by dt kappa_a (Pi_y0 |mu - mu_g| + Pi_y1 |mu'|); summed over T seconds (|e| <= 1,
    # |y_dq| <= 1 on this response) and with a factor 5 for the closed loop feeding it back:
    seconds = len(u_aic) * H
    bound = 5 * kappa_a * seconds * tau**2 * (pi_y0**2 + pi_y1**2 * tau / H)
    return np.abs(u_aic - u_pi).max(), bound, np.abs(u_pi).max()


def test_aic_is_a_pi_controller_when_tau_goes_to_zero():
    rng = np.random.default_rng(7)
    for _ in range(3):
        diff, bound, peak = aic_vs_pi(1e-3, rng)
        assert peak > 0.5  # a real step response (goal 1 rad), not a trivial one
        assert diff < bound, (diff, bound)
        assert diff < 1e-4 * peak
    # and the agreement comes from tau: ten times larger tau, far larger difference
    rng = np.random.default_rng(8)
    small, _, _ = aic_vs_pi(1e-3, rng)
    rng = np.random.default_rng(8)
    large, _, _ = aic_vs_pi(1e-2, rng)
    assert large > 10 * small


# -- 7. GTSAM solves each controller's graph to the same mode ---------------------------------------


def arm_run(ctrl, ticks, check_ticks, seed):
    """Two decoupled damped double integrators (q'' = u - 3 q'), noisy sensors, closed loop;
    at the chosen ticks, the graph's data of that tick are rebuilt from the controller."""
    rng = np.random.default_rng(seed)
    q, dq, u = np.array([-0.5, 0.3]), np.zeros(2), np.zeros(2)
    goal, goal_velocity = np.array([0.4, -0.2]), np.array([0.1, -0.1])
    ctrl.reset(q.copy())
    found = []
    for k in range(ticks):
        y_q, y_dq = q + rng.normal(0, 1e-3, 2), dq + rng.normal(0, 1e-3, 2)
        u_next = ctrl.step(y_q, y_dq, goal, goal_velocity)
        q, dq = q + H * dq, dq + H * (u - 3.0 * dq)
        u = u_next.copy()
        if k in check_ticks:
            data = ctrl.tick_data()
            assert np.array_equal(data["y_q"], y_q) and np.array_equal(data["mu_g"], goal)
            found.append((k, data))
    return found


CONTROLLERS = {
    "AIC": lambda: AIC(preset="paper-2dof"),
    "UAIC matlab": lambda: UAIC(preset="paper-2dof"),
    "UAIC paper + feed-forward, control cost, smoothing": lambda: UAIC(
        2,
        variant="paper",
        Kp=50.0,
        Kd=10.0,
        Ki=0.5,
        integral_clamp=5.0,
        control_cost=5.0,
        smoothing=0.5,
        feedforward=(lambda mu, dmu, goal, goal_velocity: 0.3 * np.cos(mu), 2.0),
    ),
    "UAIC paper + affine feed-forward": lambda: UAIC(
        2,
        variant="paper",
        Kp=50.0,
        Kd=10.0,
        Ki=0.5,
        integral_clamp=5.0,
        control_cost=5.0,
        smoothing=0.5,
        feedforward=((np.array([[1.0, 0.0, 0.2, 0.0], [0.0, 1.0, 0.0, 0.2]]), np.array([0.1, -0.1])), 2.0),
    ),
}


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_gtsam_agrees_with_the_controllers_graph_during_a_run(name):
    ctrl = CONTROLLERS[name]()
    rng = np.random.default_rng(list(CONTROLLERS).index(name))
    ticks = set(int(k) for k in rng.choice(np.arange(1, 300), 5, replace=False))
    found = arm_run(ctrl, 300, ticks, seed=9)
    assert len(found) == 5
    if name.startswith("UAIC paper"):
        assert {"u_p", "I", "x_hat"} <= set(found[0][1])
    for k, data in found:
        check = fgai.gtsam_check(ctrl.graph, data)
        ours = ctrl.fe.mode(data)
        for latent, value in ours.items():
            assert np.abs(check.gtsam_mode[latent] - value).max() <= 1e-8, (k, latent)
            cov = check.ours_covariance[latent]
            assert np.abs(check.gtsam_covariance[latent] - cov).max() <= 1e-8 * (1 + np.abs(cov).max())
