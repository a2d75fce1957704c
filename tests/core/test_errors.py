"""Every bad input gets a ModelError that names the node, factor or input at fault."""

import numpy as np
import pytest

import factorgraph_ai as fgai
from factorgraph_ai.models.cli import scalar_uaic_graph

DATA = {"y": [0.3], "x_hat": [0.1], "goal": [1.0]}


def test_unknown_node():
    g = scalar_uaic_graph()
    with pytest.raises(fgai.UnknownNodeError, match="'nope'"):
        g.node("nope")
    with pytest.raises(fgai.UnknownNodeError, match="'nope'"):
        g.compile().gradient(g.compile().mode(DATA), DATA, wrt=["nope"])


def test_dimension_mismatch_between_target_and_mean():
    g = fgai.FactorGraph("dims")
    x = g.latent("x", 2)
    y = g.observed("y", 3)
    with pytest.raises(fgai.DimensionError, match=r"factor 'p\(y\|x\)'.*'y' has dim 3.*'x' has dim 2"):
        g.gaussian(y, mean=x, variance=1.0, name="p(y|x)")
    with pytest.raises(fgai.DimensionError, match="'x'"):
        x + y
    with pytest.raises(fgai.DimensionError, match="'x'"):
        np.ones((2, 3)) @ x


@pytest.mark.parametrize(
    "noise, message",
    [
        ({"covariance": [[1.0, 2.0], [0.0, 1.0]]}, "not symmetric"),
        ({"covariance": [[1.0, 2.0], [2.0, 1.0]]}, "not positive definite"),
        ({"variance": -1.0}, "not positive definite"),
        ({"precision": [1.0, 0.0]}, "not positive definite"),
        ({"variance": [1.0, 1.0, 1.0]}, "3 entries"),
        ({"variance": 1.0, "precision": 1.0}, "exactly one"),
    ],
)
def test_bad_noise_names_the_factor(noise, message):
    g = fgai.FactorGraph("noise")
    x = g.latent("x", 2)
    with pytest.raises(fgai.ModelError, match=message) as err:
        g.gaussian(x, mean=0.0, name="p(x)", **noise)
    assert "'p(x)'" in str(err.value)


def test_missing_extra_and_misshaped_data():
    fe = scalar_uaic_graph().compile()
    with pytest.raises(fgai.DataError, match="'goal'"):
        fe.mode({"y": [0.3], "x_hat": [0.1]})
    with pytest.raises(fgai.DataError, match="'typo'"):
        fe.mode({**DATA, "typo": [1.0]})
    with pytest.raises(fgai.DimensionError, match=r"data\['y'\] has shape \(2,\)"):
        fe.mode({**DATA, "y": [0.3, 0.4]})
    with pytest.raises(fgai.DataError, match="beliefs .*'u'"):
        fe.value({"x": [0.0]}, DATA)


def test_nan_in_data_names_input_and_row():
    fe = scalar_uaic_graph().compile()
    with pytest.raises(
        fgai.DataError, match=r"data\['y'\] contains NaN or inf$|data\['y'\] contains NaN or inf;"
    ):
        fe.mode({**DATA, "y": [np.nan]})
    batched = {"y": [[0.1], [0.2], [np.inf]], "x_hat": [[0.0]] * 3, "goal": [[1.0]] * 3}
    with pytest.raises(fgai.DataError, match=r"data\['y'\] contains NaN or inf in batch row 2"):
        fe.mode(batched)


def test_duplicate_names():
    g = fgai.FactorGraph("dup")
    x = g.latent("x", 1)
    with pytest.raises(fgai.DuplicateNameError, match="'x'"):
        g.observed("x", 1)
    g.gaussian(x, mean=0.0, variance=1.0, name="p(x)")
    with pytest.raises(fgai.DuplicateNameError, match=r"'p\(x\)'"):
        g.gaussian(x, mean=1.0, variance=1.0, name="p(x)")


def test_node_from_another_graph():
    g1, g2 = fgai.FactorGraph("one"), fgai.FactorGraph("two")
    x1 = g1.latent("x", 1)
    x2 = g2.latent("x2", 1)
    with pytest.raises(fgai.ForeignNodeError, match="'x'.*'one'"):
        g2.gaussian(x2, mean=x1, variance=1.0, name="bad")
    with pytest.raises(fgai.ForeignNodeError):
        x1 + x2


def test_undetermined_latent_is_named_before_gtsam():
    g = fgai.FactorGraph("loose")
    x = g.latent("x", 1)
    g.latent("orphan", 2)
    g.gaussian(x, mean=0.0, variance=1.0, name="p(x)")
    with pytest.raises(fgai.IndeterminateError, match="'orphan'"):
        fgai.gtsam_check(g, {})
    h = fgai.FactorGraph("singular")
    a, b = h.latent("a", 1), h.latent("b", 1)
    y = h.observed("y", 1)
    h.gaussian(y, mean=a + b, variance=1.0, name="p(y|a+b)")  # only the sum is observed
    with pytest.raises(fgai.IndeterminateError, match="'a', 'b'"):
        h.compile().mode({"y": [1.0]})
    with pytest.raises(fgai.IndeterminateError):
        fgai.gtsam_check(h, {"y": [1.0]})


def test_divergence_names_the_latent():
    fe = scalar_uaic_graph().compile()
    with pytest.raises(fgai.DivergenceError, match="latent '(x|u)'.*smaller rate or dt"):
        fe.descend({"x": [0.0], "u": [0.0]}, DATA, rate=5000.0, dt=1e-2, steps=2000)


def test_higher_order_that_does_not_exist():
    g = fgai.FactorGraph("orders")
    x = g.latent("x", 1, orders=2)
    with pytest.raises(fgai.DimensionError, match="'x' has no order 2"):
        x.d(2)


def test_bad_draw_suffix(tmp_path):
    with pytest.raises(fgai.ModelError, match="png or .svg"):
        scalar_uaic_graph().draw(tmp_path / "graph.jpg")
