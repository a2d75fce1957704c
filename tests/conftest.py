"""How pytest-xdist shares the suite between its workers (``-n``, set in pyproject's addopts).

Each module runs whole on one worker, so a module's fixtures are computed once; the modules
that read one session fixture (tests/sims/conftest.py) carry one ``xdist_group`` mark and run
on the same worker. The longest units are handed out first (:data:`LONGEST_FIRST`), then the
other groups, then the modules in collection order: a long unit that starts last holds one
worker while the other has nothing left (tests/test_docs.py, the longest module, is collected
last)."""

from __future__ import annotations

import pytest

#: The work units handed out first, in this order: a group's name or a module's path. Longest
#: first, by each unit's seconds measured alone (issue 23, at load 4-7: the reproduce group's
#: fixture is one ``fgai reproduce --quick`` on 2 processes; the docs pages ~70 s; the fault
#: batches ~50 s; the SIGINT runs ~40 s; the sweeps ~33 s; the experiment flags ~28 s).
LONGEST_FIRST = (
    "reproduce",
    "tests/test_docs.py",
    "tests/sims/test_fault_batches.py",
    "tests/layout/test_interrupts.py",
    "tests/sims/test_sweeps.py",
    "tests/sims/test_experiment_flags.py",
    "tests/sims/test_panda.py",
    "tests/sims/test_faults.py",
)


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist: unknown (and unused) without it
def pytest_xdist_make_scheduler(config, log):
    from xdist.scheduler import LoadGroupScheduling

    class ModulesAndGroups(LoadGroupScheduling):
        """xdist's loadgroup, but a test without a group goes with its module (loadgroup sends
        each such test on its own, which recomputes module fixtures on every worker), and the
        longest units, then the groups, are handed out first (the collection itself keeps its
        order: the workers are sent indices into it)."""

        def _split_scope(self, nodeid: str) -> str:
            if nodeid.rfind("@") > nodeid.rfind("]"):
                return nodeid.split("@")[-1]
            return nodeid.split("::", 1)[0]

        def _assign_work_unit(self, node) -> None:
            longest = [s for s in LONGEST_FIRST if s in self.workqueue]
            groups = [s for s in self.workqueue if not s.endswith(".py") and s not in longest]  # by name
            for scope in (longest + groups)[::-1]:
                self.workqueue.move_to_end(scope, last=False)
            super()._assign_work_unit(node)

    config.option.loadscopereorder = False  # the modules in collection order, not by size
    return ModulesAndGroups(config, log)
