"""Table I against the paper, the paper's claims, and the collision figure's worked number."""

import json

import numpy as np
import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.sims.arm2dof.figure import belief_at, run_figure_case
from factorgraph_ai.sims.arm2dof.table1 import PAPER, ROWS, claims, run_table1

# one 100-trial Table I (tests/sims/conftest.py) for this module and test_settling_band.py: one xdist worker
pytestmark = pytest.mark.xdist_group("table1")


@pytest.fixture(scope="module")
def table(table1_by_band):
    return table1_by_band["step"]


# (row, metric): how close the matlab variant must be; the target
TOLERANCES = {(r, m): ("rel", 0.10) for r in ROWS for m in ("e_ss", "t_s", "os", "rmse")}
TOLERANCES[("AIC", "os")] = ("abs", 0.1)  # percentage points: a tiny number
TOLERANCES[("AIC + coll.", "e_ss")] = ("abs", 1e-4)  # rad: a tiny number
KNOWN_GAPS = {
    # the authors' own script gives about 0.12 against the paper's 0.1695 (original-settings.md)
    ("AIC + coll.", "rmse"): "known discrepancy of the paper's table",
}


@pytest.mark.slow
@pytest.mark.parametrize("row, metric", sorted(TOLERANCES))
def test_matlab_variant_matches_table1(table, row, metric):
    ours, paper = table["rows"][row][metric], PAPER[row][metric]
    kind, tol = TOLERANCES[(row, metric)]
    ok = abs(ours - paper) <= (tol * abs(paper) if kind == "rel" else tol)
    if (row, metric) in KNOWN_GAPS:
        if ok:
            pytest.fail(f"{row} {metric} now matches ({ours:.4g} vs {paper:.4g}): remove it from KNOWN_GAPS")
        pytest.xfail(KNOWN_GAPS[(row, metric)] + f": {ours:.4g} vs {paper:.4g}")
    assert ok, f"{row} {metric}: ours {ours:.4g}, paper {paper:.4g}"


@pytest.mark.slow
def test_the_papers_claims_hold_for_the_matlab_variant(table):
    for claim in claims(table):
        assert claim.holds, claim.text()


def test_claims_on_fewer_trials_than_the_papers_are_not_comparable():
    few = run_table1(3)
    assert {c.verdict for c in claims(few)} == {"not comparable"}
    assert all("3 trials per row, not the paper's 100" in c.cause for c in claims(few))


def test_collision_figure_belief_at_4s_is_the_papers_worked_example():
    runs = run_figure_case()
    assert abs(belief_at(runs["AIC"], 4.0) - (-0.304)) <= 0.003
    # the u-AIC's belief stays on the true (blocked) state
    assert abs(belief_at(runs["u-AIC"], 4.0) - runs["u-AIC"].q[4000, 0]) < 0.01


def test_table1_cli_writes_the_json_shape(tmp_path, capsys):
    path = tmp_path / "t.json"
    assert main(["table1", "--trials", "3", "--no-progress", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    assert set(data["rows"]) == set(ROWS) == set(data["paper"])
    for row in ROWS:
        assert set(data["rows"][row]) == {"e_ss", "t_s", "os", "rmse"}
        assert all(np.isfinite(v) for v in data["rows"][row].values())
    assert data["trials"] == 3 and data["variant"] == "matlab" and data["plant"] == "analytic"
    assert data["seconds"] > 0
    assert "paper" in capsys.readouterr().out


def test_integral_carried_between_trials_is_what_matches_the_paper(table):
    """The authors' script never resets the u-AIC integral between trials; with a reset the
    no-collision overshoot falls from about 8.4 % to 7.2 % (paper: 8.44 %)."""
    from factorgraph_ai.sims.arm2dof.table1 import run_controller

    carried = table["rows"]["u-AIC"]  # run_controller("u-AIC", 100) inside run_table1: the same run
    reset, _, _ = run_controller("u-AIC", 100, carry_integral=False)
    assert abs(carried["os"] - 8.44) < 0.1
    assert reset["os"] < carried["os"] - 1.0


@pytest.mark.parametrize("trials", [1, 4])
def test_both_bands_from_one_run_equal_one_run_per_band(trials):
    """run_table1_bands reads one run under both bands; each band's rows equal run_table1's
    with that band exactly (the report and the tests use the shared run)."""
    from factorgraph_ai.sims.arm2dof.table1 import run_table1_bands

    both = run_table1_bands(trials, ("step", "peak"))
    for band in ("step", "peak"):
        alone = run_table1(trials, settling_band=band)
        assert both[band]["rows"] == alone["rows"] and both[band]["settled"] == alone["settled"], band
        assert {k: v for k, v in both[band].items() if k != "seconds"} == {
            k: v for k, v in alone.items() if k != "seconds"
        }
    assert both["step"]["rows"] != both["peak"]["rows"]  # the bands do differ: the test can fail


def test_table1_prediction_option_reaches_the_paper_variant(tmp_path):
    """Both readings of the paper's prediction step from the command line; the predict-correct
    reading follows the state, so its u-AIC RMSE is the lower one."""
    rmse = {}
    for prediction in ("belief", "predict-correct"):
        path = tmp_path / f"{prediction}.json"
        args = ["table1", "--trials", "2", "--no-progress", "--variant", "paper", "--prediction", prediction]
        assert main([*args, "--json", str(path)]) == 0
        data = json.loads(path.read_text())
        assert data["prediction"] == prediction
        rmse[prediction] = data["rows"]["u-AIC"]["rmse"]
    assert rmse["predict-correct"] < rmse["belief"]
