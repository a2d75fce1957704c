"""The README's quickstart: declare a scalar u-AIC, solve it exactly and by descent, check it
with GTSAM.

    goal, x_hat        y
        |   \\          |
     p(u|x)  p(x)    p(y|x)
        |      \\       |
        u ----- x -----+
"""

import factorgraph_ai as fgai


def main() -> dict:
    g = fgai.FactorGraph("scalar u-AIC")
    x, u = g.latent("x", 1), g.latent("u", 1)
    y, x_hat, goal = g.observed("y", 1), g.given("x_hat", 1), g.given("goal", 1)
    g.gaussian(y, mean=x, variance=1.0, name="p(y|x)")
    g.gaussian(x, mean=x_hat, variance=0.5, name="p(x)")
    g.gaussian(u, mean=2.0 * (goal - x), variance=0.1, name="p(u|x)")
    fe = g.compile()
    print(fe)
    data = {"y": [0.3], "x_hat": [0.1], "goal": [1.0]}
    mode = fe.mode(data)
    descended = fe.descend({"x": [0.0], "u": [0.0]}, data, rate=10.0, dt=1e-3, steps=5000)
    check = fgai.gtsam_check(g, data)
    print("mode:", mode, "\ndescend:", descended)
    print(check)
    return {"mode": mode, "descended": descended, "agrees": check.agrees(1e-8)}


if __name__ == "__main__":
    main()
