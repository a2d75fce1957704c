"""The README quickstart runs as written and gives the numbers its comments promise."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_readme_quickstart_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = python_blocks(ROOT / "README.md")
    assert blocks, "README has no python example"
    scope: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), scope)
    assert np.allclose(scope["m"]["x"], [1 / 6]) and np.allclose(scope["m"]["u"], [5 / 3])
    assert np.allclose(scope["b"]["x"], scope["m"]["x"], atol=1e-6)
    assert scope["check"].agrees(1e-8)
    assert (tmp_path / "scalar_uaic.png").stat().st_size > 1000
