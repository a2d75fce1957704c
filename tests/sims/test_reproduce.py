"""`fgai reproduce --quick` (what CI runs) writes a complete report, and an interrupted run
leaves no report behind."""

import re
from pathlib import Path

import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.sims.report import anchor
from factorgraph_ai.sims.reproduce import longest_first, report_parts

# one `fgai reproduce --quick` (tests/sims/conftest.py) for this module and test_panda_report.py: one
# xdist worker
pytestmark = pytest.mark.xdist_group("reproduce")


@pytest.fixture(scope="module")
def quick_report(quick_reproduction):
    return quick_reproduction  # tests/sims/conftest.py: one run for this module and the Panda's


@pytest.mark.slow
def test_reproduce_quick_writes_a_complete_report(quick_report):
    out, report = quick_report
    for link in re.findall(r"\]\(([^)#]+)\)", report):
        assert (out / link).exists(), f"report links missing {link}"
    assert "collision.png" in report and "table1.csv" in report and "GTSAM" in report
    assert "-0.30" in report  # the AIC belief at 4 s, computed in the run
    assert "faults_panda.json" in report  # quick runs the Panda's faults too, on reference goals
    assert "faults_step.json" not in report and "faults_panda_step.json" not in report
    assert report.count("not run in --quick: `fgai reproduce` (without --quick) or `fgai faults") == 2
    timed = re.findall(r"^- (.+): [0-9.]+ s / [0-9.]+ s$", report, re.M)  # Provenance: each part's time
    parts = report_parts(out, True, False, 0.0)
    assert timed == [part.label for part in parts]
    assert "Total time: " in report and "on 2 processes (this one and 1 spawned worker)" in report


def test_the_longest_parts_start_first():
    parts = report_parts(Path("unused"), False, False, 0.0)
    order = longest_first(parts)
    assert sorted(order) == list(range(len(parts)))
    costs = [parts[i].cost for i in order]
    assert costs == sorted(costs, reverse=True) and all(cost >= 0 for cost in costs)
    assert parts[order[0]].key.startswith("faults")  # measured: the fault runs are the longest


@pytest.mark.slow
def test_the_report_reads_as_one_document(quick_report):
    """One verdict vocabulary, a contents list whose links reach headings, a caption under
    every figure, and a note beside every Table I gap over 10 %."""
    _, report = quick_report
    lines = report.splitlines()
    verdicts = re.findall(r"^- \*\*([^*]+)\*\*: ", report, re.M)
    assert verdicts and set(verdicts) <= {"holds", "FAILS", "not comparable"}
    for old in ("[holds]", "[FAILS]", "not measured", "not judged"):
        assert old not in report, old
    assert not re.search(r"(?<![A-Za-z])holds:", report)  # the old verdict style, not "Thresholds:"
    for line in lines:  # a FAILS or a not comparable gives its cause
        if line.startswith(("- **FAILS**", "- **not comparable**")):
            assert "Cause: " in line, line
    headings = {anchor(line.lstrip("#").strip()) for line in lines if line.startswith("#")}
    contents = re.findall(r"^\s*- \[[^\]]+\]\(#([^)]+)\)", report, re.M)
    assert len(contents) >= 8 and set(contents) <= headings
    for k, line in enumerate(lines):
        if line.startswith("!["):
            assert lines[k + 2].startswith("*") and len(lines[k + 2]) > 40, f"no caption under {line}"
    table1 = report.split("## Table I", 1)[1].split("\n## ", 1)[0]
    for cell in re.findall(r"\| ([+-]\d+\.\d) ?(\[\d+\])? ", table1):
        if abs(float(cell[0])) > 10:
            assert cell[1] and f"- {cell[1]} " in table1, f"a Table I gap of {cell[0]} % without its note"


def test_interrupted_reproduce_leaves_no_report(tmp_path, monkeypatch):
    import factorgraph_ai.sims.arm2dof.reproduction as table1  # the report's Table I runs from here

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(table1, "run_table1_bands", interrupted)
    # one worker: the part runs in this process, where the patch is (spawned workers import afresh)
    assert main(["reproduce", "--quick", "--workers", "1", "--out", str(tmp_path)]) == 130
    assert not (tmp_path / "report.md").exists()
    assert not list(tmp_path.glob(".report.md*"))
