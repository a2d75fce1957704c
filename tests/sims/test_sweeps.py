"""Sweeps and tuning: a LocalCluster of 2 workers gives what this process gives, chunking
changes no number, an interrupted run resumes, and bad specs name their field."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.sims.arm2dof import Arm2DofParams
from factorgraph_ai.sims.arm2dof.plant import Arm2Dof
from factorgraph_ai.sims.sweeps import (
    EngineOptions,
    FolderError,
    SpecError,
    load_config,
    run_sweep,
    run_tune,
    sweep_spec,
    tune_spec,
)
from factorgraph_ai.sims.sweeps.panda_runs import run_panda_chunk

INLINE = EngineOptions("inline")

ARM = {
    "plant": "arm2dof",
    "controllers": ["aic", "uaic"],
    "trials": 6,
    "chunk": 4,
    "duration": 1.5,
    "seed": 3,
    "initial": {"spread": 0.05},
    "collision": {"probability": 0.5, "start": [0.2, 0.5], "duration": [0.2, 0.4]},
    "model_error": {"mass": 20, "inertia": 10, "friction": 10},
    "noise": {"scale": [0.5, 2.0]},
}

TUNE = {
    "plant": "arm2dof",
    "controller": "uaic",
    "trials": 3,
    "parallel": 2,
    "space": {
        "kappa_mu": {"low": 100.0, "high": 300.0, "log": True},
        "Kp": {"low": 0.5, "high": 2.0, "scale": "preset"},
    },
    "weights": {"overshoot_pct": 1.0, "rms_jerk": 0.01},
    "scenario": [{"trials": 2, "duration": 1.0, "model_error": {"mass": 20}}],
}


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0"
    ) as c:
        yield c.scheduler_address


def test_a_sweep_on_two_workers_equals_the_in_process_run(cluster, tmp_path):
    spec = sweep_spec(ARM)
    here = run_sweep(spec, tmp_path / "inline", INLINE)
    # the figures are drawn once (in-process, checked below): the cluster's run is checked by numbers
    there = run_sweep(spec, tmp_path / "cluster", EngineOptions(scheduler=cluster), figures=False)
    _same(here.trials, there.trials)
    assert list(here.trials["controller"]) == ["aic"] * 6 + ["uaic"] * 6
    assert set(here.files) == {"trials", "summary", "summary_md", "distributions", "model_error"}
    header = (tmp_path / "cluster" / "trials.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["controller", "trial", "goal_q1", "goal_q2"] and "mass_error_pct" in header
    assert "| uaic | rmse_belief | 6 |" in (tmp_path / "cluster" / "summary.md").read_text()


def test_a_tuning_search_on_two_workers_equals_the_in_process_search(cluster, tmp_path):
    spec = tune_spec(TUNE)
    here = run_tune(spec, tmp_path / "inline", INLINE, report=lambda _: None, plots=False)
    there = run_tune(spec, tmp_path / "cluster", EngineOptions(scheduler=cluster), report=lambda _: None)
    assert [t.value for t in here.study.trials] == [t.value for t in there.study.trials]
    assert here.paper_value == here.study.trials[0].value  # the preset is proposal 0
    assert here.best_value <= here.paper_value
    config = load_config(tmp_path / "cluster" / "best.json")
    assert (config.controller, config.plant) == ("uaic", "arm2dof")
    assert config.build().n == 2
    assert {"history_png", "importances_png"} <= set(there.files)


def test_chunking_changes_no_number(tmp_path):
    one = run_sweep(sweep_spec({**ARM, "chunk": 6}), tmp_path / "a", INLINE, figures=False)
    three = run_sweep(sweep_spec({**ARM, "chunk": 2}), tmp_path / "b", INLINE, figures=False)
    _same(one.trials, three.trials)


def test_per_trial_arms_equal_each_arm_alone():
    arms = [Arm2DofParams(m1=2.0), Arm2DofParams(m2=3.0, D=(90.0, 100.0))]
    batch = Arm2Dof(2, params=arms, noise_std=[[1e-3, 1e-3], [2e-3, 0.0]], trial_ids=[0, 1])
    alone = [
        Arm2Dof(1, params=a, noise_std=n, trial_ids=[k])
        for k, (a, n) in enumerate(zip(arms, [1e-3, [2e-3, 0.0]]))
    ]
    for _ in range(50):
        batch.step(np.array([[1.0, -2.0], [1.0, -2.0]]))
        for arm in alone:
            arm.step(np.array([[1.0, -2.0]]))
    np.testing.assert_array_equal(batch.q, np.concatenate([a.q for a in alone]))
    np.testing.assert_array_equal(batch.sense()[0], np.concatenate([a.sense()[0] for a in alone]))


def test_an_interrupted_sweep_keeps_its_chunks_and_resumes(tmp_path):
    spec = sweep_spec(ARM)

    def stop_after_first(chunk, arrays):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path / "run", INLINE, on_chunk=stop_after_first)
    assert len(list((tmp_path / "run" / "chunks").glob("*.npz"))) == 1
    with pytest.raises(FolderError, match="--resume"):
        run_sweep(spec, tmp_path / "run", INLINE)
    resumed = run_sweep(spec, tmp_path / "run", INLINE, resume=True, figures=False)
    _same(resumed.trials, run_sweep(spec, tmp_path / "fresh", INLINE, figures=False).trials)
    other = sweep_spec({**ARM, "seed": 4})
    with pytest.raises(FolderError, match="different spec"):
        run_sweep(other, tmp_path / "run", INLINE, resume=True)


def _toml(spec: dict) -> str:
    def value(v):
        return json.dumps(v)

    top = [f"{k} = {value(v)}" for k, v in spec.items() if not isinstance(v, dict)]
    tables = [
        f"[{k}]\n" + "\n".join(f"{a} = {value(b)}" for a, b in v.items())
        for k, v in spec.items()
        if isinstance(v, dict)
    ]
    return "\n".join(top + tables) + "\n"


def test_resume_after_a_killed_fgai_sweep(tmp_path):
    # 2 s trials: the test is about whole chunks and the resume, not the numbers; 12 one-trial
    # chunks of 2 s still outlast the first chunk the kill waits for
    spec = {**ARM, "controllers": ["uaic"], "trials": 12, "chunk": 1, "duration": 2.0}
    path = tmp_path / "spec.toml"
    path.write_text(_toml(spec))
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "factorgraph_ai.cli",
        "sweep",
        str(path),
        "--out",
        str(out),
        "--scheduler",
        "inline",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "MPLBACKEND": "Agg"}
    )
    try:
        deadline = time.monotonic() + 60
        while not list(out.glob("chunks/*.npz")) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    kept = len(list(out.glob("chunks/*.npz")))
    assert 1 <= kept < 12 and not list(out.glob("chunks/.*"))  # whole chunks only, no temporary left
    assert main(["sweep", str(path), "--out", str(out), "--scheduler", "inline", "--resume"]) == 0
    fresh = run_sweep(sweep_spec(spec), tmp_path / "fresh", INLINE, figures=False)
    assert (out / "trials.csv").read_text() == (tmp_path / "fresh" / "trials.csv").read_text()
    assert len(fresh.trials["trial"]) == 12


def test_panda_runs_on_threads_equal_the_sequential_runs():
    tables = {
        "model_error": {"mass": 20, "friction": 20},
        "collision": {"start": [0.2, 0.4], "duration": 0.5},
    }
    ids = np.arange(3)
    seq = run_panda_chunk(tables, "collision", "uaic", {}, 0, ids, 1.2, threads=1)
    thr = run_panda_chunk(tables, "collision", "uaic", {}, 0, ids, 1.2, threads=2)
    _same(seq, thr)
    assert np.ptp(seq["mass_error_pct"]) > 0 and np.all(np.isfinite(seq["e_ss"]))


def test_panda_runs_on_reused_simulators_and_unpickled_controllers_equal_fresh_ones(monkeypatch):
    """A chunk's runs reuse their thread's simulator (where nothing can change its model beyond
    a reset) and copy the controller by unpickling: the numbers of a controller deep-copied and
    a simulator built for every run, here with a run of another experiment (a disturbance
    script: never reused) and a perturbed model in between, on one thread and on two."""
    import copy

    from factorgraph_ai.sims.sweeps import panda_runs

    noise, mass = {"noise": {"scale": 1.0}}, {"model_error": {"mass": 20}}

    def chunks(threads: int) -> list[dict]:
        return [
            run_panda_chunk(noise, "tracking", "uaic", {}, 1, np.arange(3), 4.3, threads),
            run_panda_chunk(noise, "interaction", "aic", {}, 2, np.arange(2), 1.5, threads),
            run_panda_chunk(mass, "tracking", "uaic", {}, 3, np.arange(2), 4.3, threads),
            run_panda_chunk(noise, "tracking", "uaic", {}, 4, np.arange(3), 4.3, threads),
        ]

    reused = chunks(1) + chunks(2)
    monkeypatch.setattr(panda_runs, "_copy_of", copy.deepcopy)
    monkeypatch.setattr(panda_runs, "_reused_sim", lambda exp: None)
    fresh = chunks(1)
    for i, arrays in enumerate(reused):
        for k in fresh[i % 4]:
            np.testing.assert_array_equal(arrays[k], fresh[i % 4][k], err_msg=f"chunk {i}, {k}")


@pytest.mark.parametrize(
    "change, field",
    [
        ({"controllers": ["aic", "lqr"]}, "unknown controller 'lqr'"),
        ({"controllers": ["impedance"]}, "controller 'impedance' has no tuning for arm2dof"),
        ({"colision": {}}, "unknown parameter 'colision'"),
        ({"collision": {"start": [3.0, 1.0]}}, r"\[collision\] start = \[3.0, 1.0\] is an empty range"),
        ({"model_error": {"masses": 20}}, r"unknown parameter 'masses' in \[model_error\]"),
        ({"model_error": {"mass": 120}}, r"\[model_error\] mass must be a percentage"),
        ({"goals": {"low": 1.0, "high": -1.0}}, r"\[goals\] low = .* empty range"),
        ({"options": {"uaic": {"kappa": 1.0}}}, r"\[options.uaic\]: unknown parameter 'kappa'"),
        ({"trials": 0}, "trials must be a whole number >= 1"),
        ({"experiment": "tracking"}, "experiment is for the Panda only"),
    ],
)
def test_a_bad_sweep_spec_names_its_field(change, field):
    with pytest.raises(SpecError, match=field):
        sweep_spec({**ARM, **change})


@pytest.mark.parametrize(
    "change, field",
    [
        ({"controller": "lqr"}, "controller: unknown controller 'lqr'"),
        ({"space": {"kappa": {"low": 1.0, "high": 2.0}}}, r"\[space.kappa\]: unknown parameter 'kappa'"),
        ({"space": {"kappa_mu": {"low": 2.0, "high": 2.0}}}, "empty range"),
        ({"weights": {"tracking_rmse": 1.0}}, "'tracking_rmse': no scenario measures it"),
        ({"weights": {"speed": 1.0}}, "unknown metric 'speed'"),
        ({"scenario": [{"colision": {}}]}, r"\[\[scenario\]\] 1: unknown parameter 'colision'"),
    ],
)
def test_a_bad_tuning_spec_names_its_field(change, field):
    with pytest.raises(SpecError, match=field):
        tune_spec({**TUNE, **change})


def test_the_command_line_reports_a_bad_spec_file_by_name(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(_toml({**ARM, "controllers": ["lqr"]}))
    assert main(["sweep", str(path), "--out", str(tmp_path / "x"), "--scheduler", "inline"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "unknown controller 'lqr'" in err
    assert main(["sweep", str(tmp_path / "missing.toml"), "--scheduler", "inline"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_a_preset_file_feeds_fgai_panda_and_is_checked(tmp_path, capsys):
    best = tmp_path / "best.json"
    best.write_text(json.dumps({"controller": "uaic", "plant": "panda", "options": {"kappa_mu": 40.0}}))
    assert main(["panda", "collision", "--config", str(best), "--json", str(tmp_path / "m.json")]) == 0
    assert json.loads((tmp_path / "m.json").read_text())["controller"] == "uaic"
    assert "kappa_mu" in capsys.readouterr().out
    assert main(["table1", "--trials", "1", "--config", str(best), "--no-progress"]) == 2
    assert "tunes uaic for panda, not for arm2dof" in capsys.readouterr().err
    best.write_text(json.dumps({"controller": "uaic", "plant": "panda", "options": {"gain": 1}}))
    with pytest.raises(SpecError, match="unknown parameter 'gain'"):
        load_config(best)
