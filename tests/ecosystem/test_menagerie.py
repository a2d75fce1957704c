"""--model menagerie takes MuJoCo Menagerie's Panda through the mujoco-menagerie package too."""

import sys
import types

import pytest

from factorgraph_ai.sims.panda import BUILTIN_XML, PandaModelError, load_panda
from factorgraph_ai.sims.panda import model as P


def _fake_menagerie(monkeypatch, xml):
    robot = types.SimpleNamespace(xml=lambda entry: xml)
    fake = types.SimpleNamespace(get=lambda name: robot if name == "franka_emika_panda" else None)
    monkeypatch.setitem(sys.modules, "mujoco_menagerie", fake)
    real = P.importlib.util.find_spec
    monkeypatch.setattr(
        P.importlib.util,
        "find_spec",
        lambda name, *a: object() if name == "mujoco_menagerie" else real(name, *a),
    )
    monkeypatch.delenv("MUJOCO_MENAGERIE_PATH", raising=False)


def test_the_mujoco_menagerie_package_is_used_when_present(monkeypatch):
    _fake_menagerie(monkeypatch, BUILTIN_XML)  # stands in for the downloaded panda.xml
    panda = load_panda("menagerie")
    assert panda.n_joints == 7 and "panda.xml" in str(panda.source)


def test_a_failed_menagerie_fetch_says_what_to_do(monkeypatch):
    def offline(entry):
        raise ConnectionError("no network")

    _fake_menagerie(monkeypatch, None)
    sys.modules["mujoco_menagerie"].get("franka_emika_panda").xml = offline
    with pytest.raises(PandaModelError, match=r"mujoco-menagerie \(ConnectionError: no network\); offline\?"):
        load_panda("menagerie")
