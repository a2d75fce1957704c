"""A short Table I run pinned to the numbers the code gave before the layout moved
(``fgai table1 --trials 5 --json``): a refactor that changes any number fails here."""

import json

import pytest

from factorgraph_ai.cli import main

# fgai table1 --trials 5 --no-progress --json, variant matlab, analytic plant, seed 0 (commit 5100508)
PINNED = {
    "AIC": {
        "e_ss": 3.19348893661614e-05,
        "t_s": 3.3006,
        "os": 0.3287289847515823,
        "rmse": 0.05396625941845177,
    },
    "u-AIC": {
        "e_ss": 0.006968628871304783,
        "t_s": 5.1146,
        "os": 1.2028891103248576,
        "rmse": 0.000489045419280197,
    },
    "AIC + coll.": {
        "e_ss": 2.9535078877677977e-05,
        "t_s": 5.200453897263314,
        "os": 34.21496261439229,
        "rmse": 0.08069517293593478,
    },
    "u-AIC + coll.": {
        "e_ss": 0.002801233966966184,
        "t_s": 7.067653897263314,
        "os": 16.447987241304048,
        "rmse": 0.0004321284637288325,
    },
}


def test_a_short_table1_run_gives_the_pinned_numbers(tmp_path, capsys):
    path = tmp_path / "t1.json"
    assert main(["table1", "--trials", "5", "--no-progress", "--json", str(path)]) == 0
    result = json.loads(path.read_text())
    assert list(result["rows"]) == list(PINNED)
    for row, metrics in PINNED.items():
        assert list(result["rows"][row]) == ["e_ss", "t_s", "os", "rmse"]  # the JSON contract's keys
        for key, value in metrics.items():
            assert result["rows"][row][key] == pytest.approx(value, rel=1e-12, abs=0), (row, key)
    assert result["settled"] == {row: 5 for row in PINNED}
