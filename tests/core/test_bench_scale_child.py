"""`fgai bench scale`'s child processes (issue 19): each side imports its own library only,
and the two sides' modes and marginals agree.

The toolkit's side once ran after the whole benchmarks package had been imported (MuJoCo,
gymnasium, networkx) while GTSAM's library was imported after it: the CPU caches held
GTSAM's code and not the toolkit's. The child now runs as a script beside the package."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from factorgraph_ai.benchmarks import bench_scale

#: run the child script as bench_scale does, then report what the process had imported
PROBE = textwrap.dedent(
    """
    import json, runpy, sys
    sys.argv = [{script!r}, {side!r}, "6", {out!r}]
    runpy.run_path({script!r}, run_name="__main__")
    print(json.dumps(sorted(sys.modules)))
    """
)


def _run_child(side: str, out: Path) -> tuple[dict, list[str]]:
    script = str(Path(bench_scale.__file__).with_name("scale_child.py"))
    code = PROBE.format(script=script, side=side, out=str(out))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    timing, modules = done.stdout.strip().splitlines()[-2:]
    return json.loads(timing), json.loads(modules)


def test_the_toolkit_child_imports_no_benchmark_and_no_simulator(tmp_path):
    timing, modules = _run_child("toolkit", tmp_path / "toolkit.npz")
    assert timing["backend"] == "dense" and timing["cpu_seconds"] > 0
    assert "factorgraph_ai" in modules
    for foreign in ("factorgraph_ai.benchmarks", "mujoco", "gymnasium", "networkx", "gtsam"):
        assert foreign not in modules, f"the toolkit's child imported {foreign}"


def test_the_gtsam_child_imports_no_toolkit_and_both_sides_agree(tmp_path):
    pytest.importorskip("gtsam")
    _, modules = _run_child("gtsam", tmp_path / "gtsam.npz")
    assert "gtsam" in modules and "factorgraph_ai" not in modules
    _run_child("toolkit", tmp_path / "toolkit.npz")
    ours, theirs = np.load(tmp_path / "toolkit.npz"), np.load(tmp_path / "gtsam.npz")
    assert ours["mode"].shape == (6, 4) and ours["cov"].shape == (6, 4, 4)
    np.testing.assert_allclose(ours["mode"], theirs["mode"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(ours["cov"], theirs["cov"], rtol=0, atol=1e-11)
