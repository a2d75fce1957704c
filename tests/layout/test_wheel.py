"""Install = imports: the built wheel holds every package of the source tree (a folder with an
``__init__.py`` under a root of pyproject's package-dir) and every data file beside them.
The wheel is built as a user would (``pip wheel --no-deps``); ``.ci/run`` also installs it
non-editable into a fresh venv and runs ``fgai`` from it."""

import shutil
import subprocess
import sys
import zipfile

import pytest

from .packages import ROOT, data_files, source_packages

#: What a clean checkout does not hold: a build from a copy without them sees what CI sees (a
#: stale build/lib would otherwise slip old modules into the wheel).
NOT_IN_A_CHECKOUT = (
    ".git",
    ".venv",
    "build",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    ".hypothesis",
    "results",
)


@pytest.fixture(scope="module")
def wheel_names(tmp_path_factory):
    source, out = tmp_path_factory.mktemp("source") / "tree", tmp_path_factory.mktemp("wheel")
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(*NOT_IN_A_CHECKOUT))
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(source)],
        check=True,
        capture_output=True,
    )
    (wheel,) = out.glob("factorgraph_ai-*.whl")
    with zipfile.ZipFile(wheel) as z:
        return set(z.namelist())


def test_the_layout_is_discovered():
    packages = source_packages()
    assert {
        "factorgraph_ai",
        "factorgraph_ai.models",
        "factorgraph_ai.sims",
        "factorgraph_ai.benchmarks",
    } <= set(packages)
    assert "factorgraph_ai.sims.faults" in packages  # the package a hand-kept list once left out


@pytest.mark.slow
def test_every_package_is_in_the_wheel(wheel_names):
    missing = [
        name for name in source_packages() if "/".join(name.split(".")) + "/__init__.py" not in wheel_names
    ]
    assert missing == []


@pytest.mark.slow
def test_every_data_file_is_in_the_wheel(wheel_names):
    assert "factorgraph_ai/py.typed" in data_files()
    assert [f for f in data_files() if f not in wheel_names] == []


@pytest.mark.slow
def test_every_module_is_in_the_wheel(wheel_names):
    modules = [
        "/".join([*name.split("."), p.name])
        for name, folder in source_packages().items()
        for p in folder.glob("*.py")
    ]
    assert [m for m in modules if m not in wheel_names] == []
