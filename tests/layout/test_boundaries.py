"""The layout's rules, checked on the source tree: no private core names outside the core,
no function over 80 lines, every sub-package's ``__all__`` importable."""

import ast
import importlib
from pathlib import Path

import pytest

from .packages import package_roots, source_packages

ROOT = Path(__file__).resolve().parents[2]
#: The source folders of the installed packages (pyproject's package-dir), the core first.
PACKAGES = tuple(package_roots().values())
OUTSIDE_CORE = (*(f for f in PACKAGES if f != "factorgraph_ai"), "tests", "docs")


def _python_files(*folders):
    for folder in folders:
        yield from sorted((ROOT / folder).rglob("*.py"))


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (
        name.startswith("__") and name.endswith("__")
    )  # __version__ is public


def _private_core_imports(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        found += [n for n in names if n.startswith("factorgraph_ai.") and _is_private(n.split(".")[1])]
    return found


def test_nothing_outside_the_core_imports_a_private_core_module():
    offenders = {
        str(p.relative_to(ROOT)): bad
        for p in _python_files(*OUTSIDE_CORE)
        if (bad := _private_core_imports(p))
    }
    assert offenders == {}


def test_no_private_core_attribute_is_used_outside_the_core():
    # fe._something or fgai._something: the public API only across package lines
    offenders = []
    for p in _python_files(*(f for f in PACKAGES if f != "factorgraph_ai")):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Attribute):
                if node.value.attr == "fe" and node.attr.startswith("_"):
                    offenders.append(f"{p.relative_to(ROOT)}:{node.lineno} fe.{node.attr}")
    assert offenders == []


def _long_functions(limit: int) -> list[str]:
    long = []
    for p in _python_files(*PACKAGES):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > limit:
                    long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({length} lines)")
    return long


def test_no_function_is_over_80_lines():
    assert _long_functions(80) == []


@pytest.mark.parametrize("module", sorted(source_packages()))
def test_every_name_in_all_exists(module):
    mod = importlib.import_module(module)
    assert hasattr(mod, "__all__"), f"{module} declares no __all__"
    missing = [name for name in mod.__all__ if not hasattr(mod, name)]
    assert missing == []


def _imported_modules(path: Path, package: str) -> list[str]:
    """Every module ``path`` (a module of ``package``) imports, relative imports resolved."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            found.append(".".join([*base, *([node.module] if node.module else [])]))
    return found


#: The robots' packages and the applications built on top of them: a robot never imports one.
ROBOTS = ("factorgraph_ai.sims.arm2dof", "factorgraph_ai.sims.panda")
APPLICATIONS = ("factorgraph_ai.sims.sweeps", "factorgraph_ai.sims.faults", "factorgraph_ai.sims.reproduce")


def test_no_import_runs_back_up_from_a_robot_to_an_application():
    offenders = []
    for name, folder in source_packages().items():
        if not name.startswith(ROBOTS):
            continue
        for p in sorted(folder.glob("*.py")):
            bad = [m for m in _imported_modules(p, name) if m.startswith(APPLICATIONS)]
            offenders += [f"{p.relative_to(ROOT)} imports {m}" for m in bad]
    assert offenders == []
