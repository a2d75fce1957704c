"""mypy checks the whole package with no module exempt (issue 18 goal 7). ``.ci/run`` runs
mypy itself; this test keeps the configuration from drifting back to an exemption list."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _mypy_config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]


def test_mypy_covers_every_package_folder():
    assert set(_mypy_config()["files"]) == {"factorgraph_ai", "models", "sims", "benchmarks"}


def test_no_module_is_exempt_from_mypy():
    overrides = _mypy_config().get("overrides", [])
    exempt = [o["module"] for o in overrides if o.get("ignore_errors")]
    assert exempt == [], f"modules exempt from mypy (fix their types instead): {exempt}"
