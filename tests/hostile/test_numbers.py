"""Class 4 (this layer's part) and class 6, numbers and configuration: one validation layer
(factorgraph_ai.checks) for the API, --set, --config, specs and flags. Generated numbers
(huge integers, NaN, inf, bools, text, fractions) are accepted exactly when they are finite,
within range and whole where a count is asked, and refused naming the input otherwise; dt must
agree with the plant; a run over the budget is refused up front naming its estimate."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from factorgraph_ai import DataError
from factorgraph_ai.checks import BudgetError, count, number
from factorgraph_ai.sims.sweeps import SpecError, sweep_spec, tune_spec

from .common import EXAMPLES, one_line_error, run_cli
from .common import count as tally

HOSTILE_NUMBERS = st.one_of(
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=4),
    st.none(),
    st.sampled_from([10**400, -(10**400), 1e308, 2**64, 0, -0.0, 0.5, 2.5, 3.0]),
)


def _fits(value) -> bool:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


@EXAMPLES
@given(HOSTILE_NUMBERS, st.sampled_from([(None, None), (0.0, None), (0.0, 1.0), (-5.0, 5.0)]))
def test_number_accepts_exactly_the_finite_numbers_in_range(value, bounds):
    low, high = bounds
    ok = _fits(value) and (low is None or float(value) >= low) and (high is None or float(value) <= high)
    if ok:
        assert number(value, "Kp", low, high) == float(value)
        tally("numbers", "accepted")
        return
    with pytest.raises(DataError, match="Kp"):
        number(value, "Kp", low, high)
    tally("numbers", "refused naming the input")


@EXAMPLES
@given(HOSTILE_NUMBERS)
def test_count_accepts_exactly_whole_numbers_in_range(value):
    whole = _fits(value) and float(value).is_integer() and 1 <= value <= 1000
    if whole:
        assert count(value, "trials", 1, 1000) == int(value)
        tally("numbers", "accepted")
        return
    with pytest.raises(DataError, match="trials"):
        count(value, "trials", 1, 1000)
    tally("numbers", "refused naming the input")


SET_VALUES = st.one_of(
    st.integers(1, 400).map(lambda k: "1" + "0" * k),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "[1, nan]", "[1e999, 2]"]),
)


@EXAMPLES
@given(SET_VALUES, st.sampled_from(["Kp", "sigma_u", "kappa_mu"]))
def test_set_refuses_what_float64_cannot_hold(text, key):
    code, _, err = run_cli(["table1", "--trials", "1", "--no-progress", "--set", f"{key}={text}"])
    if text.isdigit() and len(text) <= 308:
        # a representable number: it reaches the controller, which accepts it or names it
        assert code in (0, 2) and "Traceback" not in err
        tally("numbers", "--set: representable")
        return
    assert code == 2 and one_line_error(err, "--set", key), err
    tally("numbers", "--set: refused naming the flag")


@EXAMPLES
@given(st.floats(1e-6, 1e-1).filter(lambda dt: abs(dt - 1e-3) > 1e-12))
def test_a_dt_other_than_the_plants_is_refused(dt):
    code, _, err = run_cli(["table1", "--trials", "1", "--no-progress", "--set", f"dt={dt!r}"])
    assert code == 2 and one_line_error(err, "dt", "arm2dof plant"), err
    with pytest.raises(SpecError, match="dt"):
        sweep_spec({"plant": "arm2dof", "controllers": ["aic"], "trials": 1, "options": {"aic": {"dt": dt}}})
    tally("configuration", "dt against the plant: refused")


SWEEP = {"plant": "arm2dof", "controllers": ["aic"], "trials": 4, "duration": 1.0}


@EXAMPLES
@given(
    st.sampled_from(["trials", "chunk", "seed", "duration", "threads"]),
    st.one_of(HOSTILE_NUMBERS, st.integers(0, 50), st.floats(0.0, 5.0)),
)
def test_a_spec_number_is_valid_or_named(field, value):
    try:
        spec = sweep_spec({**SWEEP, field: value})
    except SpecError as exc:
        assert field in str(exc)
        tally("configuration", "spec: refused naming the field")
        return
    assert _fits(value) and abs(float(value)) <= 10**9 and getattr(spec, field) == value
    tally("configuration", "spec: accepted")


@pytest.mark.parametrize(
    "change, words",
    [
        ({"controllers": ["aic", "aic"]}, "more than once"),
        ({"goals": {"offset": 0.1}}, "not offset"),
        ({"duration": 0.0}, "duration"),
        ({"duration": 1e9}, "duration"),
    ],
)
def test_configuration_accepted_silently_before_is_refused(change, words):
    with pytest.raises(SpecError, match=words):
        sweep_spec({**SWEEP, **change})


TUNE = {
    "plant": "arm2dof",
    "controller": "uaic",
    "trials": 2,
    "space": {"kappa_mu": {"low": 100.0, "high": 300.0}},
    "weights": {"overshoot_pct": 1.0},
    "scenario": [{"trials": 1, "duration": 0.5}],
}


@pytest.mark.parametrize(
    "change, words",
    [
        ({"space": {"kappa_mu": {"low": 100.0, "high": 300.0, "log": "no"}}}, "log"),
        ({"weights": {"overshoot_pct": float("nan")}}, "overshoot_pct"),
        ({"weights": {"no_such_metric": 1.0}}, "unknown metric"),
        ({"trials": 10**400}, "trials"),
        ({"trials": 10**8}, "budget"),
    ],
)
def test_a_tune_spec_is_refused_in_its_own_terms(change, words):
    try:
        spec = tune_spec({**TUNE, **change})
    except SpecError as exc:
        assert words in str(exc)
        return
    from factorgraph_ai.sims.sweeps import EngineOptions, run_tune

    with pytest.raises(BudgetError, match="controller ticks"):
        run_tune(spec, "unused", EngineOptions("inline"))


@EXAMPLES
@given(power=st.integers(7, 9))
def test_a_run_over_the_budget_is_refused_up_front_naming_its_estimate(tmp_path_factory, power):
    from factorgraph_ai.sims.sweeps import EngineOptions, run_sweep, run_tune

    out = tmp_path_factory.mktemp("budget") / "out"
    big = sweep_spec({**SWEEP, "trials": 10**power})
    with pytest.raises(BudgetError, match=r"needs about .* controller ticks.*--yes"):
        run_sweep(big, out, EngineOptions("inline"))
    with pytest.raises(BudgetError, match="controller ticks"):
        run_tune(tune_spec({**TUNE, "trials": 10**power}), out, EngineOptions("inline"))
    assert not out.exists()  # refused before anything was written
    tally("configuration", "budget: refused up front")


def test_tune_with_no_finite_objective_says_why(tmp_path):
    from factorgraph_ai import ModelError
    from factorgraph_ai.sims.arm2dof import Q0
    from factorgraph_ai.sims.sweeps import EngineOptions, run_tune

    spec = tune_spec(
        {
            **TUNE,
            "trials": 1,
            "weights": {"overshoot_pct": 1.0},
            "scenario": [{"trials": 1, "duration": 0.05, "goals": {"low": list(Q0), "high": list(Q0)}}],
        }
    )  # the goal is the start: a zero step has no overshoot (NaN), so the objective is NaN
    with pytest.raises(ModelError, match="finite objective"):
        run_tune(spec, tmp_path / "out", EngineOptions("inline"), report=lambda _: None)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "argv, words",
    [
        (["faults", "--T", "0"], "--T"),
        (["faults", "--T", "nan"], "--T"),
        (["faults", "--seed", "-1"], "--seed"),
        (["sweep", "x.toml", "--workers", "0"], "--workers"),
        (["sweep", "x.toml", "--retries", "1" + "0" * 400], "--retries"),
    ],
)
def test_flags_name_themselves(argv, words):
    code, _, err = run_cli(argv)
    assert code == 2 and words in err and "Traceback" not in err, err


def test_a_preset_file_with_inf_or_a_foreign_dt_is_refused(tmp_path):
    for options, words in (({"Kp": float("inf")}, "Kp"), ({"dt": 0.0005}, "dt")):
        path = tmp_path / "best.json"
        path.write_text(json.dumps({"controller": "uaic", "plant": "arm2dof", "options": options}))
        code, _, err = run_cli(["table1", "--trials", "1", "--no-progress", "--config", str(path)])
        assert code == 2 and one_line_error(err, words), err
