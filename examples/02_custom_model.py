"""Your own controller: a u-AIC for a pendulum whose action has a PD law and the paper's
feed-forward prior p(u) = N(m g l cos(mu_q), sigma_ol), run in closed loop.

    x_hat            y_q, y_dq
      |                 |
    p(x) ---- x ---- p(y|x)
              |
      q_goal-p(u|x)   p(u) (gravity, nonlinear in x)
              |      /
              u -----
"""

import numpy as np

import factorgraph_ai as fgai

M, L, GRAVITY, FRICTION, H = 1.0, 0.5, 9.81, 0.05, 1e-3
KP, KD = 20.0, 2.0


def gravity(x):
    return M * GRAVITY * L * np.cos(x[..., :1])


def gravity_jacobian(x):
    jac = np.zeros(x.shape[:-1] + (1, 2))
    jac[..., 0, 0] = -M * GRAVITY * L * np.sin(x[..., 0])
    return jac


def pendulum_uaic() -> fgai.FactorGraph:
    g = fgai.FactorGraph("pendulum u-AIC with a gravity prior")
    x, u = g.latent("x", 2), g.latent("u", 1)
    y_q, y_dq = g.observed("y_q", 1), g.observed("y_dq", 1)
    x_hat, q_goal = g.given("x_hat", 2), g.given("q_goal", 1)
    g.gaussian(y_q, mean=x[:1], variance=1e-3, name="p(y_q|x)")
    g.gaussian(y_dq, mean=x[1:], variance=1e-3, name="p(y_dq|x)")
    g.gaussian(x, mean=x_hat, variance=[1e-2, 1e-2], name="p(x)")
    g.gaussian(u, mean=KP * (q_goal - x[:1]) - KD * x[1:], variance=100.0, name="p(u|x)")
    ff = fgai.Nonlinear(gravity, inputs=[x], jacobian=gravity_jacobian, name="m g l cos q")
    g.gaussian(u, mean=ff, variance=100.0, name="p(u)")
    return g


def main(seconds: float = 3.0) -> dict:
    fe = pendulum_uaic().compile()
    q, dq, u, belief = 0.0, 0.0, 0.0, np.zeros(2)
    goal = 0.5
    for _ in range(int(seconds / H)):
        x_hat = np.array([belief[0] + H * belief[1], belief[1]])
        mode = fe.mode(
            {"y_q": [q], "y_dq": [dq], "x_hat": x_hat, "q_goal": [goal]}, init={"x": belief, "u": [u]}
        )
        ddq = (u - M * GRAVITY * L * np.cos(q) - FRICTION * dq) / (M * L**2)
        q, dq = q + H * dq, dq + H * ddq  # the torque of the last tick acts now
        belief, u = mode["x"], float(mode["u"][0])
    print(f"after {seconds:g} s: q = {q:.4f} rad (goal {goal}; the gravity prior sags it)")
    return {"q": q, "goal": goal, "belief": belief}


if __name__ == "__main__":
    main()
