"""Runs you can look at and trace: --plot, --save, MP4 video, provenance, --version."""

import json
import subprocess
import sys

import numpy as np
import pytest

from factorgraph_ai import __version__
from factorgraph_ai.cli import main
from factorgraph_ai.provenance import provenance

PROVENANCE_KEYS = {"version", "python", "numpy", "mujoco", "gtsam", "seed", "command", "date"}


def test_panda_run_writes_its_plot_arrays_video_and_json(tmp_path, capsys):
    out = {k: tmp_path / f"run.{k}" for k in ("png", "npz", "mp4", "json")}
    argv = ["panda", "collision", "--controller", "pid", "--seed", "3"]
    argv += ["--plot", str(out["png"]), "--save", str(out["npz"]), "--video", str(out["mp4"])]
    assert main([*argv, "--json", str(out["json"])]) == 0
    assert out["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(out["npz"]) as arrays:
        assert arrays["PID/q"].shape[1] == 7 and arrays["PID/t"].ndim == 1
    assert out["mp4"].read_bytes()[4:8] == b"ftyp"  # an MP4 container, written with no system ffmpeg
    record = json.loads(out["json"].read_text())["provenance"]
    assert PROVENANCE_KEYS <= set(record) and record["seed"] == 3
    assert record["command"].startswith("fgai panda collision")


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--plot", "x.jpg", "--plot x.jpg: use a file name ending in .png, .svg or .pdf"),
        ("--save", "x.csv", "--save x.csv: use a file name ending in .npz"),
        ("--video", "x.avi", "unknown video format .avi"),
    ],
)
def test_bad_output_paths_fail_before_the_run(tmp_path, capsys, monkeypatch, flag, value, message):
    monkeypatch.chdir(tmp_path)
    import factorgraph_ai.sims.panda.cli as cli

    monkeypatch.setattr(cli, "panda_controller", lambda *a, **k: pytest.fail("the run started"))
    assert main(["panda", "tracking", flag, value]) == 2
    assert message in capsys.readouterr().err


def test_figure_collision_plot_and_save(tmp_path, capsys):
    png, npz = tmp_path / "c.svg", tmp_path / "c.npz"
    assert main(["figure", "collision", "--plot", str(png), "--save", str(npz)]) == 0
    assert png.read_text().lstrip().startswith("<?xml")
    with np.load(npz) as arrays:
        assert {"AIC/q", "u-AIC/q", "u-AIC/spe"} <= set(arrays)


def test_table1_json_carries_provenance(tmp_path, capsys):
    path = tmp_path / "t.json"
    assert main(["table1", "--trials", "1", "--no-progress", "--seed", "2", "--json", str(path)]) == 0
    record = json.loads(path.read_text())["provenance"]
    assert record["seed"] == 2 and record["version"] == __version__
    assert record["command"] == f"fgai table1 --trials 1 --no-progress --seed 2 --json {path}"


def test_provenance_names_the_commit_in_a_checkout():
    record = provenance(seed=0)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    if len(commit) == 40:  # CI runs on a checkout; an installed wheel has none
        assert record["git_commit"] == commit


def test_version_from_one_source(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"fgai {__version__}"
    done = subprocess.run(
        [sys.executable, "-m", "factorgraph_ai", "--version"], capture_output=True, text=True
    )
    assert done.stdout.strip() == f"fgai {__version__}"
    from importlib.metadata import version

    assert version("factorgraph-ai") == __version__
