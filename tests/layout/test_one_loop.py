"""Every experiment ticks through the one closed loop (sims/loop.py) on a Plant (sims/plant.py):
no physics step outside the plants and the loop, no second tick loop, no private reach-in."""

import ast
from pathlib import Path

import numpy as np
import pytest

from factorgraph_ai.sims import loop as loop_module
from factorgraph_ai.sims.plant import Plant

ROOT = Path(__file__).resolve().parents[2]
#: the modules that may step MuJoCo or a plant tick by tick: the plants and the loop
PLANT_MODULES = {
    "sims/loop.py",
    "sims/plant.py",
    "sims/arm2dof/plant.py",
    "sims/arm2dof/mujoco_plant.py",
    "sims/panda/sim.py",
    "sims/faults/panda_rig.py",  # PandaBatch: B Pandas stepped side by side, a plant
    "sims/faults/batch.py",  # StackedPlant: the plants of several fault runs side by side, a plant
    "sims/_control_callback.py",  # the loop's compiled path: its ticks inside mj_step (issue 23)
}
SOURCES = ("factorgraph_ai", "models", "sims", "benchmarks", "examples", "docs")


def _files():
    for folder in SOURCES:
        for p in sorted((ROOT / folder).rglob("*.py")):
            yield p.relative_to(ROOT).as_posix(), ast.parse(p.read_text())


def _called_names(node: ast.AST) -> list[tuple[str, str]]:
    """(receiver, attribute) of every call ``receiver.attribute(...)`` (receiver '' when not a name)."""
    found = []
    for call in ast.walk(node):
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute):
            value = call.func.value
            receiver = value.id if isinstance(value, ast.Name) else getattr(value, "attr", "")
            found.append((receiver, call.func.attr))
        elif isinstance(call, ast.Call) and isinstance(call.func, ast.Name):
            found.append(("", call.func.id))
    return found


def test_no_physics_step_outside_the_plants_and_the_loop():
    offenders = []
    for path, tree in _files():
        if path in PLANT_MODULES:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in ("mj_step", "mj_step1", "mj_step2"):
                offenders.append(f"{path}:{node.lineno} {node.attr}")
    assert offenders == []


def test_no_second_tick_loop():
    # a tick loop steps a plant inside a for/while: only the loop module (and a batch plant
    # stepping its members) may do that
    offenders = []
    for path, tree in _files():
        if path in PLANT_MODULES:
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.For, ast.While)):
                calls = _called_names(node)
                if any(attr == "step" and ("plant" in rcv or rcv in ("sim", "sims")) for rcv, attr in calls):
                    offenders.append(f"{path}:{node.lineno}")
    assert offenders == []


def test_no_private_reach_into_a_plant():
    private = {"_qsl", "_dsl", "_asl", "_nsub", "_qadr", "_dadr", "_consts", "_noise"}
    offenders = []
    for path, tree in _files():
        if path in PLANT_MODULES:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in private:
                offenders.append(f"{path}:{node.lineno} .{node.attr}")
    assert offenders == []


def test_the_robots_are_plants():
    from factorgraph_ai.sims.arm2dof import Arm2Dof, MujocoArm2Dof
    from factorgraph_ai.sims.faults.batch import StackedPlant
    from factorgraph_ai.sims.faults.panda_rig import PandaBatch
    from factorgraph_ai.sims.panda import PandaSim

    stacked = StackedPlant([Arm2Dof(2), Arm2Dof(1)])
    for plant in (Arm2Dof(2), MujocoArm2Dof(2), PandaSim(), PandaBatch(2, 0, np.zeros(7)), stacked):
        assert isinstance(plant, Plant), type(plant).__name__
        plant.check_health()
        assert plant.time == 0.0


@pytest.fixture
def loop_runs(monkeypatch):
    """Counts the ticks run by ClosedLoop, by the plant class that ran them."""
    runs: dict[str, int] = {}
    real = loop_module.ClosedLoop.run

    def counting(self, ticks):
        name = type(self.plant).__name__
        runs[name] = runs.get(name, 0) + ticks
        return real(self, ticks)

    monkeypatch.setattr(loop_module.ClosedLoop, "run", counting)
    return runs


def test_every_experiment_ticks_through_the_one_loop(loop_runs):
    from factorgraph_ai.models import make_controller
    from factorgraph_ai.sims import panda
    from factorgraph_ai.sims.arm2dof import simulate
    from factorgraph_ai.sims.faults.loop import Scenario, run_batch

    simulate(make_controller("uaic", "arm2dof"), "analytic", goal=np.zeros((3, 2)), T=0.05)
    simulate(make_controller("aic", "arm2dof"), "mujoco", goal=(0.1, 0.2), T=0.02)
    panda.run(panda.panda_controller("pid"), panda.tracking_experiment((1,), T=0.03))
    run_batch("u-AIC", [Scenario((0.1, 0.2))], T=0.04)
    assert loop_runs == {"Arm2Dof": 50 + 40, "MujocoArm2Dof": 20, "PandaSim": 30}
