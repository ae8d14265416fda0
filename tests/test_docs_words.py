"""scripts/check_docs_words.py: the README, the docs pages and the rendered docstrings
describe the package as it is, with no account of its history."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location(
        "check_docs_words", ROOT / "scripts" / "check_docs_words.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["check_docs_words"] = module
    spec.loader.exec_module(module)
    return module


cdw = _script()


def test_readme_docs_and_docstrings_tell_no_history():
    hits = cdw.check()
    assert not hits, "\n".join(map(str, hits))


@pytest.mark.parametrize(
    ("text", "rule"),
    [
        ("the speed targets of issues 10 and 11", "an issue number"),
        ("on the issue-8 plant", "an issue number"),
        ("see #12 and issue #31", "an issue number"),
        ("retrained this session", "a session"),
        ("the policies were retrained by the same command", "what was retrained"),
        ("measured 17 Dec 2026", "a calendar date"),
        ("on December 16, the ratio", "a calendar date"),
        ("released 2026-12-21", "a calendar date"),
        ("two cores shared by four developers", "who ran it"),
        ("today's quiet-machine figure", "a day of the project"),
        ("on 2 shared cores", "the machine's sharing"),
        ("this 2-core machine shared, load 7-10", "the machine's sharing"),
        ("the recipe of /work/notes/recipe.md", "a local path of the team"),
        ("which is no longer the default", "a was/now narrative"),
        ('!!! note "What changed since 0.1.0"', "a was/now narrative"),
        ("the former 0.5 ms step", "a was/now narrative"),
        ("`--select-on validation`, now the default", "a was/now narrative"),
        ("an earlier model ended at 4.9 MPa", "a was/now narrative"),
        ("Main before this change (029f6d7)", "a commit as the baseline of a story"),
    ],
)
def test_each_rule_finds_its_words(text, rule):
    hits = list(cdw.scan(ROOT / "README.md", f"first line\n{text}\n"))
    assert rule in {h.rule for h in hits}, hits
    assert all(h.line == 2 for h in hits)


@pytest.mark.parametrize(
    "text",
    [
        "copyright the stewart-pin developers",  # the allow-list
        "'variance' 50 decaying 1e-4 per step",
        "the six valves draw on a shared, slightly sagging supply",
        "the previous run stays whole until the swap",
        "open an issue on the tracker",
        "a value of 10 may be refused",
        "release 0.2.0 of the package",
    ],
)
def test_descriptions_of_the_package_pass(text):
    assert not list(cdw.scan(ROOT / "README.md", text))


def test_pages_and_docstrings_are_scanned_but_not_comments_or_the_changelog(tmp_path):
    (tmp_path / "docs" / "guide").mkdir(parents=True)
    (tmp_path / "README.md").write_text("# title\n\nclean\n")
    (tmp_path / "CHANGELOG.md").write_text("- issue 11: the vector env\n")
    (tmp_path / "docs" / "guide" / "page.md").write_text("intro\n\nmeasured today\n")
    for pkg in cdw.PACKAGES:
        (tmp_path / pkg).mkdir()
    (tmp_path / "rl" / "mod.py").write_text(
        '"""A module."""\n\n# issue 3: a comment is not rendered\n'
        'X = 1\n"""The constant of issue 9, retrained."""\n\n'
        'def f():\n    """today: a docstring rule not checked in code"""\n'
    )
    hits = [str(h).replace(f"{tmp_path}/", "") for h in cdw.check(tmp_path)]
    assert hits == [
        'docs/guide/page.md:3: "today" (a day of the project)',
        'rl/mod.py:5: "issue 9" (an issue number)',
        'rl/mod.py:5: "retrained" (what was retrained)',
    ]


def test_main_exits_1_and_lists_the_hits(monkeypatch, capsys):
    hit = cdw.Hit(ROOT / "README.md", 3, "issue 8", "an issue number")
    monkeypatch.setattr(cdw, "check", lambda root=ROOT: [hit])
    assert cdw.main([]) == 1
    captured = capsys.readouterr()
    assert captured.out == 'README.md:3: "issue 8" (an issue number)\n'
    assert "1 place(s) narrate history" in captured.err
