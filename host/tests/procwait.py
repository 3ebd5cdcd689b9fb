"""Waiting on a `dwt` process in the tests (host/tests and host/tests_hil): signal it once
something has happened, and never leave it running when a test fails."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from typing import Callable


def signal_when(proc: "subprocess.Popen", ready: Callable[[], bool], what: str,
                sig: int = signal.SIGINT, settle: float = 0.0, timeout: float = 20.0) -> str:
    """Waits until ready() (a failure if proc exits first or after `timeout` s), waits
    `settle` s more, sends `sig` and returns proc's stderr once it has exited."""
    try:
        end = time.monotonic() + timeout
        while not ready():
            assert proc.poll() is None and time.monotonic() < end, f"{what}: {proc.communicate()}"
            time.sleep(0.02)
        time.sleep(settle)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=timeout)
        return stderr if isinstance(stderr, str) else stderr.decode(errors="replace")
    finally:
        reap(proc)


def reap(proc: "subprocess.Popen") -> None:
    """Kills proc if it still runs (a test that failed half-way)."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def has_open(pid: int, path: str) -> bool:
    """Whether process `pid` holds `path` open (Linux: /proc/PID/fd). A logging command's
    CSV appears only with the first frame, so this is how a test knows it is listening."""
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return False
    for fd in fds:
        try:
            if os.readlink(f"/proc/{pid}/fd/{fd}") == path:
                return True
        except OSError:
            continue
    return False
