"""The paper's and the authors' hand-written update equations, typed from
shared/reference/original-settings.md. They live here only, as the reference that the
compiled graphs must reproduce."""

import numpy as np


def aic_reference(y_q, y_dq, goal, q0, kappa_mu=200.0, kappa_a=500.0, h=1e-3):
    """original-settings.md, 'The AIC as used for the 2-DOF results' (identity precisions)."""
    mu, mu_p, mu_pp = q0.copy(), np.zeros_like(q0), np.zeros_like(q0)
    u = np.zeros_like(q0)
    out = []
    for k in range(len(y_q)):
        g = goal[k]
        d_mu = mu_p - kappa_mu * (-(y_q[k] - mu) + (mu_p + mu - g))
        d_mu_p = mu_pp - kappa_mu * (-(y_dq[k] - mu_p) + (mu_p + mu - g) + (mu_pp + mu_p))
        d_mu_pp = -kappa_mu * (mu_pp + mu_p)
        u = u - h * kappa_a * ((y_dq[k] - mu_p) + (y_q[k] - mu))
        mu, mu_p, mu_pp = mu + h * d_mu, mu_p + h * d_mu_p, mu_pp + h * d_mu_pp
        out.append((mu.copy(), mu_p.copy(), u.copy()))
    return out


def uaic_matlab_reference(
    y_q,
    y_dq,
    goal,
    q0,
    kappa_mu=200.0,
    Kp=250.0,
    Kd=np.array([[100.0, 0], [20.0, 0]]),
    Ki=1.5,
    clamp=np.array([30.0, 3.0]),
    h=1e-3,
):
    """original-settings.md, 'The u-AIC as used for the 2-DOF results (authors' MATLAB variant)'."""
    mu, mu_p = q0.copy(), np.zeros_like(q0)
    mu_prev, mu_p_prev = mu.copy(), mu_p.copy()
    integral = np.zeros_like(q0)
    out = []
    for k in range(len(y_q)):
        g = goal[k]
        integral = np.minimum(integral + (g - mu), clamp)
        u = Kp * (g - mu) + Kd @ (0.0 - mu_p) + Ki * integral
        d_mu = mu_p - kappa_mu * (-(y_q[k] - mu) + (mu - mu_prev))
        d_mu_p = 0.0 - kappa_mu * (-(y_dq[k] - mu_p) + (mu - mu_prev) + (mu_p - mu_p_prev))
        mu_prev, mu_p_prev = mu.copy(), mu_p.copy()
        mu, mu_p = mu + h * d_mu, mu_p + h * d_mu_p
        out.append((mu.copy(), mu_p.copy(), u.copy()))
    return out


def uaic_paper_reference(
    y_q,
    y_dq,
    goal,
    goal_v,
    q0,
    sigma_y=1.0,
    sigma_x=(1.0, 1.0),
    kappa_mu=200.0,
    Kp=250.0,
    Kd=100.0,
    Ki=1.5,
    clamp=30.0,
    h=1e-3,
    prediction="predict-correct",
):
    """The paper's u-AIC: x_hat = [[I, I dt], [0, I]] mu_x (eq. euler_integration_a), one
    gradient step on mu_x per tick, mu_u = f* (its exact minimiser) on the updated belief.
    ``prediction``: the step starts from x_hat ("predict-correct") or from the belief ("belief")."""
    n = q0.shape[0]
    mu, mu_p = q0.copy(), np.zeros(n)
    integral = np.zeros(n)
    out = []
    for k in range(len(y_q)):
        g, gv = goal[k], goal_v[k]
        x_hat_q, x_hat_dq = mu + h * mu_p, mu_p
        integral = np.clip(integral + (g - mu), -clamp, clamp)
        if prediction == "predict-correct":
            mu, mu_p = x_hat_q, x_hat_dq
        # with mu_u at f*, the p(u|x) term adds nothing to dF/dmu_x
        grad_q = -(y_q[k] - mu) / sigma_y + (mu - x_hat_q) / sigma_x[0]
        grad_dq = -(y_dq[k] - mu_p) / sigma_y + (mu_p - x_hat_dq) / sigma_x[1]
        mu, mu_p = mu - h * kappa_mu * grad_q, mu_p - h * kappa_mu * grad_dq
        u = Kp * (g - mu) + Kd * (gv - mu_p) + Ki * integral
        out.append((mu.copy(), mu_p.copy(), u.copy()))
    return out
