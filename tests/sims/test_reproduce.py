"""`fgai reproduce --quick` (what CI runs) writes a complete report, and an interrupted run
leaves no report behind."""

import re

import pytest

from factorgraph_ai.cli import main


@pytest.mark.slow
def test_reproduce_quick_writes_a_complete_report(tmp_path):
    assert main(["reproduce", "--quick", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    for link in re.findall(r"\]\(([^)]+)\)", report):
        assert (tmp_path / link).exists(), f"report links missing {link}"
    assert "collision.png" in report and "table1.csv" in report and "GTSAM" in report
    assert "-0.30" in report  # the AIC belief at 4 s, computed in the run


def test_interrupted_reproduce_leaves_no_report(tmp_path, monkeypatch):
    import factorgraph_ai.sims.reproduce as table1  # reproduce holds its own reference to run_table1

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(table1, "run_table1", interrupted)
    assert main(["reproduce", "--quick", "--out", str(tmp_path)]) == 130
    assert not (tmp_path / "report.md").exists()
    assert not list(tmp_path.glob(".report.md*"))
