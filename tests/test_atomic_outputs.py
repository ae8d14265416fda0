"""Nothing a person or a later command trusts is lost: failures injected inside the writes.

Failures are made to happen exactly where they hurt (``os.fsync`` or ``os.replace``
raising, a disk that fills half-way through a file, SIGINT/SIGKILL delivered from inside
a write), not by racing a timer, and after each the previous complete output must be
intact, no temporary file left beside it, and the message exact.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from stewart_pin import cli, outputs
from stewart_pin.outputs import (
    MANIFEST,
    DirLock,
    OutputError,
    atomic_write_bytes,
    check_output_path,
    is_complete,
    run_output,
)

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--case", "1", "--duration-s", "5.1", "--no-progress", "--no-plots"]


def _files(directory: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(directory)): p.read_bytes()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.startswith("."))


# ------------------------------------------------------------------ one file
@pytest.mark.parametrize("fails", ["fsync", "replace", "write"])
def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch, fails):
    target = tmp_path / "metrics.json"
    target.write_bytes(b"old contents")
    full = OSError(errno.ENOSPC, "No space left on device")
    if fails == "fsync":
        monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(full))
    elif fails == "replace":
        monkeypatch.setattr(os, "replace", lambda a, b: (_ for _ in ()).throw(full))
    else:  # the disk fills half-way through the file
        real_fdopen = os.fdopen

        class HalfFull:
            def __init__(self, f):
                self.f = f

            def write(self, data):
                self.f.write(data[: len(data) // 2])
                raise full

            def __getattr__(self, name):
                return getattr(self.f, name)

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                self.f.close()

        monkeypatch.setattr(os, "fdopen", lambda fd, mode: HalfFull(real_fdopen(fd, mode)))
    with pytest.raises(OSError) as info:
        atomic_write_bytes(target, b"new contents, longer than the old ones")
    assert str(info.value) == "[Errno 28] No space left on device"
    assert target.read_bytes() == b"old contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]


def test_an_interrupt_inside_a_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "recording.npz"
    target.write_bytes(b"old")

    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == [
        "recording.npz"
    ]


# ------------------------------------------------------------------ path checks
def test_output_paths_are_checked_before_anything_is_made(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError) as info:
        check_output_path(blocker, "--out")
    assert str(info.value) == f"--out {blocker} is a file, not a directory"
    with pytest.raises(OutputError) as info:
        check_output_path(blocker / "a" / "b", "--out")
    assert str(info.value) == f"--out {blocker / 'a' / 'b'} lies under {blocker}, which is a file"
    with pytest.raises(OutputError) as info:
        check_output_path(tmp_path, "--export", kind="file")
    assert str(info.value) == f"--export {tmp_path} is a directory; give a file name"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_directory_is_refused(tmp_path):
    tmp_path.chmod(0o500)
    try:
        with pytest.raises(OutputError, match="no permission to write"):
            check_output_path(tmp_path / "out")
    finally:
        tmp_path.chmod(0o700)


# ------------------------------------------------------------------ run directories
def test_a_run_directory_is_replaced_whole_or_not_at_all(tmp_path):
    out = tmp_path / "run"
    with run_output(out, "first") as stage:
        (stage / "a.txt").write_text("1")
        (stage / "b.txt").write_text("1")
    first = _files(out)
    assert is_complete(out) and json.loads(first[MANIFEST])["files"] == ["a.txt", "b.txt"]
    with pytest.raises(RuntimeError, match="boom"), run_output(out, "second") as stage:
        (stage / "a.txt").write_text("2")
        raise RuntimeError("boom")
    assert _files(out) == first  # the previous complete run, byte for byte
    assert _leftovers(tmp_path) == [".run.lock"]
    with run_output(out, "third") as stage:
        (stage / "c.txt").write_text("3")
    assert sorted(_files(out)) == ["c.txt", MANIFEST]  # no stale file of the first run
    assert json.loads((out / MANIFEST).read_text())["command"] == "third"


def test_a_directory_of_someone_elses_files_is_not_replaced(tmp_path):
    (tmp_path / "thesis.tex").write_text("precious")
    with pytest.raises(OutputError) as info, run_output(tmp_path, "x", known=("*.png",)):
        pass
    assert str(info.value) == (
        f"--out {tmp_path} holds thesis.tex, which this command does not write (it is no run "
        f"directory: no {MANIFEST}); choose a new or empty directory"
    )
    assert (tmp_path / "thesis.tex").read_text() == "precious"


def test_a_second_run_into_the_same_directory_is_refused(tmp_path):
    out = tmp_path / "run"
    with DirLock(tmp_path / ".run.lock", "--out x"):
        t0 = time.perf_counter()
        code = cli.main(["simulate", *SHORT, "--out", str(out)])
        assert code == 2 and time.perf_counter() - t0 < 5.0  # refused before the work
    assert not out.exists()


def test_the_lock_message_names_the_holder(tmp_path):
    with DirLock(tmp_path / ".lock", "--run-dir r"), pytest.raises(OutputError) as info:
        DirLock(tmp_path / ".lock", "--run-dir r").acquire()
    assert str(info.value) == (
        f"--run-dir r is in use by another run (pid {os.getpid()}); wait for it to finish "
        "or choose another directory"
    )


# ------------------------------------------------------------------ every command
def _blocked(tmp_path: Path) -> tuple[Path, Path]:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    return blocker, blocker / "out"


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", *SHORT, "--out", "{under}"],
        ["report", "--out", "{under}"],
        ["urdf", "--out", "{under}/robot.urdf"],
        ["evaluate", "--out", "{under}"],
        ["compare", "--out", "{under}"],
        ["train", "--run-dir", "{under}", "--episodes", "1"],
        ["train", "--run-dir", "{tmp}/r", "--policy-out", "{under}", "--episodes", "1"],
        ["view", "--export", "{under}/x.html"],
    ],
    ids=lambda a: " ".join(a[:3]),
)
def test_every_command_checks_its_outputs_before_working(tmp_path, capsys, argv):
    blocker, under = _blocked(tmp_path)
    argv = [a.format(under=under, tmp=tmp_path) for a in argv]
    t0 = time.perf_counter()
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2 and time.perf_counter() - t0 < 10.0, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"lies under {blocker}, which is a file" in err
    assert err.startswith(f"stewart-pin {argv[0]}: ")


@pytest.mark.slow
def test_compare_reads_its_training_log_before_working(tmp_path, capsys):
    log = tmp_path / "progress.csv"
    log.write_text("not,a,log\n1,2,3\n")
    assert cli.main(["compare", "--out", str(tmp_path / "o"), "--training-log", str(log)]) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin compare: training log {log} is not a progress.csv of `stewart-pin train` "
        "(it needs integer 'episode' and numeric 'return' columns)\n"
    )
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ simulate under faults
@pytest.fixture(scope="module")
def previous_run(tmp_path_factory):
    """A complete simulate run (with figures) and its files."""
    out = tmp_path_factory.mktemp("sim") / "run"
    assert cli.main(["simulate", *SHORT[:-1], "--out", str(out)]) == 0
    assert is_complete(out)
    return out, _files(out)


def _fresh_copy(previous_run, tmp_path) -> tuple[Path, dict[str, bytes]]:
    src, files = previous_run
    out = tmp_path / "run"
    for name, data in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    return out, files


@pytest.mark.parametrize("at", ["recording.npz", "metrics.json", "errors.png"])
def test_simulate_on_a_full_disk_keeps_the_previous_run(
    previous_run, tmp_path, monkeypatch, capsys, at
):
    out, before = _fresh_copy(previous_run, tmp_path)
    real = outputs._atomic_file

    def full_at(path):
        if Path(path).name == at:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path)

    monkeypatch.setattr(outputs, "_atomic_file", full_at)
    argv = ["simulate", *SHORT[:-1], "--out", str(out)]
    assert cli.main(argv) == 1
    assert capsys.readouterr().err == (
        f"stewart-pin simulate: cannot write {out}: [Errno 28] No space left on device; "
        "it is unchanged\n"
    )
    assert _files(out) == before
    assert _leftovers(tmp_path) == [".run.lock"]


_FAULT_INSIDE = textwrap.dedent(
    """
    import os, signal, sys, time
    from pathlib import Path
    from stewart_pin import cli, outputs
    at, action = sys.argv[1], sys.argv[2]
    real = outputs._atomic_file
    def faulty(path):
        if Path(path).name == at:
            if action.startswith("wait:"):  # hold still inside the write until told
                Path(action[5:] + ".inside").touch()
                while not Path(action[5:]).exists():
                    time.sleep(0.01)
            else:
                os.kill(os.getpid(), getattr(signal, action))
        return real(path)
    outputs._atomic_file = faulty
    sys.exit(cli.main(sys.argv[3:]))
    """
)
_ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _faulty(at: str, action: str, argv: list[str], **kwargs):
    cmd = [sys.executable, "-c", _FAULT_INSIDE, at, action, *argv]
    return subprocess.Popen(cmd, cwd=ROOT, env=_ENV, text=True, **kwargs)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("at", "sig"),
    [("metrics.json", "SIGKILL"), ("errors.png", "SIGKILL"), ("recording.npz", "SIGINT")],
)
def test_simulate_killed_inside_a_write_keeps_the_previous_run(previous_run, tmp_path, at, sig):
    out, before = _fresh_copy(previous_run, tmp_path)
    argv = ["simulate", *SHORT[:-1], "--out", str(out)]
    proc = _faulty(at, sig, argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stderr_text = proc.communicate(timeout=300)[1]
    assert _files(out) == before  # the previous complete run, untouched
    if sig == "SIGKILL":
        assert proc.returncode == -signal.SIGKILL
        # the dead run's files are in a directory marked incomplete, never in --out
        assert _leftovers(tmp_path) == [".run.incomplete", ".run.lock"]
        assert not is_complete(tmp_path / ".run.incomplete")
        # the next run clears it and completes
        assert cli.main(["simulate", *SHORT, "--out", str(out)]) == 0
        assert _leftovers(tmp_path) == [".run.lock"] and is_complete(out)
    else:
        assert proc.returncode == 130
        assert proc.stderr_text.splitlines()[-1] == (
            f"stewart-pin simulate: interrupted; {out} is unchanged"
        )
        assert "Traceback" not in proc.stderr_text
        assert _leftovers(tmp_path) == [".run.lock"]


@pytest.mark.slow
def test_two_concurrent_simulations_into_one_directory(tmp_path):
    out, go = tmp_path / "run", tmp_path / "go"
    argv = ["simulate", *SHORT, "--out", str(out)]
    first = _faulty("metrics.json", f"wait:{go}", argv, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not Path(f"{go}.inside").exists():  # the first run is inside its writes
        assert first.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    second = subprocess.run(
        [sys.executable, "-m", "stewart_pin", *argv],
        cwd=ROOT,
        env=_ENV,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert second.returncode == 2
    assert second.stderr == (
        f"stewart-pin simulate: --out {out} is in use by another run (pid {first.pid}); wait "
        "for it to finish or choose another directory\n"
    )
    go.touch()
    assert first.wait(timeout=300) == 0
    assert is_complete(out)
    assert json.loads((out / MANIFEST).read_text())["files"] == ["metrics.json", "recording.npz"]
