"""Shared helpers. The native binding is built on first use if needed (dwt._native)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
import time
from typing import Iterator, List

import pytest

HOST = Path(__file__).resolve().parent.parent


def run_dwt(args: List[str], timeout: float = 60, **kw: object) -> subprocess.CompletedProcess:
    """Runs the console script as `python -m dwt` (same code as the `dwt` entry point)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(HOST) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "dwt", *args], capture_output=True,
                          text=True, timeout=timeout, env=env, **kw)


@pytest.fixture(scope="session")
def native() -> object:
    from dwt import _native
    return _native.lib()


class StandIn:
    """fake_robot_sim.py on a pty linked at `link`; `commands()` is what it received."""

    def __init__(self, tmp: Path, speed: float, *extra: str) -> None:
        self.link = tmp / "robot-pty"
        self.record = tmp / "received.txt"
        env = dict(os.environ, PYTHONPATH=str(HOST))
        self.proc = subprocess.Popen(
            [sys.executable, str(HOST / "tests" / "fake_robot_sim.py"), "--elf", "-",
             "--pty-link", str(self.link), "--duration", "120", "--speed", str(speed),
             "--record", str(self.record), *extra],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        end = time.monotonic() + 20
        while not self.link.exists():
            assert self.proc.poll() is None and time.monotonic() < end, self.proc.communicate()
            time.sleep(0.02)

    def commands(self) -> List[str]:
        return self.record.read_text().split() if self.record.exists() else []

    def last_command(self, wait: float = 3.0) -> str:
        """The last command received, once it is a Stop or `wait` s have passed (the stand-in
        reads its pty every period, possibly after `dwt run` has exited)."""
        end = time.monotonic() + wait
        while (not self.commands() or self.commands()[-1] != "stop") and time.monotonic() < end:
            time.sleep(0.02)
        return self.commands()[-1] if self.commands() else ""

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture
def robot(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[StandIn]:
    r = StandIn(tmp_path, getattr(request, "param", 10.0))
    yield r
    r.close()
