"""--set KEY=VALUE and --config FILE.toml: settings from the command line, checked first."""

import json

import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.sims.options import parse_settings, settings_for


def test_values_are_read_as_toml():
    parsed = parse_settings(["Kp=300", "uaic.sigma_u=0.5", "Kd=[100, 20]", "variant=paper", "a.b=true"])
    assert parsed == {
        None: {"Kp": 300, "Kd": [100, 20], "variant": "paper"},
        "uaic": {"sigma_u": 0.5},
        "a": {"b": True},
    }


def test_a_plain_key_goes_to_every_controller_that_has_it():
    got = settings_for(parse_settings(["Kp=300", "kappa_mu=150", "aic.kappa_a=400"]), ("aic", "uaic"))
    assert got == {"aic": {"kappa_mu": 150, "kappa_a": 400}, "uaic": {"Kp": 300, "kappa_mu": 150}}


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["Kq=3"], "--set Kq: no setting of aic, uaic; valid: Kd, Ki, Kp"),
        (["pid.kp=3"], "this command runs aic, uaic, not pid"),
        (["Kp"], "write KEY=VALUE"),
    ],
)
def test_bad_settings_are_named_with_the_valid_ones(items, message):
    with pytest.raises(ValueError, match=message):
        settings_for(parse_settings(items), ("aic", "uaic"))


def test_set_changes_the_run_and_config_toml_gives_the_same(tmp_path, capsys):
    def run(*extra):
        path = tmp_path / "t.json"
        assert main(["table1", "--trials", "1", "--no-progress", "--json", str(path), *extra]) == 0
        return json.loads(path.read_text())["rows"]

    base, tuned = run(), run("--set", "uaic.Kp=300")
    assert tuned["AIC"] == base["AIC"] and tuned["u-AIC"] != base["u-AIC"]
    config = tmp_path / "uaic.toml"
    config.write_text('controller = "uaic"\nplant = "arm2dof"\n[options]\nKp = 300\n')
    assert run("--config", str(config)) == tuned


def test_an_unknown_setting_fails_before_the_run(capsys):
    assert main(["panda", "tracking", "--controller", "pid", "--set", "Kp=3"]) == 2
    assert "--set Kp: no setting of pid; valid: i_clamp, kd, ki, kp, n" in capsys.readouterr().err
