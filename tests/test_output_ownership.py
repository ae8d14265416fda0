"""A command writes only into what it may own, and destroys nothing it did not write.

One test per rule (special files refused, symlinks followed, permissions kept, a run
directory's kind, a user's files kept), then a Hypothesis "filesystem adversary" that puts
every kind of thing at an output path (files of other kinds, FIFOs, a device, symlinks,
other commands' run directories, read-only parents) and checks that nothing outside the
command's own files changes. The commands are called in-process with tiny work (the same
``run_command`` / ``claim_run_dir`` / atomic writes the real ones use), so it is fast.

Never is a real device under /dev written: a device is only ever one made in the test's own
directory (``os.mknod``, as root), or handed to the checks that create nothing.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import stat
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rl import train as train_cli
from stewart_pin import cli
from stewart_pin.outputs import (
    MANIFEST,
    OutputError,
    atomic_write_bytes,
    check_output_path,
    claim_run_dir,
    dir_lock,
    run_command,
    run_kind,
    run_output,
)
from tests.test_rl_cli import TINY

OUTPUTS = ("recording.npz", "metrics.json", "*.png")


def _run(out: Path, kind: str = "simulate", files: tuple[str, ...] = ("metrics.json",)) -> None:
    """A complete run directory of ``kind`` at ``out`` (its manifest names the files)."""
    with run_output(out, f"stewart-pin {kind} --out {out}", kind=kind) as stage:
        for name in files:
            (stage / name).write_text(f"{kind} {name}")


def _work(stage: Path) -> int:
    (stage / "metrics.json").write_text("{}")
    (stage / "recording.npz").write_bytes(b"npz")
    return 0


def _simulate_like(out: Path) -> int:
    """``stewart-pin simulate``'s output machinery with a run that takes no time."""
    return run_command("simulate", ["--out", str(out)], out, _work, OUTPUTS)


def _train_args(run: Path, *extra: str) -> train_cli.Args:
    import tyro

    return tyro.cli(train_cli.Args, args=[*TINY, "--run-dir", str(run), *extra])


def _tree(root: Path) -> dict[str, tuple]:
    """Everything under ``root``: type, permission bits and contents (a link's target)."""
    found: dict[str, tuple] = {}
    for dirpath, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(dirpath) / name
            st_ = os.lstat(p)
            kind = stat.S_IFMT(st_.st_mode)
            if stat.S_ISLNK(st_.st_mode):
                body: object = os.readlink(p)
            elif stat.S_ISREG(st_.st_mode):
                body = p.read_bytes()
            else:
                body = None
            found[str(p.relative_to(root))] = (kind, stat.S_IMODE(st_.st_mode), body)
    return found


# ------------------------------------------------------------------ special files
def test_a_fifo_as_a_file_output_is_refused_before_any_work(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert cli.main(["urdf", "--out", str(fifo)]) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin urdf: --out {fifo} is a FIFO, not a regular file; refusing to write to it\n"
    )
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and sorted(os.listdir(tmp_path)) == ["pipe"]


def test_a_fifo_as_an_export_is_refused_before_any_work(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert cli.main(["view", "--export", str(fifo)]) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin view: error: --export {fifo} is a FIFO, not a regular file; refusing to "
        "write to it\n"
    )
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_a_fifo_as_a_run_directory_is_refused(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert cli.main(["simulate", "--out", str(fifo)]) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin simulate: --out {fifo} is a FIFO, not a directory; refusing to write to it\n"
    )
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and sorted(os.listdir(tmp_path)) == ["pipe"]


def test_a_device_is_refused_by_the_checks_which_create_nothing():
    # /dev/null itself is only handed to the check, which never writes
    with pytest.raises(OutputError, match="^--out /dev/null is a character device, not a regular"):
        check_output_path("/dev/null", "--out", kind="file")
    with pytest.raises(OutputError, match="^--export /dev/null is a character device, not a dir"):
        check_output_path("/dev/null", "--export", kind="dir")


def test_a_device_node_is_never_replaced_by_an_atomic_write(tmp_path):
    node = tmp_path / "null"
    try:  # a /dev/null of the test's own (root only): replacing it would harm nothing
        os.mknod(node, stat.S_IFCHR | 0o600, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("making a device node needs root")
    with pytest.raises(OutputError, match="is a character device, not a regular file"):
        atomic_write_bytes(node, b"x")
    assert stat.S_ISCHR(os.lstat(node).st_mode) and sorted(os.listdir(tmp_path)) == ["null"]


# ------------------------------------------------------------------ symlinks
def test_a_symlinked_file_output_is_followed_not_replaced(tmp_path):
    target, link = tmp_path / "real.urdf", tmp_path / "link.urdf"
    target.write_text("old")
    link.symlink_to(target.name)
    assert cli.main(["urdf", "--out", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == "real.urdf"
    assert target.read_text().startswith("<?xml")


def test_a_symlinked_run_directory_is_followed_and_leaves_nothing_behind(tmp_path, capsys):
    real, link = tmp_path / "runs" / "r1", tmp_path / "latest"
    _run(real)
    link.symlink_to(real)
    for _ in range(2):  # a second run into the link works as the first
        assert _simulate_like(link) == 0
        assert link.is_symlink() and os.readlink(link) == str(real)
        assert run_kind(real) == "simulate" and (real / "recording.npz").exists()
    assert sorted(os.listdir(tmp_path)) == ["latest", "runs"]
    assert sorted(os.listdir(real.parent)) == [".r1.lock", "r1"]


def test_a_dangling_symlink_is_refused_as_a_run_directory(tmp_path, capsys):
    link = tmp_path / "latest"
    link.symlink_to(tmp_path / "gone")
    assert _simulate_like(link) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin simulate: --out {link} is a symlink to {tmp_path / 'gone'} (which does not "
        "exist); give a directory\n"
    )
    assert link.is_symlink() and sorted(os.listdir(tmp_path)) == ["latest"]


def test_a_stale_staging_symlink_does_not_block_later_runs(tmp_path):
    out = tmp_path / "r"
    (tmp_path / ".r.incomplete").symlink_to(tmp_path / "elsewhere")  # left by a killed run
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "keep.txt").write_text("keep")
    assert _simulate_like(out) == 0
    assert (tmp_path / "elsewhere" / "keep.txt").read_text() == "keep"  # not followed
    assert not os.path.lexists(tmp_path / ".r.incomplete")


# ------------------------------------------------------------------ permissions
@pytest.mark.parametrize("mode", [0o644, 0o600, 0o755])
def test_an_atomic_write_keeps_the_files_permissions(tmp_path, mode):
    path = tmp_path / "x.urdf"
    path.write_text("old")
    path.chmod(mode)
    atomic_write_bytes(path, b"new")
    assert stat.S_IMODE(path.stat().st_mode) == mode and path.read_bytes() == b"new"


def test_a_new_file_gets_the_permissions_of_a_plain_open(tmp_path):
    plain = tmp_path / "plain"
    plain.write_text("")
    atomic_write_bytes(tmp_path / "atomic", b"")
    assert stat.S_IMODE((tmp_path / "atomic").stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)


# ------------------------------------------------------------------ kinds
def test_a_run_directory_says_which_command_made_it(tmp_path):
    assert _simulate_like(tmp_path / "r") == 0
    manifest = json.loads((tmp_path / "r" / MANIFEST).read_text())
    assert manifest["kind"] == "simulate" and manifest["complete"] is True
    assert manifest["files"] == ["metrics.json", "recording.npz"]


def test_simulate_refuses_a_training_run_directory(tmp_path, capsys):
    run = tmp_path / "t"
    with claim_run_dir(run, "train", "stewart-pin train", "--run-dir"):
        (run / "checkpoint.pt").write_bytes(b"ckpt")
    assert _simulate_like(run) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin simulate: --out {run} is a train run directory, not a simulate one: a "
        "simulate run does not write into it; choose another --out\n"
    )
    assert (run / "checkpoint.pt").read_bytes() == b"ckpt"


def test_train_refuses_a_simulate_run_as_its_run_dir(tmp_path, capsys):
    out = tmp_path / "s"
    _run(out)
    before = _tree(tmp_path)
    assert train_cli.train(_train_args(out)) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin train: --run-dir {out} is a simulate run directory, not a train one: a "
        "train run does not write into it; choose another --run-dir\n"
    )
    assert _tree(tmp_path) == before


def test_train_refuses_a_simulate_run_as_its_policy_out(tmp_path, capsys):
    out = tmp_path / "s"
    _run(out)
    assert train_cli.train(_train_args(tmp_path / "t", "--policy-out", str(out))) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin train: --policy-out {out} is a simulate run directory, not a policy one: "
        "a policy run does not write into it; choose another --policy-out\n"
    )
    assert not (tmp_path / "t").exists()


def test_evaluate_refuses_a_training_run_directory(tmp_path, capsys):
    run = tmp_path / "t"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"ckpt")  # a training from before manifests
    (run / "progress.csv").write_text("episode\n1\n")
    assert cli.main(["evaluate", "--out", str(run)]) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin evaluate: --out {run} is a train run directory, not an evaluate one: "
        "an evaluate run does not write into it; choose another --out\n"
    )
    assert sorted(os.listdir(run)) == ["checkpoint.pt", "progress.csv"]


def test_a_manifest_without_a_kind_is_judged_by_its_command_and_files(tmp_path):
    for name, manifest, kind in [
        ("a", {"complete": True, "command": "stewart-pin simulate --out a"}, "simulate"),
        ("b", {"complete": True, "command": "stewart-pin train --policy-out b"}, "policy"),
        ("c", {"complete": True, "command": "python x.py", "files": ["gains.csv"]}, "evaluate"),
        ("d", {"complete": True, "command": "?", "files": ["notes.txt"]}, "unknown"),
    ]:
        (tmp_path / name).mkdir()
        (tmp_path / name / MANIFEST).write_text(json.dumps(manifest))
        assert run_kind(tmp_path / name) == kind, name
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "tb").mkdir()  # a training killed before its first checkpoint
    assert run_kind(tmp_path / "e") == "train"


def test_a_damaged_manifest_is_refused_not_replaced(tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / MANIFEST).write_text("{cut")
    assert _simulate_like(out) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"stewart-pin simulate: --out {out}: its run.json cannot be read (")
    assert err.count("\n") == 1 and (out / MANIFEST).read_text() == "{cut"


# ------------------------------------------------------------------ locks
@pytest.mark.parametrize(
    "argv",
    [["simulate"], ["evaluate"], ["compare", "--case", "2"], ["report"]],
    ids=lambda a: a[0],
)
def test_a_second_writer_of_a_run_directory_is_refused(tmp_path, capsys, argv):
    out = tmp_path / "r"
    with dir_lock(out):  # the lock the first writer holds (beside the directory)
        assert cli.main([*argv, "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin {argv[0]}: --out {out} is in use by another run (pid {os.getpid()}); "
        "wait for it to finish or choose another directory\n"
    )
    assert not out.exists()


# ------------------------------------------------------------------ a user's files
def test_a_users_notes_in_a_run_directory_stay_when_the_run_is_replaced(tmp_path):
    out = tmp_path / "r"
    _run(out, files=("metrics.json", "old.png"))
    (out / "notes.txt").write_text("my notes")
    (out / "mine").mkdir()
    (out / "mine" / "plot.py").write_text("print(1)")
    assert _simulate_like(out) == 0
    assert (out / "notes.txt").read_text() == "my notes"
    assert (out / "mine" / "plot.py").read_text() == "print(1)"
    assert not (out / "old.png").exists()  # the previous run's own file goes with it
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["files"] == ["metrics.json", "recording.npz"]  # the notes are not ours
    assert _simulate_like(out) == 0 and (out / "notes.txt").read_text() == "my notes"


def test_a_users_file_named_as_an_output_is_refused_not_overwritten(tmp_path, capsys):
    out = tmp_path / "r"
    _run(out, files=("metrics.json",))
    (out / "recording.npz").write_bytes(b"mine")  # not in the run's manifest
    assert _simulate_like(out) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin simulate: --out {out} holds recording.npz, which its run did not write "
        "(it is not in its run.json) and this run would overwrite; move it away first\n"
    )
    assert (out / "recording.npz").read_bytes() == b"mine"


# ------------------------------------------------------------------ the adversary
TARGETS = (
    "absent",
    "file",
    "empty-dir",
    "users-dir",
    "fifo",
    "device",
    "symlink-to-file",
    "symlink-to-run",
    "symlink-dangling",
    "simulate-run",
    "evaluate-run",
    "policy-run",
    "train-run",
    "legacy-train-run",
    "sweep-run",
    "same-kind-run-with-notes",
    "damaged-manifest",
    "under-a-file",
)
COMMANDS = ("urdf", "simulate", "evaluate", "train-run-dir")
COMMAND_KIND = {"simulate": "simulate", "evaluate": "evaluate", "train-run-dir": "train"}


def _plant(root: Path, target: str, command: str, mode: int) -> Path:
    """Put ``target`` at ``root/work/out`` (and bystanders around it); the path to give."""
    work = root / "work"
    work.mkdir()
    (root / "bystander.txt").write_text("do not touch")
    (work / "neighbour.txt").write_text("do not touch either")
    out = work / "out"
    kind = COMMAND_KIND.get(command, "simulate")
    if target == "file":
        out.write_text("someone's file")
        out.chmod(mode)
    elif target == "empty-dir":
        out.mkdir()
    elif target == "users-dir":
        out.mkdir()
        (out / "thesis.tex").write_text("years of work")
    elif target == "fifo":
        os.mkfifo(out)
    elif target == "device":
        try:
            os.mknod(out, stat.S_IFCHR | 0o600, os.makedev(1, 3))  # a /dev/null of our own
        except PermissionError:
            os.mkfifo(out)
    elif target == "symlink-to-file":
        (root / "real.txt").write_text("linked file")
        (root / "real.txt").chmod(mode)
        out.symlink_to(root / "real.txt")
    elif target == "symlink-to-run":
        _run(root / "runs" / "r1", kind)
        out.symlink_to(root / "runs" / "r1")
    elif target == "symlink-dangling":
        out.symlink_to(root / "gone")
    elif target.endswith("-run") and target.split("-")[0] in ("simulate", "evaluate", "policy"):
        _run(out, target.split("-")[0])
    elif target == "train-run":
        with claim_run_dir(out, "train", "stewart-pin train", "--run-dir"):
            (out / "checkpoint.pt").write_bytes(b"ckpt")
    elif target == "legacy-train-run":
        out.mkdir()
        (out / "checkpoint.pt").write_bytes(b"ckpt")
        (out / "progress.csv").write_text("episode\n1\n")
    elif target == "sweep-run":
        with claim_run_dir(out, "sweep", "stewart-pin sweep", "--out"):
            (out / "sweep.jsonl").write_text("{}\n")
    elif target == "same-kind-run-with-notes":
        if kind == "train":
            with claim_run_dir(out, "train", "stewart-pin train", "--run-dir"):
                (out / "checkpoint.pt").write_bytes(b"ckpt")
        else:
            _run(out, kind)
        (out / "notes.txt").write_text("my notes")
        (out / "sub").mkdir()
        (out / "sub" / "more.txt").write_text("more notes")
    elif target == "damaged-manifest":
        out.mkdir()
        (out / MANIFEST).write_text("{cut")
    elif target == "under-a-file":
        (work / "afile").write_text("a file, not a folder")
        out = work / "afile" / "out"
    return out


def _command(command: str, out: Path) -> int:
    with contextlib.redirect_stdout(None), contextlib.redirect_stderr(None):
        if command == "urdf":
            return cli.main(["urdf", "--out", str(out)])
        if command in ("simulate", "evaluate"):
            return run_command(command, ["--out", str(out)], out, _work, OUTPUTS)
        try:  # a training's --run-dir: claimed, then its files added
            with claim_run_dir(out, "train", "stewart-pin train", "--run-dir") as d:
                (d / "checkpoint.pt").write_bytes(b"new ckpt")
                (d / "progress.csv").write_text("episode\n1\n2\n")
        except OutputError:
            return 2
        return 0


def _owned(root: Path, out: Path, command: str, before: dict[str, tuple]) -> set[str]:
    """What the command may have changed (relative to ``root``): its own files only."""
    real = Path(os.path.realpath(out))
    rel = str(real.relative_to(root)) if real.is_relative_to(root) else None
    if rel is None:
        return set()
    parent = str(Path(rel).parent)
    mine = {str(Path(parent) / f".{real.name}.lock"), parent}  # the lock beside it
    if command == "urdf":
        return mine | {rel}
    names = (
        {"checkpoint.pt", "progress.csv"}
        if command == "train-run-dir"
        else {"metrics.json", "recording.npz"}
    )
    mine |= {rel, f"{rel}/{MANIFEST}", *(f"{rel}/{n}" for n in names)}
    try:  # the previous run's own files (its manifest's) go when it is replaced
        old = json.loads(before[f"{rel}/{MANIFEST}"][2])
        mine |= {f"{rel}/{n}" for n in old.get("files", [])}
    except (KeyError, TypeError, ValueError):
        pass
    return mine


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    target=st.sampled_from(TARGETS),
    command=st.sampled_from(COMMANDS),
    mode=st.sampled_from([0o600, 0o644, 0o444]),
    read_only_parent=st.booleans(),
)
def test_nothing_outside_a_commands_own_files_changes(target, command, mode, read_only_parent):
    root = Path(tempfile.mkdtemp(prefix="adversary-"))
    try:
        out = _plant(root, target, command, mode)
        if read_only_parent and out.parent.is_dir():
            out.parent.chmod(0o555)  # refused, except for root, who may write anyway
        before = _tree(root)
        code = _command(command, out)
        (root / "work").chmod(0o755)
        after = _tree(root)
        owned = _owned(root, out, command, before)
        changed = {p for p in before.keys() | after.keys() if before.get(p) != after.get(p)} - {
            "work"
        }
        assert changed <= owned, (code, sorted(changed - owned))
        if code != 0:  # a refusal changes nothing but the lock file
            assert {p for p in changed if not p.endswith(".lock")} == set(), sorted(changed)
        for p, entry in before.items():  # special files and links stay what they were
            if entry[0] in (stat.S_IFIFO, stat.S_IFCHR, stat.S_IFLNK):
                assert after.get(p) == entry, p
        assert not [p for p in after if p.endswith(".incomplete")]
        if code == 0 and target in ("file", "symlink-to-file"):  # its permissions kept
            assert stat.S_IMODE(os.stat(out).st_mode) == mode
        if code == 0 and target == "same-kind-run-with-notes":
            real = Path(os.path.realpath(out))
            assert (real / "notes.txt").read_text() == "my notes"
            assert (real / "sub" / "more.txt").read_text() == "more notes"
        if target in ("fifo", "device", "symlink-dangling", "damaged-manifest", "under-a-file"):
            assert code == 2
        if target in ("train-run", "legacy-train-run", "sweep-run", "users-dir"):
            assert code == (0 if COMMAND_KIND.get(command) == "train" and "train" in target else 2)
    finally:
        for d, _, _ in os.walk(root):
            with contextlib.suppress(OSError):
                os.chmod(d, 0o755)
        shutil.rmtree(root, ignore_errors=True)
