"""Runs that several test modules read: each is computed once per session."""

import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.sims.arm2dof.table1 import run_table1_bands


@pytest.fixture(scope="session")
def table1_by_band():
    """Table I (100 trials, matlab variant) under the step and the peak settling band, from one
    run of the trials (``run_table1_bands``; tests/sims/test_table1.py checks it equals
    ``run_table1`` band by band)."""
    return run_table1_bands(100, ("step", "peak"), variant="matlab")


@pytest.fixture(scope="session")
def quick_reproduction(tmp_path_factory):
    """``fgai reproduce --quick`` (its parts on the default workers) once: the folder and its
    report. tests/sims/test_reproduce.py reads the whole report, test_panda_report.py its Panda
    part (the Panda experiments ran once for both)."""
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    return out, (out / "report.md").read_text()
