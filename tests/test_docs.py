"""The documents: every one under docs/ is mapped in docs/index.md, every relative link of the
README and of docs/ resolves, and the README stays a front page (≤ 200 lines, the two set-up
commands on its first screen)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Markdown links ``[text](target)``; the target up to a ``#`` anchor or a title.
LINK = re.compile(r"\[[^\]]*\]\(([^)\s#]+)[^)]*\)")


def relative_links(text: str) -> list[str]:
    """The link targets of ``text`` that are files of the repository (not URLs, not anchors)."""
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t)]


def broken_links(files: list[Path]) -> list[str]:
    return [
        f"{f.relative_to(ROOT) if f.is_relative_to(ROOT) else f}: {t}"
        for f in files
        for t in relative_links(f.read_text(encoding="utf-8"))
        if not (f.parent / t).exists()
    ]


def test_the_link_reader_sees_links_and_skips_urls(tmp_path: Path) -> None:
    text = '[a](x.md) [b](https://e.org/y.md) [c](sub/z.md#part) ![d](f.png "t")'
    assert relative_links(text) == ["x.md", "sub/z.md", "f.png"]
    (tmp_path / "x.md").write_text("")
    page = tmp_path / "p.md"
    page.write_text(text)
    assert len(broken_links([page])) == 2  # sub/z.md and f.png do not exist there


def test_every_document_is_in_the_index() -> None:
    index = DOCS / "index.md"
    linked = {(DOCS / t).resolve() for t in relative_links(index.read_text(encoding="utf-8"))}
    documents = {p.resolve() for p in DOCS.rglob("*.md")} - {index.resolve()}
    missing = sorted(str(p.relative_to(DOCS)) for p in documents - linked)
    assert not missing, f"documents not mapped in docs/index.md: {missing}"


def test_relative_links_resolve() -> None:
    files = [ROOT / "README.md", ROOT / "pretrained" / "README.md", *sorted(DOCS.rglob("*.md"))]
    broken = broken_links(files)
    assert not broken, "links to nothing:\n" + "\n".join(broken)


def test_the_readme_is_a_front_page() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200, len(lines)
    first_screen = "\n".join(lines[:50])
    assert "bash .ci/train.sh" in first_screen and "bash .ci/test.sh" in first_screen
    assert "docs/index.md" in "\n".join(lines)
