"""Bad controller input gets a ModelError naming the input, and leaves the beliefs alone."""

import numpy as np
import pytest

import factorgraph_ai as fgai
from factorgraph_ai.models import AIC, UAIC


@pytest.mark.parametrize("make", [lambda: AIC(2), lambda: UAIC(2, Kp=10.0)])
def test_wrong_shape_names_the_input(make):
    c = make().reset(np.zeros((3, 2)))
    with pytest.raises(fgai.DimensionError, match=r"input 'y_dq' has shape \(4,\)"):
        c.step(np.zeros(2), np.zeros(4), np.zeros(2))


@pytest.mark.parametrize("make", [lambda: AIC(2), lambda: UAIC(2, Kp=10.0)])
def test_nan_names_the_input_and_row_and_keeps_the_beliefs(make):
    c = make().reset(np.zeros((3, 2)))
    c.step(np.full((3, 2), 0.1), np.zeros((3, 2)), np.ones(2))
    before = c.mu.copy()
    y = np.full((3, 2), 0.1)
    y[2, 1] = np.nan
    with pytest.raises(fgai.DataError, match=r"input 'y_q' contains NaN or inf in batch row\(s\) 2"):
        c.step(y, np.zeros((3, 2)), np.ones(2))
    assert np.array_equal(c.mu, before)


def test_step_before_reset_and_bad_settings():
    with pytest.raises(fgai.DataError, match="reset"):
        UAIC(2).step(np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(fgai.ModelError, match="no preset 'nope'"):
        AIC(preset="nope")
    with pytest.raises(fgai.DataError, match="variant"):
        UAIC(2, variant="simulink")
    with pytest.raises(fgai.DimensionError, match="Kp has shape"):
        UAIC(2, Kp=[1.0, 2.0, 3.0])
