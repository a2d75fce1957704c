"""The package list, discovered: every folder with an ``__init__.py`` under each root of
pyproject.toml's ``[tool.setuptools] package-dir`` (factorgraph_ai/, models/, sims/,
benchmarks/) becomes a package under that root's installed name, e.g. sims/faults ->
factorgraph_ai.sims.faults. Everything else is configured in pyproject.toml; pyproject's
TOML cannot discover packages under a renamed root, which is why this file exists."""

import tomllib
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
ROOTS = tomllib.loads((HERE / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]

setup(
    packages=[
        f"{name}.{sub}" if sub else name
        for name, folder in ROOTS.items()
        for sub in ["", *find_packages(str(HERE / folder))]
    ]
)
