"""The one Claim type (sims/claims.py) and the report's renderer (sims/report.py): verdicts in
one vocabulary with their causes, JSON records that keep every claim's own numbers, and a
document with a contents list whose links reach its headings."""

import doctest
import json
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

import factorgraph_ai.sims.claims as claims_module
import factorgraph_ai.sims.panda.studies as studies_module
import factorgraph_ai.sims.report as report_module
import factorgraph_ai.sims.table as table_module
from factorgraph_ai.sims.claims import (
    FAILS,
    HOLDS,
    NO_CAUSE_YET,
    NOT_COMPARABLE,
    VERDICTS,
    judge,
    not_comparable,
)
from factorgraph_ai.sims.report import Figure, Notes, Section, anchor, render
from factorgraph_ai.sims.table import Column, Table


@pytest.mark.parametrize("module", [claims_module, report_module, studies_module, table_module])
def test_the_docstring_examples_run(module):
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0


@given(passed=st.booleans(), cause=st.sampled_from(["", "the clamp winds up"]))
def test_judge_maps_the_test_onto_the_vocabulary(passed, cause):
    c = judge("x > 1", passed, "x = 2", "> 1", cause=cause)
    assert c.verdict == (HOLDS if passed else FAILS) and c.holds is passed
    if not passed:
        assert c.cause == (cause or NO_CAUSE_YET)
        assert "Cause: " in c.markdown() and "; cause: " in c.text()


def test_not_comparable_needs_its_cause_and_holds_none():
    c = not_comparable("x > 1", "10 trials, not 100", measured="x = 2")
    assert c.verdict == NOT_COMPARABLE and c.holds is None
    assert c.markdown() == "- **not comparable**: x > 1: x = 2. Cause: 10 trials, not 100."
    with pytest.raises(ValueError, match="needs its cause"):
        not_comparable("x > 1", "")


def test_the_json_record_keeps_the_values_and_the_fixed_keys_win():
    c = judge("r >= 5", True, "r = 7", ">= 5", values={"ratio": 7.0, "holds": "not a verdict"})
    record = json.loads(json.dumps(c.as_dict()))
    assert record == {
        "claim": "r >= 5",
        "measured": "r = 7",
        "criterion": ">= 5",
        "verdict": "holds",
        "holds": True,
        "cause": "",
        "ratio": 7.0,
    }
    assert set(VERDICTS) == {"holds", "FAILS", "not comparable"}


def test_render_writes_one_document_with_contents():
    table = Table([Column("row"), Column("diff", unit="%")], [{"row": "a", "diff": "+12.0 [1]"}])
    sections = [
        Section("Table I (10 trials, 2.2 s)").add(Notes(table, [("[1]", "why a differs.")])),
        Section("Panda's runs", 3).add(Figure("f.png", "What to look for."), judge("x", False, "1", "> 2")),
        Section("A study", 4).add("deep"),
    ]
    md = render("Report", sections, intro=["Intro."])
    assert md.startswith("# Report\n\nIntro.\n\n## Contents\n")
    contents = re.findall(r"\]\(#([^)]+)\)", md)
    headings = [anchor(line.lstrip("#").strip()) for line in md.splitlines() if re.match(r"#{2,3} ", line)]
    assert contents == [h for h in headings if h != "contents"]  # level 4 is not listed
    assert "| a | +12.0 [1] |\n\n- [1] why a differs.\n" in md
    assert "![f](f.png)\n\n*What to look for.*" in md
    assert "- **FAILS**: x: 1 (criterion > 2). Cause: not identified yet." in md


def test_anchor_is_githubs():
    assert anchor("Table I (10 trials per row, 2.2 s)") == "table-i-10-trials-per-row-22-s"
    assert anchor("The paper's claims, study by study") == "the-papers-claims-study-by-study"


def test_render_refuses_an_unknown_item():
    with pytest.raises(TypeError, match="a report item is"):
        render("R", [Section("S").add([1.0])])
