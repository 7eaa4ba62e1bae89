"""Every relative link in the README, the docs pages and the results records names a file that exists.

Checks Markdown inline links and images, ``[text](target)`` and ``![alt](target)``, outside code spans and fenced
code blocks. URLs with a scheme (``https:``, ``mailto:``) and pure anchors (``#section``) are skipped; a
``#fragment`` after a path is dropped and the path is checked (anchors inside the docs site are checked by
``mkdocs build --strict``, ``make docs``).
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: a fenced code block: ``` or ~~~ at the start of a line, up to the same fence (or the end of the file)
_FENCE = re.compile(r"^ {0,3}(`{3,}|~{3,}).*?(?:^ {0,3}\1[ \t]*$|\Z)", re.MULTILINE | re.DOTALL)
#: an inline code span: a run of backticks up to the same run
_CODE_SPAN = re.compile(r"(`+)(?!`).*?(?<!`)\1(?!`)", re.DOTALL)
#: an inline link or image: [text](target "title"), target optionally in <...>
_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*(<[^>]*>|[^\s)]+)(?:\s+\"[^\"]*\")?\s*\)")
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def markdown_files(root: Path = ROOT) -> list[Path]:
    """The pages whose links are checked: README.md, docs/*.md and results/*/README.md."""
    files = [root / "README.md", *sorted((root / "docs").glob("*.md")), *sorted(root.glob("results/*/README.md"))]
    return [f for f in files if f.is_file()]


def relative_links(text: str) -> list[str]:
    """Targets of the inline links and images in Markdown `text` that point at a file: no scheme, not an anchor."""
    text = _CODE_SPAN.sub("", _FENCE.sub("", text))
    targets = []
    for m in _LINK.finditer(text):
        target = m.group(1).strip("<>")
        if target and not target.startswith("#") and not _SCHEME.match(target):
            targets.append(target)
    return targets


def broken_links(page: Path) -> list[str]:
    """The relative link targets of `page` whose file (the part before any ``#``) does not exist."""
    broken = []
    for target in relative_links(page.read_text(encoding="utf-8")):
        path = target.split("#", 1)[0].split("?", 1)[0]
        if not (page.parent / path).exists():
            broken.append(target)
    return broken


def test_the_checker_finds_a_broken_link_and_ignores_code(tmp_path):
    (tmp_path / "there.md").write_text("x")
    page = tmp_path / "page.md"
    page.write_text("[ok](there.md) [ok too](there.md#part) [web](https://example.org/x.md) [anchor](#a)\n"
                    "![missing image](img/none.png) [missing](docs/none.md#part)\n"
                    "`[in code](none1.md)`\n```\n[in a fence](none2.md)\n```\n")
    assert broken_links(page) == ["img/none.png", "docs/none.md#part"]


def test_the_pages_exist():
    names = {p.relative_to(ROOT).as_posix() for p in markdown_files()}
    assert "README.md" in names and any(n.startswith("docs/") for n in names)


@pytest.mark.parametrize("page", markdown_files(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page):
    assert broken_links(page) == [], f"{page.relative_to(ROOT)}: links to files that do not exist"
