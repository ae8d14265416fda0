"""What a researcher adopting the package relies on: version, licence, citation, types."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from importlib.metadata import version
from pathlib import Path

import yaml

import stewart_pin
from stewart_pin import cli

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
VERSION = PYPROJECT["project"]["version"]


def test_version_comes_from_the_package_metadata():
    assert stewart_pin.__version__ == version("stewart-pin")


def test_cli_version_prints_the_package_version(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"stewart-pin {stewart_pin.__version__}"


def test_console_entry_point_version():
    done = subprocess.run(
        [sys.executable, "-m", "stewart_pin", "--version"], capture_output=True, text=True
    )
    assert done.returncode == 0 and done.stdout.strip() == f"stewart-pin {stewart_pin.__version__}"


def test_licence_is_the_declared_bsd_3_clause():
    assert PYPROJECT["project"]["license"]["text"] == "BSD-3-Clause"
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License")
    assert "the stewart-pin developers" in text
    assert "Neither the name of the copyright holder" in text  # clause 3


def test_citation_names_this_version_and_the_reproduced_paper():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert str(cff["version"]) == VERSION
    assert cff["license"] == "BSD-3-Clause"
    (paper,) = [r for r in cff["references"] if r.get("doi") == "10.3390/eng6090212"]
    assert paper["journal"] == "Eng" and paper["year"] == 2025 and paper["volume"] == 6
    assert paper["authors"][0]["family-names"] == "Kong"


def test_changelog_has_a_section_for_this_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(rf"^## \[{re.escape(VERSION)}\] - \d{{4}}-\d{{2}}-\d{{2}}$", text, re.M)
    assert "## [Unreleased]" in text


def _changelog_releases() -> list[tuple[str, str]]:
    """(version, date) of every released section of the CHANGELOG, newest first."""
    text = (ROOT / "CHANGELOG.md").read_text()
    return re.findall(r"^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$", text, re.M)


def test_version_is_the_newest_release_everywhere():
    """pyproject.toml, the installed metadata (hence ``stewart-pin --version``), CITATION.cff
    (version and release date), the BibTeX of the citing page and the CHANGELOG's newest
    release name one version."""
    newest, date = _changelog_releases()[0]
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    bibtex = re.findall(r"version\s*=\s*\{([^}]*)\}", (ROOT / "docs/citing.md").read_text())
    installed = version("stewart-pin")
    assert installed == VERSION, (
        f"installed metadata says {installed}, pyproject.toml {VERSION}: "
        "reinstall (pip install -e .)"
    )
    assert {
        "pyproject.toml": VERSION,
        "CITATION.cff": str(cff["version"]),
        "docs/citing.md": bibtex[0] if len(bibtex) == 1 else bibtex,
        "CHANGELOG.md": newest,
    } == dict.fromkeys(
        ("pyproject.toml", "CITATION.cff", "docs/citing.md", "CHANGELOG.md"), VERSION
    )
    assert str(cff["date-released"]) == date


def test_changelog_releases_are_ordered_and_unreleased_comes_first():
    text = (ROOT / "CHANGELOG.md").read_text()
    releases = _changelog_releases()
    versions = [tuple(int(x) for x in v.split(".")) for v, _ in releases]
    assert versions == sorted(versions, reverse=True) and len(set(versions)) == len(versions)
    assert [d for _, d in releases] == sorted((d for _, d in releases), reverse=True)
    headings = re.findall(r"^## (.*)$", text, re.M)
    assert headings[0] == "[Unreleased]"


def test_a_minor_release_before_1_0_lists_its_breaking_changes_first():
    """Before 1.0 a minor version may break the API (the CHANGELOG's preamble): each such
    release opens with its breaking changes."""
    text = (ROOT / "CHANGELOG.md").read_text()
    sections = re.split(r"^## ", text, flags=re.M)
    for v, _ in _changelog_releases():
        major, minor, patch = (int(x) for x in v.split("."))
        if major == 0 and minor > 1 and patch == 0:
            (body,) = [s for s in sections if s.startswith(f"[{v}]")]
            first = re.search(r"^### (.*)$", body, re.M)
            assert first is not None and first.group(1) == "Breaking changes", v
            items = body.split("### Breaking changes", 1)[1].split("\n### ", 1)[0]
            assert items.count("\n- ") >= 1, v


def test_packages_ship_a_py_typed_marker():
    for pkg in ("stewart_pin", "rl", "viz"):
        assert (ROOT / pkg / "py.typed").is_file()
        assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"][pkg]


def test_sub_command_usage_names_the_command():
    done = subprocess.run(
        [sys.executable, "-m", "stewart_pin", "urdf", "--help"], capture_output=True, text=True
    )
    assert done.returncode == 0
    assert done.stdout.startswith("usage: stewart-pin urdf"), done.stdout[:200]
