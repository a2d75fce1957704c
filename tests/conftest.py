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
        each such test on its own, which recomputes module fixtures on every worker)."""

        def add_node_collection(self, node, collection, group_names=None):
            if group_names is not None:  # the groups first, then the modules in collection order
                pairs = sorted(zip(collection, group_names), key=lambda pair: pair[1] is None)
                collection, group_names = [c for c, _ in pairs], [g for _, g in pairs]
            super().add_node_collection(node, collection, group_names)

        def _split_scope(self, nodeid: str) -> str:
            if nodeid.rfind("@") > nodeid.rfind("]"):
                return nodeid.split("@")[-1]
            return nodeid.split("::", 1)[0]

    config.option.loadscopereorder = False  # keep the order above (not by tests per module)
    return ModulesAndGroups(config, log)
