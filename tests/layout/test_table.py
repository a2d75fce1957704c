"""The one Table: its three forms agree with each other and with the values."""

import csv
import io
import math

from factorgraph_ai.sims.table import Column, Table


def _table():
    return Table(
        [Column("controller"), Column("rmse", unit="rad"), Column("os", "overshoot", "%")],
        [
            {"controller": "aic", "rmse": 0.0421234567, "os": 43.9},
            {"controller": "uaic", "rmse": 4.43e-4, "os": float("nan")},
        ],
        title="demo",
    )


def test_markdown_has_one_row_per_row_with_units_in_the_heading():
    lines = _table().markdown().splitlines()
    assert lines[0] == "| controller | rmse [rad] | overshoot [%] |"
    assert lines[2] == "| aic | 0.04212 | 43.9 |"
    assert lines[3] == "| uaic | 0.000443 | nan |"


def test_csv_round_trips_full_precision():
    rows = list(csv.DictReader(io.StringIO(_table().csv())))
    assert float(rows[0]["rmse"]) == 0.0421234567
    assert math.isnan(float(rows[1]["os"]))


def test_text_aligns_every_column():
    lines = _table().text().splitlines()
    assert lines[0] == "demo"
    assert len({len(line) for line in lines[1:]}) == 1
