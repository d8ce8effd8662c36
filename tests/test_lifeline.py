"""Pool workers end with their owner: ``kill -9`` of a command that runs workers leaves none behind.

Each command runs in a subprocess with the caller's environment; once two of its workers are
running (each has its ``die-with-parent`` watchdog thread, :mod:`coopfdi_env._lifeline`), the
command gets SIGKILL and is left unreaped for the check (a zombie owner, the harder case): every
process below it (workers, fork server, resource tracker) must be gone within ``BOUND_S``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import coopfdi_env
from coopfdi_env._lifeline import THREAD_NAME

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

START_S = 300.0  # for the workers to start, on a loaded machine
BOUND_S = 10.0  # for every process below the killed command to end
ROOT = str(Path(coopfdi_env.__file__).resolve().parents[1])

COMMANDS = {  # each runs far longer than the test waits
    "reproduce": ["reproduce", "--workers", "2", "--runs", "200", "--out", "{tmp}/out", "--quiet", "--no-figures"],
    "evaluate": ["evaluate", "--policy", "scripted", "--episodes", "4000", "--workers", "2", "--json", "{tmp}/ev.json"],
    "train": [
        *("train", "--timesteps", "10000000", "--workers", "2", "--n-envs", "4"),
        *("--out", "{tmp}/train", "--no-progress-bar", "--checkpoint-every", "0"),
    ],
}


def _stat(pid: int) -> tuple[int, bytes, bytes] | None:
    """(parent pid, state, start time) of a process, None if there is none."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
    except OSError:
        return None
    return int(fields[1]), fields[0], fields[19]


def _descendants(root: int) -> dict[int, bytes]:
    """Every process below ``root``: pid -> start time."""
    parents = {}
    for name in os.listdir("/proc"):
        if name.isdigit() and (st := _stat(int(name))) is not None:
            parents[int(name)] = st
    out, front = {}, [root]
    while front:
        p = front.pop()
        for q, (pp, _, start) in parents.items():
            if pp == p and q not in out:
                out[q] = start
                front.append(q)
    return out


def _armed(pid: int) -> bool:
    """The process runs the lifeline's watchdog thread."""
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return False
    for t in tasks:
        try:
            with open(f"/proc/{pid}/task/{t}/comm") as f:
                if f.read().strip() == THREAD_NAME:
                    return True
        except OSError:
            pass
    return False


def _alive(pid: int, start: bytes) -> bool:
    st = _stat(pid)
    return st is not None and st[1] not in (b"Z", b"X") and st[2] == start


@pytest.mark.parametrize("command", list(COMMANDS))
def test_workers_end_with_a_killed_command(command, tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([ROOT] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    args = [a.format(tmp=tmp_path) for a in COMMANDS[command]]
    log = open(tmp_path / "stderr.txt", "wb")
    proc = subprocess.Popen(
        [sys.executable, "-c", "from coopfdi_env.cli import main; raise SystemExit(main())", *args],
        env=env,
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=log,
    )
    below: dict[int, bytes] = {}
    try:
        deadline = time.monotonic() + START_S
        while True:
            below = _descendants(proc.pid)
            if sum(_armed(p) for p in below) >= 2:
                break
            assert proc.poll() is None, f"{command} ended first: {(tmp_path / 'stderr.txt').read_text()[-2000:]}"
            assert time.monotonic() < deadline, f"{command}: no two workers in {START_S} s ({len(below)} below it)"
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)
        killed = time.monotonic()
        below.update(_descendants(proc.pid))  # any started meanwhile
        while (left := [p for p, start in below.items() if _alive(p, start)]) and time.monotonic() - killed < BOUND_S:
            time.sleep(0.1)
        assert not left, f"{command}: {len(left)} of {len(below)} processes left {BOUND_S} s after kill -9"
    finally:
        proc.kill()
        proc.wait(timeout=60)
        for p, start in below.items():  # what this test started, if the assertion failed
            if _alive(p, start):
                os.kill(p, signal.SIGKILL)
        log.close()
