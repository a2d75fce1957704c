"""Probe leftovers of issue 24: each bad input is refused with a named error at the first place
that can see it (truth values as data, a negative horizon, a negative stiffness, a gain of 1e300)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from factorgraph_ai import ModelError
from factorgraph_ai.cli import main
from factorgraph_ai.values import float_array


@pytest.mark.parametrize("value", [True, [1.0, True], np.array([True, False]), [[1.0], [np.bool_(False)]]])
def test_truth_values_are_not_numeric_data(value):
    with pytest.raises(ModelError, match=r"y_q .*True/False"):
        float_array(value, "y_q")


@given(st.lists(st.floats(allow_nan=False, width=64) | st.integers(-(10**6), 10**6), max_size=6))
def test_numbers_without_truth_values_are_still_read(values):
    assert float_array(values, "x").tolist() == [float(v) for v in values]


def test_a_controller_step_names_a_truth_value_reading():
    from factorgraph_ai.models import UAIC

    uaic = UAIC(preset="paper-2dof").reset(np.zeros(2))
    with pytest.raises(ModelError, match="True/False"):
        uaic.step(np.array([True, False]), np.zeros(2), np.zeros(2))


@pytest.mark.parametrize("horizons", ["-1", "0", "1,-5", "5,x", ",", "100000"])
def test_bench_graph_refuses_a_bad_horizon_at_parse(horizons, capsys, monkeypatch):
    import benchmarks.bench_graph as bench  # noqa: F401  (the command's module, patched below)

    monkeypatch.setattr(bench, "tick_times", lambda *a: pytest.fail("the benchmark ran"))
    with pytest.raises(SystemExit) as done:  # argparse's refusal: at parse, before any work
        main(["bench", "graph", "--horizons", horizons])
    assert done.value.code == 2
    assert "argument --horizons: --horizons" in capsys.readouterr().err


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(stiffness=-1), "Impedance: stiffness = -1.0 has a negative entry"),
        (dict(damping=[1.0, 2.0]), "Impedance: damping has shape (2,)"),
        (dict(stiffness=np.inf), "Impedance: stiffness contains NaN or inf"),
    ],
)
def test_impedance_refuses_a_gain_that_pushes_away_or_is_not_a_number(kwargs, words):
    from factorgraph_ai.models import Impedance

    with pytest.raises(ModelError) as caught:
        Impedance(**kwargs)
    assert words in str(caught.value)


def test_pid_refuses_a_negative_gain_and_keeps_good_ones():
    from factorgraph_ai.models import PID

    with pytest.raises(ModelError, match="PID: ki"):
        PID(ki=-0.01)
    assert PID(kp=[1.0] * 7).kp.tolist() == [1.0] * 7


@pytest.mark.parametrize("value", ["1e300", "-2e6", "[55, 35, 1e7, 15, 15, 4, 10]"])
def test_set_bounds_a_setting_and_names_its_key(value, capsys, monkeypatch):
    import factorgraph_ai.sims.panda.cli as cli

    monkeypatch.setattr(cli, "panda_controller", lambda *a, **k: pytest.fail("the run started"))
    assert main(["panda", "tracking", "--set", f"Kp={value}"]) == 2
    assert "--set Kp is" in capsys.readouterr().err


def test_a_config_file_is_bounded_as_set_is(tmp_path, capsys):
    (tmp_path / "c.toml").write_text('controller = "uaic"\nplant = "panda"\n[options]\nKp = 1e300\n')
    assert main(["panda", "tracking", "--config", str(tmp_path / "c.toml")]) == 2
    assert "options.Kp is 1e+300" in capsys.readouterr().err
