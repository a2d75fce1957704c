"""The seven shared flags do what they say on the commands that lacked them (issue 24): a study,
``fgai panda compare``, ``fgai faults``, ``fgai figure collision`` and ``fgai table1``.

--set changes the result, --config FILE gives the result --set gives, a bad key is named (exit 2)
before anything runs, --save writes the run's arrays, --video a clip of the stated frames."""

import contextlib
import dataclasses
import io
import json

import numpy as np
import pytest
from PIL import Image

from factorgraph_ai.cli import main
from factorgraph_ai.models import load_preset
from factorgraph_ai.sims.experiment_flags import save_result
from factorgraph_ai.sims.run_scope import offer_run, run_scope, scoped_settings


def _json(path):
    data = json.loads(path.read_text())
    data.pop("provenance")
    return data


def _frames(path) -> int:
    with Image.open(path) as im:
        return im.n_frames


def test_a_run_scope_hands_its_settings_and_first_run_and_leaves_nothing_behind():
    with run_scope({"uaic": {"Kp": 3.0}}, keep_first_run=True) as scope:
        assert scoped_settings("uaic") == {"Kp": 3.0} and scoped_settings("aic") == {}
        offer_run({"q": 1})
        offer_run({"q": 2})
    assert scope.first_run == {"q": 1}
    assert scoped_settings("uaic") == {}
    with run_scope({}) as scope:  # not asked to keep: nothing kept (a run's arrays are megabytes)
        offer_run({"q": 1})
    assert scope.first_run is None


def test_save_result_flattens_the_numbers_and_keeps_the_runs(tmp_path):
    result = {"rows": {"paper": {"rmse": 0.1}, "x2": {"rmse": 0.2}}, "sweep": [1.0, 2.0], "none": None}
    path = save_result(tmp_path / "r.npz", result, {"first_run": {"q": np.ones((3, 7)), "name": "t"}})
    with np.load(path) as z:
        assert float(z["result/rows/x2/rmse"]) == 0.2 and list(z["result/sweep"]) == [1.0, 2.0]
        assert z["first_run/q"].shape == (3, 7) and "result/none" not in z


# ---- a study (fgai panda integral --quick: the shortest)


@pytest.fixture(scope="module")
def integral_runs(tmp_path_factory):
    """integral --quick three ways: the presets (with --save and --video), --set, --config."""
    tmp = tmp_path_factory.mktemp("integral")
    kappa = 0.5 * float(np.mean(load_preset("UAIC", "paper-panda")["kappa_mu"]))
    (tmp / "uaic.toml").write_text(f'controller = "uaic"\nplant = "panda"\n[options]\nkappa_mu = {kappa}\n')
    base = ["panda", "integral", "--quick", "--json"]
    files = ["--save", str(tmp / "run.npz"), "--video", str(tmp / "run.gif")]
    assert main([*base, str(tmp / "preset.json"), *files]) == 0
    with contextlib.redirect_stdout(io.StringIO()) as out:  # what the command says about Ki
        assert main([*base, str(tmp / "set.json"), "--set", f"kappa_mu={kappa}", "--set", "Ki=5"]) == 0
    (tmp / "set.out").write_text(out.getvalue())
    assert main([*base, str(tmp / "config.json"), "--config", str(tmp / "uaic.toml")]) == 0
    return tmp


def test_a_study_says_which_settings_lost_to_the_values_it_sweeps(integral_runs, capsys):
    # the integral study sweeps Ki itself: --set Ki=5 (given above) lost, and the command said so
    assert _json(integral_runs / "set.json") == _json(integral_runs / "config.json")
    said = (integral_runs / "set.out").read_text()
    assert "note: uaic's Ki from --set / --config lost to the values this command sets itself" in said
    with run_scope({"uaic": {"Ki": 5.0, "Kp": 1.0}}) as scope:
        from factorgraph_ai.sims.panda.controllers import panda_controller

        panda_controller("uaic", Ki=0.1)
    assert scope.overridden == {"uaic": {"Ki"}}


def test_a_study_set_changes_the_result_and_config_gives_the_same(integral_runs):
    preset, by_set, by_config = (_json(integral_runs / f"{k}.json") for k in ("preset", "set", "config"))
    assert by_set != preset
    assert by_set == by_config


def test_a_study_saves_its_numbers_and_first_run_and_renders_it(integral_runs):
    preset = _json(integral_runs / "preset.json")
    with np.load(integral_runs / "run.npz") as z:
        assert z["first_run/q"].shape[1] == 7 and z["first_run/t"].ndim == 1
        numbers = {k.removeprefix("result/") for k in z.files if k.startswith("result/")}
    assert {k.split("/")[0] for k in numbers} == {k for k, v in preset.items() if v is not None}
    assert _frames(integral_runs / "run.gif") == 120  # the first 4 s at 30 fps


def test_a_study_names_a_bad_key_or_a_foreign_config_before_running(tmp_path, capsys, monkeypatch):
    from factorgraph_ai.sims.panda.studies import STUDIES

    study = STUDIES["integral"]
    monkeypatch.setitem(STUDIES, "integral", dataclasses.replace(study, run=lambda *a: pytest.fail("ran")))
    assert main(["panda", "integral", "--quick", "--set", "no_such_gain=1"]) == 2
    err = capsys.readouterr().err
    assert "--set no_such_gain" in err and "kappa_mu" in err  # the key, and the valid ones
    (tmp_path / "aic.toml").write_text('controller = "aic"\nplant = "panda"\n[options]\nkappa_mu = 1.0\n')
    assert main(["panda", "integral", "--quick", "--config", str(tmp_path / "aic.toml")]) == 2
    assert "this command runs uaic; the file tunes aic" in capsys.readouterr().err


# ---- compare, on one controller (the command's own list is every registered one)


def test_compare_set_plot_save(tmp_path, monkeypatch, capsys):
    import factorgraph_ai.sims.panda.cli as cli
    from factorgraph_ai.sims.panda.compare import compare

    monkeypatch.setattr(cli, "compare", lambda seed: compare(seed, controllers=("uaic",)))
    base = ["panda", "compare", "--json"]
    assert main([*base, str(tmp_path / "a.json"), "--plot", str(tmp_path / "c.png")]) == 0
    assert (
        main([*base, str(tmp_path / "b.json"), "--set", "uaic.kappa_mu=5", "--save", str(tmp_path / "c.npz")])
        == 0
    )
    a, b = _json(tmp_path / "a.json"), _json(tmp_path / "b.json")
    assert a["rows"]["uaic"] != b["rows"]["uaic"]
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    with np.load(tmp_path / "c.npz") as z:
        assert float(z["result/rows/uaic/tracking_rmse"]) == b["rows"]["uaic"]["tracking_rmse"]
        assert z["first_run/q"].shape[1] == 7


def test_compare_names_a_bad_key(capsys, monkeypatch):
    import factorgraph_ai.sims.panda.cli as cli

    monkeypatch.setattr(cli, "compare", lambda seed: pytest.fail("ran"))
    assert main(["panda", "compare", "--set", "no_such_gain=1"]) == 2
    assert "--set no_such_gain" in capsys.readouterr().err


# ---- faults, one scenario


@pytest.fixture(scope="module")
def fault_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("faults")
    (tmp / "uaic.toml").write_text('controller = "uaic"\nplant = "arm2dof"\n[options]\nkappa_mu = 1e-4\n')
    # 1.5 s runs (the fault at 1 s): the flags' plumbing, not the numbers, is under test
    base = ["faults", "--fault", "encoder:1:stuck:1.0", "--T", "1.5", "--json"]
    files = ["--save", str(tmp / "run.npz"), "--video", str(tmp / "run.gif")]
    assert main([*base, str(tmp / "preset.json"), *files]) == 0
    assert main([*base, str(tmp / "set.json"), "--set", "uaic.kappa_mu=1e-4"]) == 0
    assert main([*base, str(tmp / "config.json"), "--config", str(tmp / "uaic.toml")]) == 0
    return tmp


def test_faults_set_changes_the_uaic_only_and_config_gives_the_same(fault_runs):
    preset, by_set, by_config = (_json(fault_runs / f"{k}.json") for k in ("preset", "set", "config"))
    assert by_set["rows"]["u-AIC"] != preset["rows"]["u-AIC"]
    assert by_set["rows"]["AIC"] == preset["rows"]["AIC"]  # uaic.KEY addresses the u-AIC alone
    assert by_set == by_config


def test_faults_save_the_traces_and_render_the_faulty_run(fault_runs):
    preset = _json(fault_runs / "preset.json")
    with np.load(fault_runs / "run.npz") as z:
        assert z["u-AIC/exclude/q"].shape == (1500, 1, 2) and z["AIC/exclude/t"].shape == (1500,)
        assert float(z["result/rows/u-AIC/rmse_after_fault"]) == preset["rows"]["u-AIC"]["rmse_after_fault"]
    assert _frames(fault_runs / "run.gif") == 45  # the 1.5 s run at real time, 30 fps


def test_faults_name_a_bad_key_before_running(capsys, monkeypatch):
    import factorgraph_ai.sims.faults.cli as cli

    monkeypatch.setattr(cli, "run_scenario", lambda *a, **k: pytest.fail("ran"))
    assert main(["faults", "--fault", "encoder:1:stuck:1.0", "--set", "uaic.no_such_gain=1"]) == 2
    assert "--set no_such_gain" in capsys.readouterr().err
    assert main(["faults", "--fault", "encoder:1:stuck:1.0", "--video", "x.avi"]) == 2
    assert "unknown video format .avi" in capsys.readouterr().err


# ---- the 2-DOF commands


def test_figure_collision_set_json_video(tmp_path):
    from factorgraph_ai.sims.arm2dof.figure import belief_at, run_figure_case

    argv = ["figure", "collision", "--out", str(tmp_path / "res"), "--set", "uaic.kappa_mu=50"]
    assert main([*argv, "--json", str(tmp_path / "f.json"), "--video", str(tmp_path / "f.gif")]) == 0
    data = _json(tmp_path / "f.json")
    assert data["options"] == {"aic": {}, "uaic": {"kappa_mu": 50}}
    runs = run_figure_case(options={"uaic": {"kappa_mu": 50}})
    assert data["belief_mu1_at_4s"]["u-AIC"] == belief_at(runs["u-AIC"], 4.0)
    assert data["belief_mu1_at_4s"]["AIC"] == belief_at(runs["AIC"], 4.0)
    assert _frames(tmp_path / "f.gif") == 300  # 10 s at 30 fps
    (tmp_path / "u.toml").write_text('controller = "uaic"\nplant = "arm2dof"\n[options]\nkappa_mu = 50\n')
    argv = ["figure", "collision", "--out", str(tmp_path / "res2"), "--config", str(tmp_path / "u.toml")]
    assert main([*argv, "--json", str(tmp_path / "g.json")]) == 0
    assert _json(tmp_path / "g.json") == data


def test_table1_plot_draws_its_rows_beside_the_papers_and_save_holds_every_trial(tmp_path, monkeypatch):
    import factorgraph_ai.sims.arm2dof.table1_figure as module
    from factorgraph_ai.sims import figure_style as S

    figs = []
    monkeypatch.setattr(module, "save_figure", lambda fig, path, **kw: figs.append(fig) or path)
    argv = ["table1", "--trials", "2", "--no-progress", "--plot", str(tmp_path / "t.png")]
    assert main([*argv, "--save", str(tmp_path / "t.npz"), "--json", str(tmp_path / "t.json")]) == 0
    assert S.audit(figs[0]) == []
    heights = [round(p.get_height(), 6) for p in figs[0].axes[1].patches]  # t_s: ours, then the paper's
    assert heights[4:] == [3.7, 5.15, 5.04, 5.86]
    rows = _json(tmp_path / "t.json")["rows"]
    with np.load(tmp_path / "t.npz") as z:  # each row is the mean of its trials (2 without, 2 with collision)
        for kind in ("AIC", "u-AIC"):
            assert list(z[f"{kind}/step/collision_duration"][:2]) == [0.0, 0.0]
            for metric, key in (("t_s", "t_s"), ("rmse_belief", "rmse"), ("e_ss", "e_ss")):
                trials = z[f"{kind}/step/{metric}"]
                assert np.mean(trials[:2]) == pytest.approx(rows[kind][key], rel=1e-12)
                assert np.mean(trials[2:]) == pytest.approx(rows[kind + " + coll."][key], rel=1e-12)


def test_each_study_lists_every_controller_it_builds():
    """--set is checked against Study.controllers: a registry name a study's module builds but does
    not list would take no --set (read from the module's source: its quoted registry names)."""
    import inspect
    import re

    from factorgraph_ai.models import controller_names
    from factorgraph_ai.sims.panda.studies import STUDIES

    names = set(controller_names("panda"))
    for study in STUDIES.values():
        module = inspect.getmodule(study.claims)
        quoted = set(re.findall(r"\"([a-z][a-z-]*)\"", inspect.getsource(module))) & names
        assert quoted and quoted <= set(study.controllers), f"{module.__name__} builds {quoted}"
        assert set(study.controllers) <= names


@pytest.mark.parametrize("plant, name", [("analytic", "arm2dof"), ("panda", "panda")])
def test_the_fault_experiment_runs_inside_the_scope_of_its_settings(plant, name, capsys, monkeypatch):
    """The whole experiment (not one --fault scenario): its controllers are made inside the scope,
    and the settings were checked against the plant (dt must be the plant's 1 ms)."""
    import factorgraph_ai.sims.faults.cli as cli

    seen = []
    monkeypatch.setattr(
        cli,
        "run_fault_goals",
        lambda p, s, goals, **k: seen.append(scoped_settings("uaic")) or dict.fromkeys(goals),
    )
    monkeypatch.setattr(cli, "_print_result", lambda *a: None)
    assert main(["faults", "--plant", plant, "--set", "uaic.kappa_mu=1e-4"]) == 0
    assert seen == [{"kappa_mu": 1e-4}] and scoped_settings("uaic") == {}
    assert main(["faults", "--plant", plant, "--set", "dt=0.002"]) == 2
    assert f"the {name} plant" in capsys.readouterr().err
