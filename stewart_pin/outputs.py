"""Files and directories that a person or a later command trusts, written so nothing is lost.

* :func:`atomic_write_bytes` (and ``_text``, ``_json``, :func:`atomic_savefig`): a temporary
  file in the target's directory, flushed and fsynced, then ``os.replace``-d over the
  target and the directory fsynced. A crash, a full disk or an exception leaves the old
  file whole (or no file), never half of one, and no temporary behind.
* :func:`check_output_path`: what a command line checks about ``--out`` *before* it
  works (a file where a directory is wanted, a file among its parents, no write
  permission), as one :class:`OutputError` line.
* :class:`DirLock`: an advisory ``flock`` that makes a second run into the same directory
  fail at once with the first run's pid (released by the kernel when a process dies, so a
  killed run leaves no stale lock).
* :func:`run_output`: a run directory written as one unit. The new run is written into a
  staging directory ``.NAME.incomplete`` beside ``NAME`` (clearly marked incomplete while
  it is being written, or if the run dies) and, complete with its manifest
  :data:`MANIFEST` (``"complete": true``, the command, the file list), swapped in place of
  the previous run in one ``renameat2(RENAME_EXCHANGE)``. The previous complete run stays
  whole until that swap; after it the new one is whole.

Ownership: a command writes only into what it may own. An output file is a regular file
(or a new one): a device, FIFO, socket or other special file is refused, a symlink is
followed (the file it names is written, the link stays), and an existing file keeps its
permission bits. A run directory says which command made it (the manifest's ``kind``,
:func:`run_kind`); a command refuses another kind's directory, and the files in the
previous run that it did not write (a user's notes) are carried into the new run.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import fnmatch
import json
import os
import shutil
import stat
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "MANIFEST",
    "OutputError",
    "DirLock",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_savefig",
    "check_output_path",
    "check_run_dir",
    "run_output",
    "run_kind",
    "claim_run_dir",
    "dir_lock",
    "describe_path",
    "is_complete",
    "fail",
    "run_command",
]

MANIFEST = "run.json"
"""Written last into a run directory: ``{"complete": true, "kind": ..., "command": ...,
"files": [...]}``; into a directory that a command keeps adding to (a training's
``--run-dir``, a sweep's ``--out``) when it is created: ``{"kind": ..., "command": ...}``."""

KINDS = (
    "simulate",
    "evaluate",
    "compare",
    "report",
    "policy",
    "train",
    "sweep",
    "sweep-report",
)
"""The kinds of run directory: the command that made it (``policy``: ``train
--policy-out``; ``train``: a training's ``--run-dir``; ``sweep-report``: its ``--out``)."""


class OutputError(RuntimeError):
    """An output cannot be written (bad path, no permission, in use by another run)."""


# ------------------------------------------------------------------------ atomic files
def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot fsync a directory; the rename is still atomic
    finally:
        os.close(fd)


def describe_path(path: str | Path) -> str:
    """What stands at ``path`` in words ("a regular file", "a FIFO", "a symlink to X", ...)."""
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return "nothing"
    if stat.S_ISLNK(mode):
        target = os.readlink(path)
        return f"a symlink to {target}" + ("" if path.exists() else " (which does not exist)")
    return _KIND_OF_MODE.get(stat.S_IFMT(mode), "a special file")


_KIND_OF_MODE = {
    stat.S_IFREG: "a regular file",
    stat.S_IFDIR: "a directory",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFIFO: "a FIFO",
    stat.S_IFSOCK: "a socket",
}


def _special(path: Path) -> str | None:
    """What ``path`` is (following symlinks) if it exists and is neither a regular file nor
    a directory (a device, FIFO, socket), else None."""
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    return _KIND_OF_MODE.get(stat.S_IFMT(mode), "a special file")


def _umask() -> int:
    """The process's umask (read without changing it where /proc tells it)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


@contextlib.contextmanager
def _atomic_file(path: Path) -> Iterator[Any]:
    """A binary file object whose contents replace ``path`` only if the block succeeds.

    ``path`` may be a regular file or nothing (OutputError before anything is made for a
    device, FIFO, socket or directory); a symlink is followed, so the file it names is
    replaced and the link stays. The new file keeps the old one's permission bits (and
    owner, where this process may set it); a new file gets those of a plain ``open``.
    """
    path = Path(path)
    real = Path(os.path.realpath(path))  # a symlink is followed, never replaced
    special = _special(real)
    if special is not None or real.is_dir():
        what = special or "a directory"
        raise OutputError(f"{path} is {what}, not a regular file; refusing to replace it")
    try:
        old = os.stat(real)
    except FileNotFoundError:
        old = None
    real.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=real.parent, prefix=f".{real.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, stat.S_IMODE(old.st_mode) if old else 0o666 & ~_umask())
        if old is not None and (old.st_uid, old.st_gid) != (os.geteuid(), os.getegid()):
            with contextlib.suppress(OSError):  # only root (or the owner's group) may
                os.fchown(fd, old.st_uid, old.st_gid)
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, real)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(real.parent)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (see the module docstring)."""
    with _atomic_file(Path(path)) as f:
        f.write(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


def atomic_savefig(fig: Figure, path: str | Path, **kwargs: Any) -> Path:
    """``fig.savefig`` into ``path`` atomically (the format from the suffix)."""
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".") or "png")
    with _atomic_file(path) as f:
        fig.savefig(f, **kwargs)
    return path


# ------------------------------------------------------------------------ path checks
def check_output_path(path: str | Path, what: str = "--out", kind: str = "dir") -> Path:
    """``path`` if a run can write it (``kind`` "dir" or "file"), else OutputError (one line).

    Creates nothing: checks that no parent is a file, that ``path`` is of the right kind if
    it exists (a directory, or a regular file: never a device, FIFO or socket; a symlink is
    judged by what it names, a dangling one is refused for a directory), and that the
    nearest existing directory is writable.
    """
    path = Path(path)
    special = _special(path)
    if special is not None:
        want = "directory" if kind == "dir" else "regular file"
        raise OutputError(f"{what} {path} is {special}, not a {want}; refusing to write to it")
    if kind == "dir" and path.is_symlink() and not path.exists():
        raise OutputError(f"{what} {path} is {describe_path(path)}; give a directory")
    if kind == "dir" and path.exists() and not path.is_dir():
        raise OutputError(f"{what} {path} is a file, not a directory")
    if kind == "file" and path.is_dir():
        raise OutputError(f"{what} {path} is a directory; give a file name")
    # a symlink is judged by what it names (which is what will be written)
    real = Path(os.path.realpath(path)) if path.is_symlink() else path
    parent = real if kind == "dir" else real.parent
    probe = parent.absolute()
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"{what} {path} lies under {probe}, which is a file")
    target = real if real.exists() else probe
    if not os.access(target, os.W_OK | os.X_OK if target.is_dir() else os.W_OK):
        raise OutputError(f"{what} {path}: no permission to write in {target}")
    return path


# ------------------------------------------------------------------------ locks
class DirLock:
    """An exclusive advisory lock on ``lock_path`` (created); OutputError if another holds it."""

    def __init__(self, lock_path: str | Path, what: str):
        self.lock_path, self.what = Path(lock_path), what
        self._fd: int | None = None

    def acquire(self) -> DirLock:
        self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EACCES):
                raise OutputError(
                    f"{self.what} is in use by another run (pid {holder}); wait for it to "
                    "finish or choose another directory"
                ) from None
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    def __enter__(self) -> DirLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


# ------------------------------------------------------------------------ run directories
_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically (Linux renameat2); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    rc = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _siblings(out: Path) -> tuple[Path, Path, Path]:
    """(lock, staging, aside) paths beside ``out``."""
    base = out.parent / f".{out.name}"
    return Path(f"{base}.lock"), Path(f"{base}.incomplete"), Path(f"{base}.old")


def is_complete(out: str | Path) -> bool:
    """Whether ``out`` is a run directory whose manifest says it is complete."""
    try:
        return bool(json.loads((Path(out) / MANIFEST).read_text()).get("complete"))
    except (OSError, ValueError, AttributeError):
        return False


def _manifest(out: Path, what: str = "--out") -> dict[str, Any] | None:
    """The manifest of directory ``out`` (None if it has none); OutputError if unreadable."""
    path = out / MANIFEST
    if not (path.exists() or path.is_symlink()):
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise OutputError(
            f"{what} {out}: its {MANIFEST} cannot be read ({exc}), so which command made it "
            "is unknown; move it away or choose another directory"
        ) from None
    if not isinstance(data, dict):
        raise OutputError(f"{what} {out}: its {MANIFEST} is no JSON object; move it away")
    return data


_LEGACY_FILES = (  # (a file a run directory of that kind holds, the kind), first match wins
    ("gains.csv", "evaluate"),
    ("search.json", "compare"),
    ("report.json", "report"),
    ("recording.npz", "simulate"),
    ("policy.pt", "policy"),
)


def run_kind(out: str | Path, what: str = "--out") -> str | None:
    """The kind of run directory ``out`` is (one of :data:`KINDS`), or None for none.

    The manifest's ``kind``. A manifest written before manifests carried one names its
    command (``stewart-pin NAME ...``: ``train`` wrote only ``--policy-out`` directories,
    kind ``policy``) and its files (``gains.csv``: evaluate, ``search.json``: compare,
    ``report.json``: report, ``recording.npz``: simulate). A directory without a manifest
    is a training's ``--run-dir`` if it holds ``checkpoint.pt`` or ``tb/``, a sweep's
    ``--out`` if it holds ``sweep.jsonl``; anything else (absent, empty, someone's files)
    is None. OutputError (one line) if the manifest cannot be read.
    """
    out = Path(out)
    if not out.is_dir():
        return None
    manifest = _manifest(out, what)
    if manifest is None:
        if (out / "checkpoint.pt").exists() or (out / "tb").is_dir():
            return "train"
        if (out / "sweep.jsonl").exists():
            return "sweep"
        return None
    kind = manifest.get("kind")
    if isinstance(kind, str) and kind:
        return kind
    words = str(manifest.get("command", "")).split()
    if len(words) > 1 and words[0] == "stewart-pin" and words[1] in KINDS:
        return "policy" if words[1] == "train" else words[1]
    files = set(manifest.get("files") or [])
    return next((k for name, k in _LEGACY_FILES if name in files), "unknown")


def _refuse_other_kind(out: Path, what: str, found: str | None, kind: str) -> None:
    if found is not None and found != kind:
        raise OutputError(
            f"{what} {out} is {_a(found)} run directory, not {_a(kind)} one: {_a(kind)} run "
            f"does not write into it; choose another {what}"
        )


def _a(word: str) -> str:
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


def _entries(out: Path) -> list[str]:
    """Every file and symlink under ``out`` (relative paths; symlinked folders not entered)."""
    found = []
    for root, dirs, files in os.walk(out):
        rel = Path(root).relative_to(out)
        links = [d for d in dirs if os.path.islink(os.path.join(root, d))]
        found += [str(rel / name) for name in files + links]
    return sorted(found)


def _not_ours(out: Path, manifest: dict[str, Any]) -> list[str]:
    """The entries of run directory ``out`` that its run did not write (a user's notes)."""
    ours = {*map(str, manifest.get("files") or []), MANIFEST}
    return [p for p in _entries(out) if p not in ours]


def _matching(names: list[str], patterns: tuple[str, ...]) -> list[str]:
    return [n for n in names if any(fnmatch.fnmatch(n, k) for k in patterns)]


def _follow(out: Path) -> Path:
    """``out``, or the directory it names if it is a symlink (followed, never replaced)."""
    return Path(os.path.realpath(out)) if out.is_symlink() else out


def check_run_dir(
    out: str | Path, what: str = "--out", known: tuple[str, ...] = (), kind: str | None = None
) -> Path:
    """The directory a ``kind`` run may replace at ``out``, else OutputError (one line).

    ``out`` is checked as :func:`check_output_path` does; a symlink is followed (the
    directory it names is returned), a dangling one refused. A run directory of another
    kind (:func:`run_kind`) is refused. A directory that exists and holds files but no
    :data:`MANIFEST` is replaced only if all its files match the ``known`` patterns (what
    this command writes: a run made before run directories had manifests); anything else
    is someone's data and is refused. A run directory's files that its run did not write
    stay (:func:`run_output` carries them over), so one whose name this command would
    write (it matches ``known``) is refused rather than overwritten.
    """
    given = Path(out)
    check_output_path(given, what, "dir")
    out = _follow(given)
    here = Path.cwd().resolve()
    if out.resolve() == here or out.resolve() in here.parents:
        raise OutputError(
            f"{what} {given} is the current directory or holds it; give a subdirectory"
        )
    if not out.is_dir():
        return out
    found = run_kind(out, what)
    _refuse_other_kind(given, what, found, kind or found or "")
    manifest = _manifest(out, what)
    if manifest is None:
        foreign = [
            p.name for p in out.iterdir() if not (p.is_file() and _matching([p.name], known))
        ]
        if foreign:
            raise OutputError(
                f"{what} {given} holds {', '.join(sorted(foreign)[:3])}"
                f"{', ...' if len(foreign) > 3 else ''}, which this command does not write "
                f"(it is no run directory: no {MANIFEST}); choose a new or empty directory"
            )
    else:
        clash = _matching(_not_ours(out, manifest), known)
        if clash:
            raise OutputError(
                f"{what} {given} holds {clash[0]}, which its run did not write (it is not in "
                f"its {MANIFEST}) and this run would overwrite; move it away first"
            )
    return out


def dir_lock(out: str | Path, what: str = "--out") -> DirLock:
    """The lock of run directory ``out`` (not yet taken): ``.NAME.lock`` beside it, the one
    every command that writes ``out`` takes (a symlinked ``out``: beside what it names)."""
    out = _follow(Path(out))
    return DirLock(_siblings(out)[0], f"{what} {out}")


@contextlib.contextmanager
def claim_run_dir(
    out: str | Path,
    kind: str,
    command: str,
    what: str = "--out",
    known: tuple[str, ...] = (),
) -> Iterator[Path]:
    """Hold ``out`` as a ``kind`` run directory that a command keeps adding to (a
    training's ``--run-dir``, a sweep's ``--out``): yields the directory (a symlink
    followed).

    Checked before any work (OutputError, one line): a run directory of another kind is
    refused, and so is a directory of files without a :data:`MANIFEST` unless they all
    match ``known`` (one made before manifests). Then its lock (:func:`dir_lock`) is taken
    and held until the block ends, the directory is made, and a new one gets the manifest
    ``{"kind": kind, "command": command}``. Nothing in it is removed.
    """
    given = Path(out)
    check_output_path(given, what, "dir")
    out = _follow(given)

    def check() -> None:
        if not out.is_dir():
            return
        _refuse_other_kind(given, what, run_kind(out, what), kind)
        if _manifest(out, what) is None and run_kind(out, what) is None:
            foreign = [p.name for p in out.iterdir() if not _matching([p.name], known)]
            if foreign:
                raise OutputError(
                    f"{what} {given} holds {', '.join(sorted(foreign)[:3])}"
                    f"{', ...' if len(foreign) > 3 else ''}, which {kind} does not write (it "
                    f"is no {kind} run directory: no {MANIFEST}); choose a new or empty directory"
                )

    check()
    with dir_lock(out, what):
        check()  # again under the lock: another command may have made it meanwhile
        out.mkdir(parents=True, exist_ok=True)
        if _manifest(out, what) is None:
            atomic_write_json(
                out / MANIFEST, {"kind": kind, "command": command, "created_unix_s": time.time()}
            )
        yield out


def _remove(path: Path) -> None:
    """Remove what stands at ``path`` (a directory tree, a file, a symlink: not its target)."""
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        path.unlink()
    elif path.is_dir():
        shutil.rmtree(path)


def _carry(old: Path, new: Path, names: list[str]) -> None:
    """Hard links (copies where the file system has none) in ``new`` of ``old``'s ``names``:
    the files a run did not write, kept when it is replaced (``old`` is removed after)."""
    for name in names:
        src, dst = old / name, new / name
        if os.path.lexists(dst):  # the new run wrote that name: the user's keeps a suffix
            dst = dst.with_name(dst.name + ".kept")
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
            continue
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)


def _kind_of_command(command: str) -> str:
    words = command.split()
    return words[1] if len(words) > 1 and words[0] == "stewart-pin" else "run"


@contextlib.contextmanager
def run_output(
    out: str | Path,
    command: str,
    what: str = "--out",
    known: tuple[str, ...] = (),
    kind: str | None = None,
) -> Iterator[Path]:
    """Write a run directory as one unit: yields the staging directory to write into.

    Checks ``out`` (:func:`check_run_dir`; a symlink is followed) and takes its lock
    before the caller's work starts (OutputError, one line). On success the staging
    directory gets the manifest (``kind``, by default the command's name: ``stewart-pin
    NAME ...``), the previous run's files that it did not write are carried over, and it
    is swapped in place of ``out``; on an exception it is removed and ``out`` is left as
    it was.
    """
    kind = kind or _kind_of_command(command)
    out = check_run_dir(out, what, known, kind)
    lock_path, stage, aside = _siblings(out)
    with DirLock(lock_path, f"{what} {out}"):
        check_run_dir(out, what, known, kind)  # again under the lock
        if aside.exists() and not out.exists():  # a swap interrupted between its renames
            os.rename(aside, out)
        for stale in (stage, aside):  # left by a killed run; we hold the lock
            _remove(stale)
        stage.mkdir(parents=True)
        started = time.time()
        try:
            yield stage
            files = _entries(stage)
            manifest = {
                "complete": True,
                "kind": kind,
                "command": command,
                "files": files,
                "started_unix_s": started,
                "finished_unix_s": time.time(),
            }
            atomic_write_json(stage / MANIFEST, manifest)
            previous = _manifest(out, what) if out.is_dir() else None
            if previous is not None:
                _carry(out, stage, _not_ours(out, previous))
            _fsync_dir(stage)
            if not out.exists():
                os.rename(stage, out)
            elif _exchange(stage, out):
                shutil.rmtree(stage)  # now the previous run
            else:
                os.rename(out, aside)
                os.rename(stage, out)
                shutil.rmtree(aside)
            _fsync_dir(out.parent)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise


def fail(command: str, exc: BaseException | str, code: int = 2) -> int:
    """Print one line ``stewart-pin COMMAND: message`` to stderr and return ``code``."""
    print(f"stewart-pin {command}: {exc}", file=sys.stderr)
    return code


class _Refused(Exception):
    def __init__(self, code: int):
        self.code = code


def run_command(
    name: str,
    argv: list[str],
    out: Path,
    work: Callable[[Path], int],
    known: tuple[str, ...] = (),
    kind: str | None = None,
) -> int:
    """Exit code of ``stewart-pin NAME`` whose ``work(staging_dir)`` writes run dir ``out``.

    ``out`` is checked and locked before ``work`` starts (a run directory of kind
    ``kind``, by default ``name``: :func:`run_output`); a non-zero code from ``work`` (it
    printed why), Ctrl-C (exit 130), a write error such as a full disk (exit 1) or a bad
    ``out`` (exit 2) leave ``out`` as it was, each with one line on stderr.
    """
    import shlex

    try:
        command = f"stewart-pin {name} " + shlex.join(argv)
        with run_output(out, command, known=known, kind=kind or name) as stage:
            code = work(stage)
            if code:
                raise _Refused(code)
    except _Refused as refused:
        return refused.code
    except OutputError as exc:
        return fail(name, exc)
    except KeyboardInterrupt:
        return fail(name, f"interrupted; {out} is unchanged", 130)
    except OSError as exc:
        return fail(name, f"cannot write {out}: {exc}; it is unchanged", 1)
    return 0
