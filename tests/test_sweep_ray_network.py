"""The network side of ``stewart-pin sweep`` on Ray: every server of the local Ray it starts
listens on the loopback interface, and ``--address`` joins a cluster that is already up.

The listeners are read from the kernel's socket tables (/proc/net/tcp, /proc/net/tcp6) for
every process of the sweep's tree (the driver, GCS, raylet, runtime-env agent, workers),
not from what Ray reports: Ray 2.60 asked for ``_node_ip_address="127.0.0.1"`` resolves it
to the machine's network address and listened on ``[::]`` (all interfaces) with its GCS,
raylet, object manager and every worker, and on that address with its runtime-env agent.
"""

from __future__ import annotations

import ipaddress
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_viz_server_bind import _LISTEN, _address

pytestmark = [
    pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc"),
    pytest.mark.slow,
]

ROOT = Path(__file__).resolve().parents[1]

ONE_EVALUATION = """
name = "net"
cases = [2]
seeds = [0]
controllers = ["pid"]
[train]
duration_s = 6.0
[trajectory_sets.validation]
kind = "sines"
seeds = [1000]
[trajectory_sets.test]
kind = "paper"
[evaluate]
trajectory_sets = ["test"]
"""


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return {**env, **extra}


def _descendants(pid: int) -> set[int]:
    """``pid`` and every process below it (from /proc/*/stat's parent ids)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        ppid = int(text[text.rindex(")") + 2 :].split()[1])
        children.setdefault(ppid, []).append(int(stat.parent.name))
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        if p not in found:
            found.add(p)
            todo.extend(children.get(p, []))
    return found


def _comm(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return "?"


def _is_loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address.rsplit(":", 1)[0])
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip.is_loopback


def _listening() -> dict[str, str]:
    """Socket inode -> local address of every TCP socket in LISTEN state (v4 and v6)."""
    found = {}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if Path(table).exists():
            for line in Path(table).read_text().splitlines()[1:]:
                cols = line.split()
                if cols[3] == _LISTEN:
                    found[cols[9]] = _address(cols[1])
    return found


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def _watch(proc: subprocess.Popen, timeout_s: float) -> dict[str, set[str]]:
    """Poll the listening sockets of ``proc``'s process tree until it exits:
    process name -> addresses seen."""
    seen: dict[str, set[str]] = {}
    deadline = time.monotonic() + timeout_s
    while proc.poll() is None:
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"the sweep did not finish in {timeout_s} s")
        listening = _listening()
        for pid in _descendants(proc.pid):
            try:
                addresses = {listening[i] for i in _socket_inodes(pid) if i in listening}
            except OSError:  # the process ended meanwhile
                continue
            if addresses:
                seen.setdefault(_comm(pid), set()).update(addresses)
        time.sleep(0.25)
    return seen


def test_every_server_of_the_sweeps_local_ray_listens_on_loopback(tmp_path):
    spec = tmp_path / "net.toml"
    spec.write_text(ONE_EVALUATION)
    proc = subprocess.Popen(
        [sys.executable, "-m", "stewart_pin.cli", "sweep", str(spec), "--out", str(tmp_path / "o")],
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    seen = _watch(proc, timeout_s=300)
    output = proc.stdout.read() if proc.stdout else ""
    assert proc.returncode == 0, output
    # the test saw Ray's servers (it cannot pass by seeing nothing) ...
    assert {"gcs_server", "raylet"} <= set(seen), seen
    assert sum(len(a) for a in seen.values()) >= 5, seen  # + driver, worker, agent
    # ... and every one of them on the loopback interface
    exposed = {name: sorted(a for a in addrs if not _is_loopback(a)) for name, addrs in seen.items()}
    assert not any(exposed.values()), f"listening beyond loopback: {exposed}"


def test_address_joins_an_existing_local_cluster(tmp_path):
    """``--address host:port`` runs the sweep on a cluster started beforehand (here: a
    ray.init in another process with one CPU more than the machine has, so its size tells
    it from a Ray the sweep would start itself); the cluster outlives the sweep."""
    cpus = (os.cpu_count() or 1) + 1
    head = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from rl.sweep import init_local_ray; "
            f"ctx = init_local_ray({cpus}); print(ctx.address_info['gcs_address'], flush=True); "
            "sys.stdin.read()",
        ],
        env=_env(),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert head.stdout is not None and head.stdin is not None
        address = head.stdout.readline().strip()
        assert address.startswith("127.0.0.1:"), address
        spec = tmp_path / "net.toml"
        spec.write_text(ONE_EVALUATION)
        out = tmp_path / "o"
        cmd = [sys.executable, "-m", "stewart_pin.cli", "sweep", str(spec), "--out", str(out)]
        done = subprocess.run(
            [*cmd, "--address", address],
            env=_env(RAY_AUTH_MODE="token"),  # a ray.init cluster requires Ray's token
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stdout + done.stderr
        events = [json.loads(line) for line in (out / "sweep.jsonl").read_text().splitlines()]
        pool = next(e for e in events if e["event"] == "pool")
        assert (pool["pool"], pool["address"], pool["slots"]) == ("ray", address, cpus)
        assert f"on Ray at {address}, {cpus} run(s) at a time" in done.stdout
        assert (out / "runs" / "eval" / "case2" / "pid" / "test@nominal" / "DONE.json").exists()
        assert head.poll() is None  # the sweep left the cluster running
    finally:
        if head.stdin is not None:
            head.stdin.close()  # the head shuts its Ray down and exits
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
