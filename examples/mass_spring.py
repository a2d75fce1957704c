"""A user's own generative model as a controller: each joint a mass-spring-damper.

    y_q      y_dq                 p(y_q | x), p(y_dq | x): the sensors see x = [q, q']
      \\     /
       [ x ] --- p(x) --- x_hat   x_hat = A mu_x + B mu_u: last tick's beliefs pushed through
         |                        the mass-spring-damper (the prediction rule)
      p(u|x) --- goal, goal', I   u ~ N(k q + Kp (goal - q) + Kd (goal' - q') + Ki I, sigma_u)
         |
       [ u ]

``GraphController`` turns it into a controller (exact mode of the beliefs each tick, the
action's mode given them) that runs wherever the paper's controllers run: ``simulate`` on the
2-DOF arm, the Gymnasium environments, and the Panda's commands::

    PYTHONPATH=examples fgai panda tracking --controller mass_spring:panda_controller
"""

from __future__ import annotations

import numpy as np

import factorgraph_ai as fgai
from factorgraph_ai.models import ActionMode, Exact, GraphController, Integral


def mass_spring_matrices(mass, damping, stiffness, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(A [2n, 2n], B [2n, n]) of one explicit Euler step of m q'' = u - k q - c q'."""
    m, c, k = (np.atleast_1d(np.asarray(v, float)) for v in (mass, damping, stiffness))
    n = m.size
    A = np.eye(2 * n)
    A[:n, n:] = dt * np.eye(n)
    A[n:, :n] = -dt * np.diag(k / m)
    A[n:, n:] -= dt * np.diag(c / m)
    B = np.vstack([np.zeros((n, n)), dt * np.diag(1.0 / m)])
    return A, B


def mass_spring_graph(
    n: int, stiffness, Kp, Kd, Ki, sigma_y=1e-3, sigma_x=1e-3, sigma_u=1.0
) -> fgai.FactorGraph:
    g = fgai.FactorGraph("mass-spring-damper")
    x, u = g.latent("x", 2 * n), g.latent("u", n)
    y_q, y_dq = g.observed("y_q", n), g.observed("y_dq", n)
    x_hat = g.given("x_hat", 2 * n)
    goal, goal_velocity, integral = g.given("goal", n), g.given("goal_velocity", n), g.given("I", n)
    g.gaussian(y_q, mean=x[:n], variance=sigma_y, name="p(y_q|x)")
    g.gaussian(y_dq, mean=x[n:], variance=sigma_y, name="p(y_dq|x)")
    g.gaussian(x, mean=x_hat, variance=sigma_x, name="p(x)")
    law = stiffness * x[:n] + Kp * (goal - x[:n]) + Kd * (goal_velocity - x[n:]) + Ki * integral
    g.gaussian(u, mean=law, variance=sigma_u, name="p(u|x)")
    return g


def mass_spring_controller(
    mass, damping, stiffness=0.0, Kp=50.0, Kd=10.0, Ki=0.0, dt=1e-3, **variances
) -> GraphController:
    n = np.atleast_1d(mass).size
    A, B = mass_spring_matrices(mass, damping, stiffness, dt)
    graph = mass_spring_graph(n, np.asarray(stiffness, float), Kp, Kd, Ki, **variances)
    return GraphController(
        graph,
        sensors={"y_q": "y_q", "y_dq": "y_dq"},
        actions=("u",),
        inputs={"goal": "goal", "goal_velocity": "goal_velocity"},
        predict={"x_hat": lambda b: A @ b["x"] + B @ b["u"]},
        integral=Integral("I"),
        inference=Exact(),
        action=ActionMode(),
        dt=dt,
    )


def arm_controller() -> GraphController:
    """For the 2-DOF arm: the diagonal of its inertia at rest and its joint friction as the
    masses and dampers; the integral takes up gravity, which this model does not know."""
    from factorgraph_ai.sims.arm2dof import Q0, Arm2DofParams
    from factorgraph_ai.sims.arm2dof.plant import mass_matrix

    arm = Arm2DofParams()
    mass = np.diag(mass_matrix(arm, np.array(Q0)))
    return mass_spring_controller(mass, np.array(arm.D), Kp=250.0, Kd=40.0, Ki=1.0)


def panda_controller() -> GraphController:
    """For the Panda: the diagonal of its inertia at the base pose and its joint damping, the
    paper's Panda gains (gravity is compensated by the simulator)."""
    from factorgraph_ai.models import load_preset
    from factorgraph_ai.sims.panda.controllers import panda_dynamics

    dyn = panda_dynamics()
    gains = load_preset("UAIC", "paper-panda")
    return mass_spring_controller(np.diag(dyn.inertia), dyn.damping, Kp=gains["Kp"], Kd=gains["Kd"])


def main(seconds: float = 5.0) -> dict:
    """The arm in ``simulate`` and the same model in the Gymnasium loop, to one goal."""
    import gymnasium as gym

    import factorgraph_ai.sims  # noqa: F401 - registers the environments
    from factorgraph_ai.sims.arm2dof import simulate

    goal = np.array([-0.2, 0.3])
    traj = simulate(arm_controller(), "analytic", goal=goal, T=seconds, seed=0)
    env = gym.make("fgai/Arm2Dof-v0")
    obs, info = env.reset(seed=0, options={"goal": goal})
    ctrl = arm_controller().reset(info["q"], info["dq"])
    for _ in range(int(seconds / 1e-3)):
        obs, reward, terminated, truncated, info = env.step(ctrl.step(obs[:2], obs[2:], goal))
    print(f"simulate: q = {traj.q[-1].round(4)}; Gymnasium: q = {info['q'].round(4)} (goal {goal})")
    return {"goal": goal, "simulate": traj, "gym_q": info["q"], "gym_mu": ctrl.mu.copy()}


if __name__ == "__main__":
    main()
