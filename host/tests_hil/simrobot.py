"""The simulated robot (build/dwt-robot-sim running the firmware ELF) driven over its pty,
for the HIL tests and bench_sim.py. Frames are decoded with the host package (dwt.link),
exactly as `dwt log` reads the real robot."""
from __future__ import annotations

import itertools
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

from dwt import hil, link

REPO = Path(__file__).resolve().parents[2]
# DWT_HIL_SIM: another build of the simulator (make test-sim-sanitized gives its
# sanitized one); the tests' `dwt hil` runs take it through --simulator as well.
SIM = Path(os.environ.get("DWT_HIL_SIM") or REPO / hil.SIM_BINARY).resolve()
# What `pio run -e uno` builds, with the official platform and the offline stand-in alike.
ELF = REPO / hil.FIRMWARE_ELF


def find_elf() -> Optional[Path]:
    return ELF if ELF.is_file() else None


def build() -> Tuple[bool, str]:
    """`make firmware sim`; returns (ok, last lines of its output)."""
    r = subprocess.run(["make", "--no-print-directory", "firmware", "sim"], cwd=REPO,
                       capture_output=True, text=True)
    tail = "\n".join((r.stdout + r.stderr).strip().splitlines()[-8:])
    return r.returncode == 0 and find_elf() is not None and SIM.is_file(), tail


def make_elf(target: str, elf: Path) -> Path:
    """Builds one of the small AVR programs that are not firmware (`make TARGET`, e.g.
    sim-checks-elf) and returns its ELF; fails the calling test with make's output."""
    import pytest  # here: bench_sim.py imports this module outside pytest

    r = subprocess.run(["make", "--no-print-directory", target], cwd=REPO,
                       capture_output=True, text=True)
    if r.returncode != 0 or not elf.is_file():
        pytest.fail(f"make {target} failed:\n{(r.stdout + r.stderr)[-1500:]}")
    return elf


USB_FILES = ("usb_host.cpp", "max3421e.cpp", "joystick.cpp")


def build_without_usb(repo: Path, tmp: Path) -> Path:
    """Builds a copy of the project with the USB files left out; returns its ELF."""
    repo = repo.resolve()  # pio runs inside the copy: every path it gets must be absolute
    copy = tmp / "no-usb"
    shutil.copytree(repo, copy, ignore=shutil.ignore_patterns(
        ".git", ".venv", ".pio-core", ".pio", "build", "out", "host"))
    for name in USB_FILES:
        (copy / "firmware" / name).unlink()
    env = dict(os.environ, PLATFORMIO_CORE_DIR=str(repo / ".pio-core"))
    r = subprocess.run([str(repo / ".venv" / "bin" / "pio"), "run", "-e", "uno", "-s", "-d",
                        str(copy)], env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"the build without USB failed:\n{(r.stdout + r.stderr)[-1500:]}")
    return copy / ".pio" / "build" / "uno" / "firmware.elf"


class SimRobot:
    """One simulator process. Use as a context manager; frames() yields Telemetry."""

    def __init__(self, elf: Path, args: Sequence[str] = (), duration: float = 10.0,
                 trace: bool = False, arm: bool = True) -> None:
        # arm: send() puts a Stop before the first motion command (Start, Manual, Chassis),
        # as every host session begins: the firmware moves only after a Stop from its boot
        # on (docs/protocol.md). Once: a reboot later is the test's to see.
        self._unarmed = arm
        self.tmp = tempfile.TemporaryDirectory(prefix="dwt-sim-")
        d = Path(self.tmp.name)
        self.summary_path = d / "summary.json"
        self.trace_path = d / "trace.csv" if trace else None
        extra = ["--summary", str(self.summary_path), *args]
        if self.trace_path is not None:
            extra += ["--trace-csv", str(self.trace_path)]
        self.cmd = cmd = hil.simulator_command(SIM, elf, d / "pty", duration, extra)
        self.fd = -1
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     stdin=subprocess.DEVNULL, text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline().strip()
        pty = hil.pty_of(line)
        if pty is None:
            err = self.proc.stderr.read() if self.proc.stderr else ""
            self.close()
            raise RuntimeError(f"simulator did not start: {line!r} {err[-500:]}")
        self.pty = pty
        try:
            self.fd = os.open(self.pty, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            self.close()
            raise
        self.decoder = link.StreamDecoder()
        self.frames_seen: List[link.Telemetry] = []
        self._summary: Optional[Dict] = None

    def __enter__(self) -> "SimRobot":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def release(self) -> None:
        """Closes our end of the pty, so that another program (`dwt run`) can be its only
        reader; reopen() takes it back."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1

    def reopen(self) -> None:
        self.fd = os.open(self.pty, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        self.decoder = link.StreamDecoder()

    def send(self, payload: bytes) -> None:
        if self._unarmed and payload[0] in (link.TYPE_START, link.TYPE_MANUAL,
                                            link.TYPE_CHASSIS):
            # Applied before a command staged in the same step (firmware/commands.cpp)
            os.write(self.fd, link.encode_frame(link.stop_command()))
            self._unarmed = False
        os.write(self.fd, link.encode_frame(payload))

    def frames(self, wall_timeout: float = 120.0) -> Iterator[link.Telemetry]:
        """Telemetry frames as they arrive, until the simulator ends or the timeout."""
        end = time.monotonic() + wall_timeout
        while time.monotonic() < end:
            r, _, _ = select.select([self.fd], [], [], 0.05)
            data = b""
            if r:
                try:
                    data = os.read(self.fd, 65536)
                except BlockingIOError:
                    pass
                except OSError:  # EIO: the simulator closed the pty's master (it ended)
                    pass
                for t in self.decoder.feed(data):
                    self.frames_seen.append(t)
                    yield t
            if not data and self.proc.poll() is not None:
                return

    def next_frames(self, n: int, wall_timeout: float = 30.0) -> List[link.Telemetry]:
        """The next n frames (fewer if the simulator ends or the timeout passes first)."""
        return list(itertools.islice(self.frames(wall_timeout), n))

    def text_lines(self, wall_timeout: float = 300.0) -> List[str]:
        """For the small programs that print text (bench/stages, sim/checks): sends a
        byte (they wait for one, so that nothing is printed before we listen), then returns
        the lines they print up to `end`. The byte is sent again until they answer: one
        that arrives before the program has enabled its receiver is dropped (simavr)."""
        buf, lines = b"", []
        end = time.monotonic() + wall_timeout
        answered = False
        while time.monotonic() < end:
            if not answered:
                os.write(self.fd, b"g")
            r, _, _ = select.select([self.fd], [], [], 0.1)
            if r:
                answered = True
                try:
                    buf += os.read(self.fd, 65536)
                except (BlockingIOError, OSError):
                    pass
                *done, buf = buf.split(b"\n")
                lines += [x.decode("ascii").strip() for x in done]
                if lines and lines[-1] == "end":
                    return lines[:-1]
            elif self.proc.poll() is not None:
                break
        raise RuntimeError(f"no `end` from the program ({len(lines)} lines)")

    def run_out(self, wall_timeout: float = 300.0) -> Dict:
        """Reads frames until the simulator reaches --duration; returns its summary."""
        for _ in self.frames(wall_timeout):
            pass
        return self.summary()

    def summary(self, wall_timeout: float = 60.0) -> Dict:
        if self._summary is None:
            try:
                out, err = self.proc.communicate(timeout=wall_timeout)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                out, err = self.proc.communicate(timeout=10)
            lines = [ln for ln in out.strip().splitlines() if ln.startswith("{")]
            if not lines:
                raise RuntimeError(f"no summary from the simulator: {err[-500:]}")
            self._summary = json.loads(lines[-1])
        return self._summary

    def stop(self) -> Dict:
        """SIGTERM: the simulator stops at once and still prints its summary."""
        if self.proc.poll() is None:
            self.proc.terminate()
        return self.summary()

    def trace(self) -> List[Dict[str, float]]:
        assert self.trace_path is not None
        rows = self.trace_path.read_text().strip().splitlines()
        head = rows[0].split(",")
        return [dict(zip(head, map(float, r.split(",")))) for r in rows[1:]]

    def close(self) -> None:
        hil.stop_process(self.proc, timeout=10)
        for s in (self.proc.stdout, self.proc.stderr):
            if s is not None:
                s.close()
        if self.fd >= 0:
            try:
                os.close(self.fd)
            except OSError:
                pass
            self.fd = -1
        self.tmp.cleanup()


def tick_test(elf: Path, hz: float, duration: float = 1.6, phase_us: float = 0.0,
              traffic: bool = False) -> Dict:
    """Runs --tick-test HZ (the tick train delayed by phase_us); returns counts sent, the
    firmware's counts (final and peak) and whether they match exactly. traffic: the
    simulator sends a Manual command 20 times a second (at fixed simulated times, so the
    run is reproducible): the serial RX path and command handling run, and the loop in
    Manual while the counts are plausible."""
    args = ["--tick-test", f"{hz:g}", "--tick-test-phase-us", f"{phase_us:g}"]
    if traffic:
        args += ["--tick-test-commands-hz", "20"]
    with SimRobot(elf, args, duration=duration) as s:
        frames = list(s.frames())
        summ = s.summary()
    sent = summ["counts_sent"]
    last = frames[-1] if frames else None
    res = {
        "hz": hz,
        "frames": len(frames),
        "sent_up": [sent["enc1"]["up"], sent["enc2"]["up"]],
        "sent_net": [sent["enc1"]["net"], sent["enc2"]["net"]],
        "seen_final": [last.count1, last.count2] if last else None,
        "seen_peak": [max(f.count1 for f in frames), max(f.count2 for f in frames)]
        if frames else None,
        "summary": summ,
    }
    res["lossless"] = bool(last) and res["seen_final"] == res["sent_net"] and \
        res["seen_peak"] == res["sent_up"]
    return res
