"""How pytest-xdist shares the suite between its workers (``-n``, set in pyproject's addopts).

Each module runs whole on one worker, so a module's fixtures are computed once; the modules
that read one session fixture (tests/sims/conftest.py) carry one ``xdist_group`` mark and run
on the same worker, the groups first (they hold the longest runs, which should not be the last
to start)."""

from __future__ import annotations

import pytest


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist: unknown (and unused) without it
def pytest_xdist_make_scheduler(config, log):
    from xdist.scheduler import LoadGroupScheduling

    class ModulesAndGroups(LoadGroupScheduling):
        """xdist's loadgroup, but a test without a group goes with its module (loadgroup sends
        each such test on its own, which recomputes module fixtures on every worker), and the
        groups are handed out first (the collection itself keeps its order: the workers are
        sent indices into it)."""

        def _split_scope(self, nodeid: str) -> str:
            if nodeid.rfind("@") > nodeid.rfind("]"):
                return nodeid.split("@")[-1]
            return nodeid.split("::", 1)[0]

        def _assign_work_unit(self, node) -> None:
            for scope in [s for s in self.workqueue if not s.endswith(".py")][::-1]:
                self.workqueue.move_to_end(scope, last=False)  # a group's scope is its name
            super()._assign_work_unit(node)

    config.option.loadscopereorder = False  # the modules in collection order, not by size
    return ModulesAndGroups(config, log)
