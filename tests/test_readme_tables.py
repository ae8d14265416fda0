"""The README: short, the two set-up commands, and a results block that is what
scripts/readme_tables.py makes of the shipped study and the controller ladder."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_README_CHARS = 6000


def _script():
    spec = importlib.util.spec_from_file_location(
        "readme_tables", ROOT / "scripts" / "readme_tables.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["readme_tables"] = module
    spec.loader.exec_module(module)
    return module


rt = _script()


def _study_pid_m() -> dict[int, np.ndarray]:
    summary = json.loads((rt.STUDY / "summary.json").read_text())
    return {
        c: np.asarray(summary["per_case"][str(c)]["pid"]["max_abs_error_m"][0]) for c in rt.CASES
    }


def _fake_ladder(pid: dict[int, np.ndarray]) -> dict[int, dict[str, np.ndarray]]:
    """A ladder whose PID is the study's and whose feedforward rungs are PID scaled."""
    return {
        c: {
            "pid": pid[c],
            "pid+ff": 0.5 * pid[c],
            "pid+ff+load": 0.9 * pid[c],
            "pid+ff+load+preview": 0.1 * pid[c],
        }
        for c in rt.CASES
    }


def test_readme_is_a_two_minute_read_with_the_two_set_up_commands():
    text = README.read_text()
    assert len(text) <= MAX_README_CHARS, (
        f"README.md has {len(text)} characters (limit {MAX_README_CHARS})"
    )
    assert (
        "```bash\npip install -e . && stewart-pin compare --case 2 --out out/compare2\n```" in text
    )
    assert '```bash\npip install -e ".[dev,sb3]" && python -m pytest -q\n```' in text


def test_readme_picture_is_checked_in():
    for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README.read_text()):
        path = ROOT / target
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", target


@pytest.mark.slow
def test_readme_results_block_is_what_the_study_and_the_ladder_give(capsys):
    """Runs the ladder (8 simulations) and reads rl/policies/study: the README may not drift."""
    assert rt.main(["--check"]) == 0, capsys.readouterr().out


def test_render_from_a_made_up_study():
    """Numbers placed in a study by hand come out where the table says they are."""
    pid = {1: np.full(6, 1e-3), 2: np.full(6, 4e-3)}
    per = {}
    for c in rt.CASES:
        # three seeds, worst-cylinder reductions 0.10, 0.30, 0.25 -> median 25 %, two meet the bar
        worst = [0.10, 0.30, 0.25]
        errors = [list(pid[c] * (1 - w)) for w in worst]
        per[str(c)] = {
            "pid": {"max_abs_error_m": [list(pid[c])], "reduction": [[0.0] * 6]},
            "best_fixed": {"max_abs_error_m": [list(0.85 * pid[c])], "reduction": [[0.15] * 6]},
            "ddpg_pid": {
                "seeds": [0, 1, 2],
                "worst_reduction": worst,
                "max_abs_error_m": errors,
                "meets_bar_every_cylinder": 2,
            },
        }
    summary = {
        "per_case": per,
        "worst_reduction_iqm": {
            "ddpg_pid": {"iqm": 0.2, "ci": [0.1, 0.3]},
            "best_fixed": {"iqm": 0.15, "ci": [0.15, 0.15]},
        },
        "probability_of_improvement": {"value": 0.75, "ci": [0.5, 1.0]},
    }
    ladder = _fake_ladder(pid)
    training = {"episodes": {1: 7, 2: 7}, "recipe": "`bar-v9`"}
    text = rt.render(summary, training, ladder, {1: 0.2, 2: 0.198})
    rows = {
        line.split(" | ")[0].strip("| "): line
        for line in text.splitlines()
        if line.startswith("| ")
    }
    assert rows["PID (8000, 0.1, 0.1), the paper's baseline"].endswith("| 1.000 mm | 4.000 mm |")
    assert "| 0.850 mm, 15.0 % | 3.400 mm, 15.0 % |" in rows["best fixed gains in the agent's box"]
    ddpg = rows["DDPG-PID, recipe `bar-v9`, median (range) of 3 seeds × 7 episodes"]
    assert ddpg.count("**0.750 mm, 25.0 % (10.0 % … 30.0 %); 2 of 3 seeds meet it**") == 1
    assert "**3.000 mm, 25.0 % (10.0 % … 30.0 %); 2 of 3 seeds meet it**" in ddpg
    assert rows["paper: DDPG-PID (against its own PID)"].endswith("| **20.0 %** | 19.8 % |")
    assert rows["`pid+ff`: valve-inverting flow feedforward"].endswith(
        "| **0.500 mm, 50.0 %** | **2.000 mm, 50.0 %** |"
    )
    assert rows["`pid+ff+load`: plus inverse dynamics and pressure build-up"].endswith(
        "| 0.900 mm, 10.0 % | 3.600 mm, 10.0 % |"
    )
    assert (
        "interquartile mean of DDPG-PID's worst-cylinder reduction is 20.0 % (95 % CI 10.0 % … 30.0 %)"
        in text
    )
    assert "the probability that DDPG-PID improves on them is 0.75 (0.50 … 1.00)" in text
    # the paper's PID errors (rl.compare.PAPER) against 1 and 4 mm on every cylinder
    paper = np.abs(np.concatenate([rt.paper_pid_m(1), rt.paper_pid_m(2)]))
    ratios = np.concatenate([np.full(6, 1e-3), np.full(6, 4e-3)]) / paper
    assert (
        f"{ratios.min():.2f}–{ratios.max():.2f} times the paper's (median {np.median(ratios):.2f})"
        in text
    )


def test_paper_worst_reduction_by_hand():
    # case 2, cylinder 5: 1 - 0.65 / 0.81 mm; every other cylinder is reduced more
    assert rt.paper_worst_reduction(2) == pytest.approx(1 - 0.65 / 0.81)
    assert rt.paper_worst_reduction(1) == pytest.approx(0.20)


def test_check_fails_with_a_diff_on_a_stale_block_and_the_rewrite_fixes_it(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(rt, "ladder_errors_m", lambda cases=rt.CASES: _fake_ladder(_study_pid_m()))
    readme = tmp_path / "README.md"
    readme.write_text(f"# title\n\n{rt.BEGIN}\n| made-up | 1 | 2 |\n{rt.END}\n\nafter\n")
    assert rt.main(["--check", "--readme", str(readme)]) == 1
    captured = capsys.readouterr()
    assert "-| made-up | 1 | 2 |" in captured.out and "is stale" in captured.err
    assert rt.main(["--readme", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("# title\n\n") and text.endswith(f"{rt.END}\n\nafter\n")
    assert "made-up" not in text and "| PID (8000, 0.1, 0.1)" in text
    assert rt.main(["--check", "--readme", str(readme)]) == 0


def test_a_study_made_on_another_plant_is_refused(monkeypatch):
    pid = _study_pid_m()
    moved = {c: pid[c] + (2 * rt.PID_AGREEMENT_M if c == 2 else 0.0) for c in rt.CASES}
    summary, training = rt.load_study(rt.STUDY)
    with pytest.raises(
        SystemExit,
        match=r"case 2: the ladder's PID errors differ from the shipped study's by 2e-07 m",
    ):
        rt.render(summary, training, _fake_ladder(moved), {1: 0.2, 2: 0.2})


def test_missing_markers_and_a_missing_study_are_one_line_errors(tmp_path):
    with pytest.raises(SystemExit, match="must hold each marker once"):
        rt.splice("no markers here\n", "block")
    with pytest.raises(SystemExit, match="must hold each marker once"):
        rt.splice(f"{rt.BEGIN}\n{rt.BEGIN}\n{rt.END}\n", "block")
    with pytest.raises(SystemExit, match=r"no .*summary.json \(a shipped study"):
        rt.load_study(tmp_path)
