"""The docs say what is: every command they name exists, every benchmark figure carries its date
and command, history (commit hashes) lives in CHANGELOG.md, and every test they cite exists."""

from __future__ import annotations

import argparse
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
CHANGELOG = ROOT / "CHANGELOG.md"

# `make X` or `grasplook X Y` inside backticks, or at the start of a line in a code block.
_CODE_SPAN = re.compile(r"`([^`\n]+)`")
_FENCE = re.compile(r"^```.*?^```", re.S | re.M)
_DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")
_HEX = re.compile(r"(?<![0-9A-Za-z_./-])[0-9a-f]{7,40}(?![0-9A-Za-z_-])")
_TEST_REF = re.compile(r"\b(tests/[\w/]+\.py)(?:::(\w+))?")


def _code_snippets(text: str) -> list[str]:
    """Inline code spans and the lines of fenced code blocks, without their comments."""
    snippets = [m.group(1) for m in _CODE_SPAN.finditer(_FENCE.sub("", text))]
    for block in _FENCE.findall(text):
        snippets += [re.split(r"(?:^|\s)#", line)[0] for line in block.splitlines()[1:-1]]  # comments are prose
    return snippets


def _commands(word: str) -> list[tuple[str, list[str]]]:
    """(doc name, words after *word*) for every `word ...` command the docs show."""
    found = []
    pattern = re.compile(rf"(?:^|[\s;&|(]){word}\s+([^#|;&>]*)")
    for doc in DOCS + [CHANGELOG]:
        for snippet in _code_snippets(doc.read_text()):
            for m in pattern.finditer(snippet.strip()):
                found.append((doc.name, m.group(1).split()))
    return found


def _make_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([a-zA-Z][\w-]*):", text, re.M))


def test_every_make_target_the_docs_name_exists():
    targets = _make_targets()
    named = {(doc, words[0]) for doc, words in _commands("make")
             if words and re.fullmatch(r"[a-z][\w-]*", words[0])}
    assert named, "no `make X` found in the docs: the pattern is broken"
    missing = sorted(f"{doc}: make {t}" for doc, t in named if t not in targets)
    assert not missing, f"not a Makefile target: {missing}"


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_every_grasplook_command_the_docs_name_exists():
    from grasplook.cli import build_parser

    top = _subcommands(build_parser())
    checked, missing = 0, []
    for doc, words in _commands("grasplook"):
        if not words or not re.fullmatch(r"[a-z][\w-]*", words[0]):
            continue  # `grasplook --help`, a placeholder
        checked += 1
        sub = top.get(words[0])
        if sub is None:
            missing.append(f"{doc}: grasplook {words[0]}")
            continue
        second = _subcommands(sub)
        if second and len(words) > 1 and re.fullmatch(r"[a-z][\w-]*", words[1]) and words[1] not in second:
            missing.append(f"{doc}: grasplook {words[0]} {words[1]}")
    assert checked, "no `grasplook X` found in the docs: the pattern is broken"
    assert not missing, f"no such command: {missing}"


def _tables(text: str) -> list[list[list[str]]]:
    """Markdown tables as lists of rows of cells (header first, the --- row left out)."""
    tables, current = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                current.append(cells)
        elif current:
            tables.append(current)
            current = []
    return tables


def test_every_benchmark_figure_carries_its_date_and_command():
    text = (ROOT / "docs" / "benchmarks.md").read_text()
    tables = _tables(text)
    figures = [t for t in tables if t[0][:2] != ["script", "measures"]]
    assert len(figures) >= 10, "docs/benchmarks.md should hold one table per area"
    bad = []
    for table in figures:
        header = [h.lower() for h in table[0]]
        if "date" not in header or "command" not in header:
            bad.append(f"table {table[0]}: no date or command column")
            continue
        d, c = header.index("date"), header.index("command")
        for row in table[1:]:
            if len(row) != len(header):
                bad.append(f"{row[0]}: {len(row)} cells, header has {len(header)}")
            elif not _DATE.fullmatch(row[d]) or "`" not in row[c]:
                bad.append(f"{row[0]}: date {row[d]!r}, command {row[c]!r}")
    assert not bad, "docs/benchmarks.md: every figure needs a YYYY-MM-DD date and a command in backticks:\n" + \
        "\n".join(bad)


def _commits(tokens: set[str]) -> set[str]:
    """The tokens that name a commit of this repository."""
    if not tokens:
        return set()
    try:
        out = subprocess.run(["git", "cat-file", "--batch-check"], cwd=ROOT, capture_output=True, text=True,
                             input="".join(f"{t}^{{commit}}\n" for t in sorted(tokens)), timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        pytest.skip("git is not available")
    return {t for t, line in zip(sorted(tokens), out.splitlines()) if " commit " in line}


def test_no_doc_names_a_commit_outside_the_changelog():
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    tokens = {(doc.relative_to(ROOT).as_posix(), t) for doc in DOCS for t in _HEX.findall(doc.read_text())}
    commits = _commits({t for _, t in tokens})
    offenders = sorted(f"{doc}: {t}" for doc, t in tokens if t in commits)
    assert not offenders, f"history belongs in CHANGELOG.md, the docs say what is: {offenders}"


def test_every_test_the_docs_and_the_changelog_cite_exists():
    missing = []
    for doc in DOCS + [CHANGELOG]:
        for path, name in set(_TEST_REF.findall(doc.read_text())):
            file = ROOT / path
            if not file.is_file():
                missing.append(f"{doc.name}: {path}")
            elif name and not re.search(rf"^(async )?def {name}\(", file.read_text(), re.M):
                missing.append(f"{doc.name}: {path}::{name}")
    assert not missing, f"cited but not there: {missing}"


def test_the_changelog_keeps_a_changelog_layout():
    text = CHANGELOG.read_text()
    sections = re.findall(r"^## (.+)$", text, re.M)
    assert sections and sections[0] == "[Unreleased]", "CHANGELOG.md starts with ## [Unreleased]"
    dates = sections[1:]
    assert all(_DATE.fullmatch(s.split(" - ")[-1].strip("[]")) for s in dates), dates
    keys = [s.split(" - ")[-1].strip("[]") for s in dates]
    assert keys == sorted(keys, reverse=True) and len(set(keys)) == len(keys), "dated sections, newest first"
    kinds = set(re.findall(r"^### (.+)$", text, re.M))
    assert kinds <= {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}, kinds
