"""The hostile-input suite (issue 10): hypothesis generates bad types, shapes and values for every
public entry point (graph declaration, expressions, data, beliefs, noises, rates, Nonlinear
functions, controller arguments, command-line flags). Each input must end in a ModelError
subclass, or an exit code 2 with one line, or a correct result; never a raw numpy, LinAlg or
GTSAM exception, never a non-finite number returned as if it were a result.

Every input tried is counted by outcome; ``test_zz_counts`` checks and prints the totals
(run ``pytest tests/test_hostile.py -s`` to see them; docs/reliability.md quotes them).
"""

from __future__ import annotations

import collections
import contextlib
import io

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai
from factorgraph_ai.cli import main
from factorgraph_ai.models import AIC, UAIC

COUNTS: collections.Counter = collections.Counter()
EXAMPLES = settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck), database=None
)

#: values a hostile user passes where numbers belong: wrong types, shapes and values (and some
#: valid ones, which must then give a correct result)
BAD = st.one_of(
    st.none(),
    st.text(max_size=3),
    st.binary(max_size=2),
    st.booleans(),
    st.integers(-3, 3),
    st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(max_magnitude=10, allow_nan=False),
    st.lists(st.floats(-10, 10), max_size=4),
    st.lists(st.one_of(st.floats(-2, 2), st.text(max_size=1), st.none()), min_size=1, max_size=3),
    st.sampled_from(
        [
            [[1.0], [1.0, 2.0]],
            np.array([object()]),
            np.zeros((2, 2, 2)),
            np.zeros((3, 2)),
            np.array([]),
            [np.nan, 0.0],
            [np.inf, 1.0],
            [1e308, 1e308],
            [-1.0, -2.0],
            np.array(["a", "b"]),
            np.array([1 + 1j, 2.0]),
            {"a": 1},
            (1.0, 2.0),
            object(),
        ]
    ),
)


def _record(entry: str, call, check=None) -> None:
    """Run one hostile call and count its outcome; anything but a clear error or a checked,
    finite result fails the test."""
    try:
        with np.errstate(all="ignore"):
            result = call()
    except fgai.ModelError as exc:
        assert str(exc).strip(), f"{entry}: an empty error message"
        COUNTS[(entry, "clear error")] += 1
        return
    except Exception as exc:  # a raw crash
        COUNTS[(entry, "crash")] += 1
        raise AssertionError(f"{entry}: raw {type(exc).__name__}: {exc}") from exc
    ok = _finite(result) and (check is None or check(result))
    COUNTS[(entry, "result" if ok else "silent wrong")] += 1
    assert ok, f"{entry}: returned {result!r} without an error"


def _finite(result) -> bool:
    if isinstance(result, dict):
        return all(_finite(v) for v in result.values())
    if isinstance(result, (int, float, np.ndarray, np.generic)):
        return bool(np.all(np.isfinite(result)))
    return True


def _graph():
    g = fgai.FactorGraph("hostile")
    x = g.latent("x", 2)
    y = g.observed("y", 2)
    return g, x, y


def _compiled():
    g, x, y = _graph()
    g.gaussian(y, mean=x, variance=1.0, name="p(y|x)")
    g.gaussian(x, mean=0.0, variance=10.0, name="p(x)")
    return g.compile()


GOOD = {"y": np.array([0.5, -0.5])}
MODE = _compiled().mode(GOOD)


# -- graph declaration and expressions ----------------------------------------------------------------
@EXAMPLES
@given(BAD, st.sampled_from(["dim", "orders", "count", "name"]))
def test_node_declaration(value, field):
    kwargs = {"name": "z", "dim": 2, "orders": 1, "count": None, field: value}
    g = fgai.FactorGraph("nodes")
    _record(
        "node declaration",
        lambda: g.latent(kwargs["name"], kwargs["dim"], kwargs["orders"], kwargs["count"]) and 0.0,
    )


@EXAMPLES
@given(BAD, st.sampled_from(["mean", "variance", "precision", "covariance", "target"]))
def test_factor_declaration(value, field):
    g, x, y = _graph()
    kwargs = {"target": y, "mean": x, "variance": None if field in ("precision", "covariance") else 1.0}
    kwargs[field] = value
    _record("factor declaration", lambda: g.gaussian(**kwargs) and 0.0)


@EXAMPLES
@given(BAD, st.sampled_from(["mul", "div", "add", "sub", "matmul", "index"]))
def test_expression_arithmetic(value, op):
    g, x, y = _graph()
    ops = {
        "mul": lambda: x * value,
        "div": lambda: x / value,
        "add": lambda: x + value,
        "sub": lambda: value - x,
        "matmul": lambda: value @ x,
        "index": lambda: x[value],
    }

    def declare():
        g.gaussian(y, mean=ops[op](), variance=1.0, name="f")
        g.gaussian(x, mean=0.0, variance=1.0, name="p")
        return g.compile().mode(GOOD)

    _record("expression", declare)


# -- data, beliefs, rates ---------------------------------------------------------------------------------
@EXAMPLES
@given(BAD, st.sampled_from(["value", "gradient", "mode", "covariance"]))
def test_data(value, method):
    fe = _compiled()
    calls = {
        "value": lambda: fe.value({"x": [0.0, 0.0]}, {"y": value}),
        "gradient": lambda: fe.gradient({"x": [0.0, 0.0]}, {"y": value}),
        "mode": lambda: fe.mode({"y": value}),
        "covariance": lambda: fe.covariance({"y": value}),
    }
    _record("data", calls[method])


@EXAMPLES
@given(BAD)
def test_beliefs(value):
    fe = _compiled()
    _record("beliefs", lambda: fe.value({"x": value}, GOOD))


@EXAMPLES
@given(BAD, st.sampled_from(["rate", "dt", "steps"]))
def test_descent_rates(value, field):
    fe = _compiled()
    kwargs = {"rate": 0.1, "dt": 0.1, "steps": 10, field: value}

    def descend():
        out = fe.descend({"x": [0.0, 0.0]}, GOOD, **kwargs)
        assert np.all(np.abs(out["x"]) <= np.abs(MODE["x"]) + 1e-9)  # a stable descent never overshoots here
        return out

    _record("rates", descend)


@EXAMPLES
@given(BAD, st.booleans())
def test_nonlinear_functions(value, as_jacobian):
    g, x, y = _graph()
    if as_jacobian:
        mean = fgai.Nonlinear(lambda v: 2.0 * v, [x], jacobian=lambda v: value, name="h")
    else:
        mean = fgai.Nonlinear(lambda v: value, [x], name="h", dim=2)
    g.gaussian(y, mean=mean, variance=1.0)
    g.gaussian(x, mean=0.0, variance=1.0)
    _record("Nonlinear", lambda: g.compile().mode(GOOD))


# -- controllers -----------------------------------------------------------------------------------------
AIC_ARGS = [
    "kappa_mu",
    "kappa_a",
    "sigma_y0",
    "sigma_y1",
    "sigma_mu0",
    "dt",
    "torque_limits",
    "tau",
    "n_joints",
]
UAIC_ARGS = [
    "kappa_mu",
    "kappa_u",
    "sigma_y0",
    "sigma_u",
    "Kp",
    "Ki",
    "dt",
    "torque_limits",
    "integral_clamp",
]


@EXAMPLES
@given(BAD, st.sampled_from([(AIC, a) for a in AIC_ARGS] + [(UAIC, a) for a in UAIC_ARGS]))
def test_controller_arguments(value, cls_arg):
    cls, arg = cls_arg

    def run():
        controller = cls(preset="paper-2dof", **{arg: value})
        controller.reset([0.0] * controller.n)
        return controller.step(np.full(controller.n, 0.1), np.zeros(controller.n), np.full(controller.n, 0.5))

    _record("controller arguments", run)


@EXAMPLES
@given(BAD, st.sampled_from(["q0", "dq0", "y_q", "y_dq", "goal"]), st.sampled_from([AIC, UAIC]))
def test_controller_inputs(value, field, cls):
    controller = cls(preset="paper-2dof")

    def run():
        start = {"q0": [0.0, 0.0], "dq0": None}
        if field in start:
            start[field] = value
        controller.reset(start["q0"], start["dq0"])
        inputs = {"y_q": [0.1, 0.1], "y_dq": [0.0, 0.0], "goal": [0.5, 0.5], field: value}
        return controller.step(inputs["y_q"], inputs["y_dq"], inputs["goal"])

    _record("controller inputs", run)


# -- command-line flags -------------------------------------------------------------------------------------
FLAG_TEXT = st.one_of(
    st.sampled_from(["-5", "0", "1e3", "x", "", "nan", "-0", "2.5", "99999999999999999999", "--", " 3"]),
    st.text(alphabet="-0123456789.ex ", min_size=1, max_size=4),
)


@EXAMPLES
@given(
    FLAG_TEXT,
    st.sampled_from(["table1 --trials", "table1 --seed", "panda tracking --seed", "draw aic --joints"]),
)
def test_cli_flags(text, command):
    # every run is stopped before any simulation by an output path that cannot be written,
    # so a flag value argparse accepts must reach that check and fail in one line too
    argv = command.split() + [text]
    argv += ["--out", "/dev/null/x"] if command.startswith("draw") else ["--json", "/dev/null/x.json"]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
        except fgai.ModelError:
            code = 2  # an error of the model, raised before the command line's own handler
    lines = err.getvalue().strip().splitlines()
    outcome = "clear error" if code == 2 and len(lines) == 1 else "crash"
    COUNTS[("command-line flags", outcome)] += 1
    assert outcome == "clear error", (argv, code, lines)


def test_zz_counts():
    """The totals by entry point and outcome (this test runs last in the module)."""
    if not COUNTS:
        pytest.skip("run with the rest of the module")
    entries = sorted({entry for entry, _ in COUNTS})
    print("\nhostile inputs by entry point: clear error / correct result / crash / silent wrong")
    for entry in entries:
        row = [COUNTS[(entry, k)] for k in ("clear error", "result", "crash", "silent wrong")]
        print(f"  {entry:22s} {row[0]:4d} {row[1]:4d} {row[2]:4d} {row[3]:4d}")
    total = {
        k: sum(v for (_, o), v in COUNTS.items() if o == k)
        for k in ("clear error", "result", "crash", "silent wrong")
    }
    row = [total[k] for k in ("clear error", "result", "crash", "silent wrong")]
    print(f"  {'total':22s} {row[0]:4d} {row[1]:4d} {row[2]:4d} {row[3]:4d}")
    print(f"  inputs tried: {sum(COUNTS.values())}")
    assert total["crash"] == 0 and total["silent wrong"] == 0
