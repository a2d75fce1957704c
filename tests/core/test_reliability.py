"""Nothing silent in the core (issue 10): NaN and inf refused where they enter, Nonlinear outputs
checked for shape, divergence caught when the step is built, solvers that say when they stop,
and bad types named as the input they are."""

import numpy as np
import pytest

import factorgraph_ai as fgai


def _scalar_graph():
    g = fgai.FactorGraph("scalar")
    x = g.latent("x", 1)
    y = g.observed("y", 1)
    return g, x, y


# -- class 2: NaN and inf -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make_mean",
    [lambda x: np.nan, lambda x: np.nan * x, lambda x: x * np.inf, lambda x: x + np.array([np.nan])],
)
def test_nan_constants_and_coefficients_are_refused_at_declaration(make_mean):
    g, x, y = _scalar_graph()
    with pytest.raises(fgai.DataError, match="NaN or inf"):
        g.gaussian(y, mean=make_mean(x), variance=1.0, name="p(y|x)")


def test_a_nan_mean_names_the_factor():
    g, x, y = _scalar_graph()
    with pytest.raises(fgai.DataError, match="factor 'p\\(y\\|x\\)': mean contains NaN"):
        g.gaussian(x, mean=np.nan, variance=1.0, name="p(y|x)")


@pytest.mark.parametrize("divisor", [0, 0.0, [0.0], np.array([1.0, 0.0])])
def test_division_by_zero_is_refused(divisor):
    g = fgai.FactorGraph("div")
    x = g.latent("x", 2 if np.ndim(divisor) and np.size(divisor) == 2 else 1)
    with pytest.raises(fgai.DataError, match="by zero"):
        x / divisor


def _nonlinear_mode(fn, dim=None, jacobian=None, batch=False):
    g, x, y = _scalar_graph()
    g.gaussian(y, mean=fgai.Nonlinear(fn, [x], jacobian=jacobian, name="h", dim=dim), variance=1.0)
    g.gaussian(x, mean=0.0, variance=10.0)
    data = {"y": np.ones((3, 1)) if batch else np.ones(1)}
    return g.compile().mode(data)


def test_a_nonlinear_that_ignores_the_batch_axis_is_a_dimension_error():
    with pytest.raises(
        fgai.DimensionError, match=r"Nonlinear h\(x\) returned shape \(1,\) for inputs of shape"
    ):
        _nonlinear_mode(lambda x: np.sin(x[0:1]) if x.ndim == 1 else np.sin(x[0]), dim=1, batch=True)


def test_a_nonlinear_of_the_wrong_dimension_is_a_dimension_error():
    with pytest.raises(fgai.DimensionError, match=r"returned shape \(2,\).*must return \(1,\)"):
        _nonlinear_mode(lambda x: np.concatenate([x, x], axis=-1), dim=1)


def test_nonfinite_nonlinear_outputs_and_jacobians_are_errors():
    with pytest.raises(fgai.DataError, match=r"Nonlinear h\(x\) returned NaN or inf"):
        _nonlinear_mode(lambda x: np.full(x.shape, np.nan), dim=1)
    with pytest.raises(fgai.DimensionError, match="Jacobian of Nonlinear h"):
        _nonlinear_mode(np.sin, jacobian=lambda x: np.ones((2, 2)))
    with pytest.raises(fgai.DataError, match="Jacobian of Nonlinear h.*NaN"):
        _nonlinear_mode(np.sin, jacobian=lambda x: np.full(x.shape + (1,), np.nan))


# -- class 3: divergence ---------------------------------------------------------------------------
def test_descend_too_fast_names_the_latent_and_the_largest_stable_dt():
    g, x, y = _scalar_graph()
    g.gaussian(y, mean=x, variance=0.01)  # curvature 100
    fe = g.compile()
    with pytest.raises(fgai.DivergenceError, match=r"latent 'x'.*largest stable dt is 0\.02\b"):
        fe.descend({"x": [0.0]}, {"y": [1.0]}, rate=1.0, dt=0.021, steps=3)
    assert np.isclose(fe.descend({"x": [0.0]}, {"y": [1.0]}, rate=1.0, dt=0.0199, steps=4000)["x"][0], 1.0)


def test_a_nonlinear_descent_that_grows_is_caught_long_before_overflow():
    g, x, y = _scalar_graph()
    g.gaussian(
        y,
        mean=fgai.Nonlinear(lambda v: v + 0.01 * v**3, [x], jacobian=lambda v: (1 + 0.03 * v**2)[..., None]),
        variance=1.0,
    )
    fe = g.compile()
    with pytest.raises(fgai.DivergenceError, match=r"latent 'x'.*times as far per step"):
        fe.descend({"x": [0.5]}, {"y": [1.0]}, rate=1.0, dt=2.5, steps=5000)


# -- class 4: solvers that stop ------------------------------------------------------------------
def test_gauss_newton_that_runs_out_of_iterations_says_so():
    g, x, y = _scalar_graph()
    g.gaussian(y, mean=fgai.Nonlinear(lambda v: v**3, [x], name="cube"), variance=1.0)
    with pytest.raises(fgai.ConvergenceError, match="gradient norm"):
        g.compile().mode({"y": [8.0]}, init={"x": [50.0]}, max_iter=2)
    assert np.isclose(g.compile().mode({"y": [8.0]}, init={"x": [1.0]})["x"][0], 2.0)


@pytest.mark.parametrize("backend", ["dense", "sparse"])
def test_an_undetermined_nonlinear_graph_is_an_indeterminate_error(backend):
    g, x, y = _scalar_graph()
    g.gaussian(y, mean=fgai.Nonlinear(lambda v: v**2, [x], name="square"), variance=1.0)
    with pytest.raises(fgai.IndeterminateError, match="'x'"):
        g.compile(backend=backend).mode({"y": [1.0]}, init={"x": [0.0]})


def test_a_badly_scaled_but_well_posed_conditional_mode_is_determined():
    g = fgai.FactorGraph("scaled")
    x, u = g.latent("x", 1), g.latent("u", 2)
    y = g.observed("y", 1)
    g.gaussian(y, mean=x, variance=1.0)
    g.gaussian(u, mean=fgai.stack([x, x]), variance=[1e-8, 1e10], name="p(u|x)")
    fe = g.compile()
    step = fe.conditional_mode(["u"])  # np.linalg.matrix_rank called this rank 1
    z = step(np.array([0.5, 0.0, 0.0]), np.array([0.5]))
    assert np.allclose(z, [0.5, 0.5, 0.5])


def test_gtsam_failures_are_wrapped_naming_the_latent(monkeypatch):
    gtsam = pytest.importorskip("gtsam")
    g, x, y = _scalar_graph()
    g.gaussian(y, mean=x, variance=1.0, name="p(y|x)")

    def fails(*args):
        raise RuntimeError("Indeterminant linear system detected while working near variable 0 (Symbol: 0).")

    monkeypatch.setattr(gtsam, "Marginals", fails)
    with pytest.raises(fgai.GtsamError, match=r"near latent 'x' \(factors on it: 'p\(y\|x\)'\)"):
        fgai.gtsam_check(g, {"y": [1.0]})


# -- class 5: types and shapes ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "value, words",
    [
        ("1.0", "text"),
        ([[1.0], [1.0, 2.0]], "ragged"),
        (np.array([1 + 2j]), "complex"),
        (None, "None"),
        (np.array([object()]), "object"),
    ],
)
def test_bad_types_in_data_noises_and_rates_name_the_input(value, words):
    g, x, y = _scalar_graph()
    g.gaussian(y, mean=x, variance=1.0)
    fe = g.compile()
    with pytest.raises(fgai.DataError, match=rf"data\['y'\].*{words}"):
        fe.value({"x": [0.0]}, {"y": value})
    with pytest.raises(
        fgai.NoiseError, match=rf"factor 'p': variance.*{words}" if value is not None else "got none"
    ):
        g.gaussian(x, mean=0.0, variance=value, name="p")  # variance=None: no noise given at all
    with pytest.raises(fgai.DataError, match=rf"rate.*{words}"):
        fe.descend({"x": [0.0]}, {"y": [1.0]}, rate=value, dt=0.1)


@pytest.mark.parametrize("index", [5, -4, slice(2, 2), np.array([], dtype=int)])
def test_empty_and_out_of_range_slices_of_nodes_are_dimension_errors(index):
    g = fgai.FactorGraph("slices")
    x = g.latent("x", 3)
    with pytest.raises(fgai.DimensionError, match="'x'"):
        x[index]
    fam = g.latent("X", 2, count=3)
    with pytest.raises(fgai.DimensionError, match="'X'"):
        fam[index]
