"""The documentation holds together: README.md stays a short front door and every page's links land.

Reads only the Markdown files (README.md and docs/*.md); imports nothing of snakerl, so it runs in a second.
Anchors are matched against GitHub's heading slugs (lower case, punctuation dropped, spaces to hyphens, -1, -2
for repeats), which is what a reader clicking the link on GitHub gets.
"""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
README_LIMIT = 25_000  # bytes
LINE_LIMIT = 200  # characters
TEST_COMMAND = ('python3.11 -m venv .venv && . .venv/bin/activate && pip install -q -e ".[test,cluster]" && '
                'python -m pytest')  # what .ci/run runs: the README must show exactly this

FENCE = re.compile(r"^\s*(```|~~~)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
# [text](target) and ![alt](target); the text may hold one level of brackets and run over lines
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
CODE_SPAN = re.compile(r"(`+)(?:.|\n)*?(?<!`)\1(?!`)")


def prose_lines(text: str) -> list[str]:
    """The lines outside fenced and indented code blocks (code lines become empty, so numbering is kept)."""
    out, fenced, previous = [], False, ""
    for line in text.split("\n"):
        if FENCE.match(line):
            fenced = not fenced
            out.append("")
            continue
        indented_code = line.startswith("    ") and (not previous.strip() or previous == "\0")
        if fenced or indented_code:
            out.append("")
            previous = "\0" if indented_code else previous
            continue
        out.append(line)
        previous = line
    return out


def slug(heading: str) -> str:
    """GitHub's anchor for a heading's text."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # links and images: their text
    text = text.replace("`", "").lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for line in prose_lines(path.read_text()):
        m = HEADING.match(line)
        if not m:
            continue
        base = slug(m.group(2))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def links(path: Path) -> list[str]:
    text = "\n".join(prose_lines(path.read_text()))
    text = CODE_SPAN.sub("", text)
    return [m.group(1) for m in LINK.finditer(text)]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_and_anchor_resolves(page):
    broken = []
    for target in links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        dest = (page.parent / unquote(file_part)).resolve() if file_part else page
        if not dest.exists():
            broken.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading with anchor #{anchor} in {dest.relative_to(ROOT)}")
    assert not broken, f"{page.relative_to(ROOT)}: " + "; ".join(broken)


def test_docs_have_pages_and_links_are_found():
    """Guards the test itself: the pages exist and the link pattern finds the README's links."""
    assert len(PAGES) > 5
    found = links(README)
    assert "docs/research_log.md" in found and "results/paper/seed0/fig10_navigation_paths.png" in found


def test_readme_is_short():
    size = len(README.read_bytes())
    assert size < README_LIMIT, f"README.md is {size} bytes; keep it under {README_LIMIT} (move material to docs/)"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_long_lines_outside_fenced_code(page):
    long_lines, fenced = [], False
    for number, line in enumerate(page.read_text().split("\n"), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced and len(line) > LINE_LIMIT:
            long_lines.append(f"line {number} ({len(line)} chars)")
    assert not long_lines, f"{page.relative_to(ROOT)}: " + ", ".join(long_lines)


def test_readme_shows_the_ci_test_command():
    assert TEST_COMMAND in README.read_text()
    assert TEST_COMMAND in (ROOT / ".ci" / "run").read_text()


def test_slug_follows_github():
    assert slug("Fig. 8") == "fig-8"
    assert slug("The baselines' ordering") == "the-baselines-ordering"
    assert slug("Sweeps (Hydra multirun)") == "sweeps-hydra-multirun"
    assert slug("The env benchmark (`experiments/bench.py`)") == "the-env-benchmark-experimentsbenchpy"
    assert slug("R2 held at 0.5") == "r2-held-at-05"
