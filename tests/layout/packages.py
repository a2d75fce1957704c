"""The package layout as pyproject.toml declares it, for the layout tests: the roots of
``[tool.setuptools] package-dir`` and every package under them (a folder with an
``__init__.py``), by installed name. Nothing here is kept by hand."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def package_roots() -> dict[str, str]:
    """Installed name -> folder, e.g. {"factorgraph_ai.sims": "sims", ...}."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return dict(config["tool"]["setuptools"]["package-dir"])


def source_packages() -> dict[str, Path]:
    """Every package of the source tree: installed name -> its folder."""
    found = {}
    for name, folder in package_roots().items():
        for init in sorted((ROOT / folder).rglob("__init__.py")):
            parts = init.parent.relative_to(ROOT / folder).parts
            found[".".join((name, *parts))] = init.parent
    return found


def data_files() -> list[str]:
    """Every file of a package folder that is not Python source, as its path in the wheel."""
    files = []
    for name, folder in source_packages().items():
        for path in sorted(folder.iterdir()):
            sub = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
            if path.is_dir() and (path / "__init__.py").exists() or path.name == "__pycache__":
                continue
            for p in sub:
                if p.suffix not in (".py", ".pyc"):
                    files.append("/".join([*name.split("."), *p.relative_to(folder).parts]))
    return sorted(files)
