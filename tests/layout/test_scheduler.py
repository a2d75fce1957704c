"""The suite's xdist scheduler (tests/conftest.py) hands out the longest units first, then the
other groups, then the modules in collection order, each module (or group) whole."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from tests.conftest import LONGEST_FIRST, pytest_xdist_make_scheduler

pytest.importorskip("xdist")

COLLECTION = [
    "tests/core/test_a.py::test_one",
    "tests/core/test_a.py::test_two",
    "tests/layout/test_interrupts.py::test_sigint",
    "tests/sims/test_panda_report.py::test_part@reproduce",
    "tests/sims/test_settling_band.py::test_peak@table1",
    "tests/sims/test_sweeps.py::test_resume",
    "tests/sims/test_table1.py::test_rows[1]@table1",
    "tests/sims/test_reproduce.py::test_report@reproduce",
    "tests/test_docs.py::test_page_examples_run[README.md]",
    "tests/test_docs.py::test_page_examples_run[panda.md]",
    "tests/test_hostile.py::test_last",
]


class _Config:
    option = SimpleNamespace(loadscopereorder=True)

    def getvalue(self, name: str):
        return ["2*popen"] if name == "tx" else None


class _Node:
    shutting_down = False

    def __init__(self) -> None:
        self.sent: list[list[int]] = []

    def send_runtest_some(self, indices: list[int]) -> None:
        self.sent.append(indices)

    def shutdown(self) -> None:
        self.shutting_down = True


def _handed_out_order() -> list[str]:
    """The scopes in the order the scheduler hands them out, one worker taking them all."""
    quiet = lambda *args: None  # noqa: E731 - xdist's log producers are callables
    log = SimpleNamespace(loadscopesched=quiet, loadgroupsched=quiet)
    sched = pytest_xdist_make_scheduler(_Config(), log)
    node = _Node()
    sched.add_node(node)
    sched.add_node_collection(node, COLLECTION)
    sched.collection = list(COLLECTION)
    for nodeid in COLLECTION:
        sched.workqueue.setdefault(sched._split_scope(nodeid), {})[nodeid] = False
    order = []
    while sched.workqueue:
        sched._assign_work_unit(node)
        order.append({COLLECTION[i] for i in node.sent[-1]})
    return [sorted(unit) for unit in order]


def test_the_longest_units_go_first_then_the_groups_then_the_modules():
    units = _handed_out_order()
    scopes = [{n.split("@")[-1] if "@" in n else n.split("::")[0] for n in unit} for unit in units]
    assert all(len(s) == 1 for s in scopes)  # a module or a group whole, never split
    order = [s.pop() for s in scopes]
    longest = [s for s in LONGEST_FIRST if s in order]
    assert order[: len(longest)] == longest  # the listed order, reproduce first
    assert order[:2] == ["reproduce", "tests/test_docs.py"]
    assert order[len(longest)] == "table1"  # then the other groups
    assert order[len(longest) + 1 :] == ["tests/core/test_a.py", "tests/test_hostile.py"]  # collection order
    assert len(units[0]) == 2  # the group holds both its modules' tests
