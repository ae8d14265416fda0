"""Fail when the README, the docs pages or the rendered docstrings narrate the project's history.

The documentation describes the package as it is, each figure with the command that
reproduces it; the story of how it got there (issue numbers, sessions, what was retrained
when, who shared the machine) belongs in ``CHANGELOG.md``, which is not checked.  This
script looks for the words of such a story:

* in ``README.md`` and every ``docs/**/*.md`` page: every rule of :data:`RULES`;
* in the docstrings of ``stewart_pin``, ``rl`` and ``viz`` (what the API reference
  renders): the rules marked ``docstrings`` (a sweep's "session" is a term there).

A phrase of :data:`ALLOWED` is never reported (it is masked before the rules run).
Prints ``path:line: "match" (rule)`` for each hit and exits 1 if there is any.

Run:  ``python scripts/check_docs_words.py`` (CI runs it); ``--list-rules`` prints the rules.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = ("README.md", "docs")
PACKAGES = ("stewart_pin", "rl", "viz")
# month names and their abbreviations as whole words ("may" left out: "10 may be")
_MONTHS = (
    r"(?:jan(?:uary)?|feb(?:ruary)?|mar(?:ch)?|apr(?:il)?|june?|july?|aug(?:ust)?"
    r"|sep(?:t(?:ember)?)?|oct(?:ober)?|nov(?:ember)?|dec(?:ember)?)\b\.?"
)


@dataclass(frozen=True)
class Rule:
    name: str
    pattern: re.Pattern[str]
    docstrings: bool = False
    """Also checked in the packages' docstrings."""


def _rule(name: str, regex: str, docstrings: bool = False) -> Rule:
    return Rule(name, re.compile(regex, re.IGNORECASE), docstrings)


RULES: tuple[Rule, ...] = (
    _rule("an issue number", r"\b(?:issues?|pull request|PR)[-\s]*#?\d+", docstrings=True),
    _rule("a session", r"\bsessions?\b"),
    _rule("what was retrained", r"\bre-?train(?:ed|ing|s)?\b", docstrings=True),
    _rule("a calendar date", rf"\b\d{{1,2}}(?:st|nd|rd|th)?\s+{_MONTHS}(?:\s+\d{{4}})?"),
    _rule("a calendar date", rf"\b{_MONTHS}\s+\d{{1,2}}(?:st|nd|rd|th)?\b(?:,?\s+\d{{4}})?"),
    _rule("a calendar date", r"\b20\d\d-[01]\d-[0-3]\d\b"),
    _rule("who ran it", r"\b(?:developers?|engineers?|colleagues?|teammates?)\b"),
    _rule("a day of the project", r"\b(?:today|yesterday|tonight|this morning|last night)\b"),
    _rule(
        "the machine's sharing",
        r"\bshared\s+(?:by\s+(?:\w+\s+)?(?:people|others|users)|machine|(?:\w+\s+)?cores?\b)"
        r"|\b(?:machine|cores?)\s+(?:was\s+|is\s+)?shared\b|\bother (?:jobs|users|runs) on\b",
    ),
    _rule("a local path of the team", r"/work/|/home/\w+|\bnotes/recipe"),
    _rule(
        "a was/now narrative",
        r"\bno longer\b|\bused to be\b|\bchanged (?:after|since|in)\b|\bwhat changed\b"
        r"|\bsince (?:version |v)?\d+\.\d+|\bformer(?:ly)?\b|\bpreviously\b"
        r"|\bthe (?:previous|earlier|old) (?:version|plant|code|kernel|policies|policy)\b"
        r"|\bnow the default\b|\ban earlier (?:model|run|version|plant|code)\b",
    ),
    _rule("a commit as the baseline of a story", r"\b(?:main|the code) before (?:this|the|it)\b"),
)
"""What a description of the package does not say (the CHANGELOG may)."""

ALLOWED: tuple[str, ...] = (
    "the stewart-pin developers",  # the copyright holder (LICENSE, CITATION.cff)
)
"""Phrases that are never reported."""


@dataclass(frozen=True)
class Hit:
    path: Path
    line: int
    text: str
    rule: str

    def __str__(self) -> str:
        where = self.path.relative_to(ROOT) if self.path.is_relative_to(ROOT) else self.path
        return f'{where}:{self.line}: "{self.text}" ({self.rule})'


def _mask(text: str) -> str:
    """``text`` with every allowed phrase blanked out (same length, so lines stay put)."""
    for phrase in ALLOWED:
        text = re.sub(re.escape(phrase), lambda m: " " * len(m.group(0)), text, flags=re.I)
    return text


def scan(path: Path, text: str, first_line: int = 1, docstring: bool = False) -> Iterator[Hit]:
    """The hits of the rules (only the docstring ones if ``docstring``) in ``text``."""
    masked = _mask(text)
    for rule in RULES:
        if docstring and not rule.docstrings:
            continue
        for m in rule.pattern.finditer(masked):
            line = first_line + masked.count("\n", 0, m.start())
            yield Hit(path, line, " ".join(m.group(0).split()), rule.name)


def pages(root: Path = ROOT) -> list[Path]:
    """README.md and every Markdown page under docs/."""
    out = []
    for name in PAGES:
        path = root / name
        out += sorted(path.rglob("*.md")) if path.is_dir() else [path]
    return out


def docstrings(path: Path) -> Iterator[tuple[int, str]]:
    """(first line, text) of every string statement in a module: the docstrings of the
    module, its classes and functions, and the attribute docstrings mkdocstrings renders."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            yield node.lineno, node.value.value


def check(root: Path = ROOT) -> list[Hit]:
    """Every hit in the pages and the packages' docstrings, in file order."""
    hits: list[Hit] = []
    for page in pages(root):
        hits += scan(page, page.read_text())
    for pkg in PACKAGES:
        for module in sorted((root / pkg).rglob("*.py")):
            for line, text in docstrings(module):
                hits += scan(module, text, first_line=line, docstring=True)
    return hits


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list-rules", action="store_true", help="print the rules and exit")
    args = parser.parse_args(argv)
    if args.list_rules:
        for rule in RULES:
            where = "pages and docstrings" if rule.docstrings else "pages"
            print(f"{rule.name} ({where}): {rule.pattern.pattern}")
        return 0
    hits = check()
    for hit in hits:
        print(hit)
    if hits:
        print(
            f"check_docs_words: {len(hits)} place(s) narrate history; describe the package "
            "as it is and move the story to CHANGELOG.md",
            file=sys.stderr,
        )
        return 1
    print(
        f"check_docs_words: {len(pages())} pages and the docstrings of {', '.join(PACKAGES)} clean"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
