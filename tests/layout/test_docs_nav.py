"""The docs site is complete: every page of docs/ is in mkdocs.yml's nav, every nav entry is a
page, and docs/index.md's "Where to go next" links every other page."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted(p.name for p in (ROOT / "docs").glob("*.md"))


def _nav_pages() -> list[str]:
    """The nav's page files, read from mkdocs.yml's ``nav:`` block (``  - Title: page.md``)."""
    text = (ROOT / "mkdocs.yml").read_text()
    block = re.search(r"^nav:\n((?:[ \t]+.*\n)+)", text, re.M)
    assert block, "mkdocs.yml has no nav"
    return re.findall(r":\s*(\S+\.md)\s*$", block.group(1), re.M)


def test_every_page_is_in_the_nav():
    nav = _nav_pages()
    assert [p for p in PAGES if p not in nav] == []
    assert [p for p in nav if p not in PAGES] == []
    assert len(nav) == len(set(nav))


def test_the_index_links_every_page():
    index = (ROOT / "docs" / "index.md").read_text()
    linked = set(re.findall(r"\]\(([\w-]+\.md)\)", index))
    assert [p for p in PAGES if p != "index.md" and p not in linked] == []
