"""Every python example in README.md and docs/*.md runs as written (each page in its own
namespace, its blocks in order, from a scratch folder with an img/ subfolder). A block that
opens with ``# file: NAME.py`` is also saved as that file in the scratch folder, which is on
the Python path, as a user would save it (docs/custom-model.md's module for --controller)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_page_examples_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "img").mkdir()
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.syspath_prepend(str(tmp_path))
    scope = {"__name__": f"docs_{page.stem}"}
    for i, block in enumerate(python_blocks(page)):
        saved = re.match(r"# file: (\w+\.py)\n", block)
        if saved:
            (tmp_path / saved.group(1)).write_text(block)
        exec(compile(block, f"{page.name} block {i + 1}", "exec"), scope)


def test_every_docs_page_has_an_example():
    for page in PAGES:
        if page.name == "README.md":
            continue
        assert python_blocks(page) or "no-example" in page.read_text(), f"{page.name} has no runnable example"


def test_docs_images_exist():
    for page in PAGES:
        for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text()):
            assert (page.parent / link).exists(), f"{page.name} embeds missing image {link}"
