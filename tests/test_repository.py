"""The repository explains itself: it cites the thesis and its own docs/, never documents outside
it, and names no command that does not exist."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = [p for folder in ("quad_drake", "tests", "benchmarks", "notebooks", "docs", "missions")
           for p in (ROOT / folder).rglob("*") if p.suffix in {".py", ".ipynb", ".md", ".toml"}]
SOURCES.append(ROOT / "README.md")
OUTSIDE = re.compile(r"SPEC\.md|SPEC §|ARCHITECTURE\.md|STYLE\.md|\.\./shared")


def test_no_citation_of_documents_outside_the_repository():
    here = Path(__file__).name
    cited = [f"{p.relative_to(ROOT)}:{i}" for p in SOURCES if p.name != here
             for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if OUTSIDE.search(line)]
    assert not cited, cited


def test_cited_docs_exist():
    cited = {m.group(0) for p in SOURCES for m in re.finditer(r"docs/[\w.-]+\.md", p.read_text(errors="replace"))}
    missing = sorted(c for c in cited if not (ROOT / c).exists())
    assert cited and not missing, missing


def test_no_docstring_names_a_command_that_does_not_exist():
    from quad_drake.cli import build_parser

    commands = set(build_parser()._subparsers._group_actions[0].choices)
    named = {m.group(1) for p in SOURCES
             for m in re.finditer(r"`quad-drake ([a-z]+)", p.read_text(errors="replace"))}
    assert named and named <= commands, named - commands
