"""Worker processes that end with the process that started them.

A pool worker blocked on its task queue does not notice that the process that owns the pool is
gone (killed with SIGKILL, it closes nothing): the worker would wait forever, parented to init.
:func:`die_with_parent`, called first thing in the worker (a pool's ``initializer``, or the top of
a ``Process`` target), ends it instead:

* on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the worker when the thread that
  started it ends (under ``fork``, the owner's thread that started the pool);
* on every POSIX system, a daemon thread that checks every ``interval_s`` seconds whether the
  worker's parent changed (it was re-parented) or the owner is gone, and then ends the process at
  once (``os._exit(1)``, no cleanup: there is no one left to report to). This one also covers
  ``forkserver``, whose workers are children of the fork server: the server outlives the owner
  as long as a worker does (each holds its end of the server's liveness pipe). On Linux the owner
  is gone when ``/proc/<pid>`` is missing, a zombie (killed, not yet reaped) or another process
  (the pid reused: another start time); elsewhere when ``os.kill(pid, 0)`` finds no process.

Elsewhere (Windows) it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

__all__ = ["die_with_parent", "THREAD_NAME"]

_PR_SET_PDEATHSIG, _PR_SET_NAME = 1, 15  # linux/prctl.h
THREAD_NAME = "die-with-parent"  # the watchdog thread, as ps -L and /proc/<pid>/task/*/comm show it


def die_with_parent(owner_pid: int, interval_s: float = 0.5) -> None:
    """End this process when ``owner_pid`` (the pool's owner, ``os.getpid()`` there) ends; see the
    module docstring. Call it in the worker; it returns at once."""
    if os.name != "posix":
        return
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        _prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
    owner = _identity(owner_pid)
    if os.getppid() != parent or owner is None:  # gone before the signal was armed
        os._exit(1)
    args = (owner_pid, owner, parent, interval_s)
    threading.Thread(target=_watch, args=args, name=THREAD_NAME, daemon=True).start()


def _prctl(option: int, arg: int | bytes) -> None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        libc.prctl(option, arg, 0, 0, 0)
    except (OSError, AttributeError):  # no prctl in this libc: the watchdog alone
        pass


def _identity(pid: int) -> bytes | None:
    """What tells process ``pid`` from a later one of the same pid (its start time on Linux), or
    None if there is no such process (a zombie counts as none)."""
    if sys.platform.startswith("linux"):
        try:
            with open(f"/proc/{pid}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()  # after the command name, which may hold spaces
        except OSError:
            return None
        state, start_time = fields[0], fields[19]  # fields 3 and 22 of proc(5)
        return None if state in (b"Z", b"X") else start_time
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:  # it exists, under another user
        pass
    return b""


def _watch(owner_pid: int, owner: bytes, parent: int, interval_s: float) -> None:
    if sys.platform.startswith("linux"):
        _prctl(_PR_SET_NAME, THREAD_NAME.encode())  # this thread's name
    while True:
        time.sleep(interval_s)
        if os.getppid() != parent or _identity(owner_pid) != owner:
            os._exit(1)
