"""`dwt hil`: a reference input run on the simulated robot (build/dwt-robot-sim running the
firmware ELF in simavr), logged over the simulator's serial pty with the same Reader/Logger
as `dwt log`, and summarized like `dwt sim`.

The commands and the log are runner.py's, as for `dwt run` on the real robot; this module
starts and stops the simulator around them."""
from __future__ import annotations

import argparse
import json
import math
import queue
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import IO, List, Optional, Sequence

from . import _native, logger, runner
from .logger import PortError

SIM_BINARY = Path("build/dwt-robot-sim")
SIM_MAX_S = 1e9  # the longest --duration the simulator takes (sim/main.cpp, kMaxSeconds;
                 # cli.py's _sim_time)
FIRMWARE_ELF = Path(".pio/build/uno/firmware.elf")


class HilError(RuntimeError):
    """The simulator or the firmware did not do what the run needs."""


def find_repo(start: Optional[Path] = None) -> Path:
    here = (start or Path.cwd()).resolve()
    for d in [here, *here.parents]:
        if (d / "Makefile").is_file() and (d / "lib" / "dwt").is_dir():
            return d
    pkg = Path(__file__).resolve().parent
    for d in pkg.parents:
        if (d / "Makefile").is_file() and (d / "lib" / "dwt").is_dir():
            return d
    raise HilError("repository root not found (run from the repo or pass --repo)")


def ensure_built(repo: Path, simulator: Path, elf: Path, out: IO[str] = sys.stderr) -> None:
    """Runs `make firmware sim` in the repo when the ELF or the simulator is missing."""
    if simulator.is_file() and elf.is_file():
        return
    print("dwt hil: building the firmware and the simulator (make firmware sim) ...", file=out)
    res = subprocess.run(["make", "firmware", "sim"], cwd=repo, stdout=out, stderr=out)
    if res.returncode != 0:
        raise HilError(f"`make firmware sim` failed (exit {res.returncode})")
    for p in (simulator, elf):
        if not p.is_file():
            raise HilError(f"{p} still missing after `make firmware sim`")


def simulator_command(simulator: Path, elf: Path, link_path: Path, duration: float,
                      extra: Sequence[str] = ()) -> List[str]:
    """The simulator's command line (also used by host/tests_hil/simrobot.py)."""
    return [str(simulator), "--elf", str(elf), "--pty-link", str(link_path),
            "--duration", f"{duration:g}", *extra]


def pty_of(line: str) -> Optional[str]:
    """The pty path of the simulator's `pty: /dev/pts/N` line, None for other lines."""
    return line.split(":", 1)[1].strip() if line.startswith("pty:") else None


def stop_process(proc: "subprocess.Popen[str]", timeout: float = 5.0) -> int:
    """SIGTERM (the simulator still prints its summary), SIGKILL after `timeout` s."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


class Simulator:
    """The simulator process; its stdout is drained by a thread (lines kept for errors)."""

    def __init__(self, repo: Path, simulator: Path, elf: Path, link_path: Path,
                 duration: float, extra: List[str]) -> None:
        self.cmd = simulator_command(simulator, elf, link_path, duration, extra)
        self.lines: "queue.Queue[Optional[str]]" = queue.Queue()
        self.tail: List[str] = []
        self.errors: List[str] = []  # its stderr, which is also passed on as it comes
        # In the caller's directory, like every other command: relative paths among the
        # --sim-arg options (--summary, --trace-csv, ...) mean what the caller meant.
        # errors="replace": whatever bytes it writes (a simulator before printable_token
        # quoted a bad token of a file as it was), a drain thread that died on them would
        # hide the reason.
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     stdin=subprocess.DEVNULL, text=True, errors="replace",
                                     bufsize=1)
        self._t = threading.Thread(target=self._drain, daemon=True)
        self._t.start()
        self._te = threading.Thread(target=self._drain_errors, daemon=True)
        self._te.start()

    def _drain(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.tail = (self.tail + [line.rstrip()])[-20:]
            self.lines.put(line.rstrip())
        self.lines.put(None)

    def _drain_errors(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.errors = (self.errors + [line.rstrip()])[-40:]
            try:
                sys.stderr.write(line)
            except (OSError, ValueError):  # our stderr closed: keep draining
                pass

    def why(self) -> str:
        """The simulator's own reason, for an error message: the first line of its stderr
        that is not its usage text (the usage follows a bad option)."""
        self._te.join(timeout=2)
        for line in self.errors:
            if line and not line.startswith(("usage:", " ")):
                return line
        return ""

    def wait_exit(self, seconds: float) -> None:
        """Gives the process up to `seconds` to exit by itself."""
        try:
            self.proc.wait(timeout=seconds)
        except subprocess.TimeoutExpired:
            pass

    def exited(self) -> str:
        """'the simulator exited (code N): why', if it has exited, else ''."""
        code = self.proc.poll()
        if code is None:
            return ""
        why = self.why()
        return f"the simulator exited (code {code})" + (f": {why}" if why else "")

    def end_state(self) -> str:
        """The `end_state` of the JSON summary it printed last ('' if none came): how a
        simulator that exited 0 by itself ended."""
        self._t.join(timeout=2)
        for line in reversed(self.tail):
            if line.startswith("{"):
                try:
                    return str(json.loads(line).get("end_state", ""))
                except (ValueError, AttributeError):
                    return ""
        return ""

    def wait_pty(self, timeout: float) -> str:
        """The pty path from the line `pty: /dev/pts/N`."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise HilError(f"the simulator printed no `pty:` line within {timeout:g} s")
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            if line is None:
                self.proc.wait()
                why = self.why() or " | ".join(self.tail)
                raise HilError(f"the simulator exited (code {self.proc.returncode}) before its "
                               "pty was ready" + (f": {why}" if why else ""))
            pty = pty_of(line)
            if pty is not None:
                return pty

    def stop(self) -> int:
        """Stops the process, waits for the drain thread and closes the pipe."""
        code = stop_process(self.proc)
        self._t.join(timeout=5)
        self._te.join(timeout=5)
        for f in (self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()
        return code


SIM_ENDS = {  # the summary's end_state, for a simulator that ended before the run
    "duration_reached": "the simulator's --duration ran out first (a --sim-arg=--duration "
                        "shorter than the run?)",
    "firmware_stopped": "the firmware stopped the simulated core (sleep with interrupts "
                        "off)",
}


JOYSTICK_OPTIONS = ("descriptor", "script", "plug", "unplug", "replug", "nak_rate")
JOYSTICK_FLAGS = ("low_speed", "stall_set_idle")
# The simulated alpha sensor (sim/README.md): --alpha-sensor ZERO fits it.
ALPHA_SENSOR_OPTIONS = ("alpha_sensor", "alpha_sensor_fail_at")
ALPHA_SENSOR_FLAGS = ("alpha_sensor_reversed",)


def _passed_through(args: argparse.Namespace, options: Sequence[str],
                    flags: Sequence[str]) -> List[str]:
    """The simulator options of these arguments, as they are: --NAME VALUE for each option
    given, --NAME for each flag set (NAME with dashes for underscores)."""
    out: List[str] = []
    for name in options:
        value = getattr(args, name, None)
        if value is not None:
            out += [f"--{name.replace('_', '-')}", str(value)]
    for name in flags:
        if getattr(args, name, False):
            out.append(f"--{name.replace('_', '-')}")
    return out


def joystick_sim_args(args: argparse.Namespace) -> List[str]:
    """The simulator options of the --joystick-* arguments, passed through as they are."""
    return _passed_through(args, [f"joystick_{n}" for n in JOYSTICK_OPTIONS],
                           [f"joystick_{n}" for n in JOYSTICK_FLAGS])


def alpha_sensor_sim_args(args: argparse.Namespace) -> List[str]:
    """The simulator options of the --alpha-sensor* arguments, passed through as they are."""
    return _passed_through(args, ALPHA_SENSOR_OPTIONS, ALPHA_SENSOR_FLAGS)


class ScriptError(ValueError):
    """A joystick script that cannot be read or parsed (a usage error: exit 2)."""


def script_end(path: Path) -> float:
    """The time of a joystick script's last line (docs/usb.md), 0 if it has none."""
    end = 0.0
    try:
        text = runner.read_script(path)
    except ValueError as e:
        raise ScriptError(str(e)) from None
    for n, raw in enumerate(text.splitlines(), 1):
        words = raw.split("#", 1)[0].split()
        if words:
            try:
                t = float(words[0])
            except ValueError:
                raise ScriptError(f"{path}: not a joystick script line: {raw.strip()!r}") \
                    from None
            if not math.isfinite(t):
                raise ScriptError(f"{path}: line {n}: not a finite time: {raw.strip()!r}")
            end = max(end, t)
    return end


def joystick_seconds(args: argparse.Namespace) -> float:
    """How long a joystick run is logged: --duration, else the script's end + 2 s; at most
    what the simulator runs (ScriptError beyond)."""
    if args.duration is not None:
        seconds, what = float(args.duration), "--duration"
    else:
        seconds = script_end(Path(args.joystick_script)) + 2.0
        what = f"{args.joystick_script}: its last line + 2 s"
    if seconds > SIM_MAX_S:
        raise ScriptError(f"{what}: {seconds:g} s, more than the simulator runs "
                          f"({SIM_MAX_S:g} s)")
    return seconds


def run_cli(args: argparse.Namespace) -> int:
    simulator_arg: Optional[Path] = args.simulator
    elf_arg: Optional[Path] = args.elf
    if args.repo is not None:
        repo = args.repo.resolve()
    elif simulator_arg is not None and elf_arg is not None:
        repo = Path.cwd()
    else:
        repo = find_repo()
    observe = None if args.trajectory else joystick_seconds(args)
    timeout = runner.timeout_of(args, observe)
    simulator = (simulator_arg or repo / SIM_BINARY).resolve()
    elf = (elf_arg or repo / FIRMWARE_ELF).resolve()
    ensure_built(repo, simulator, elf)  # the CLI has checked the paths given explicitly
    # The binding too, before the simulator starts: open_port would build it (about 80 s
    # after a change of lib/) while the simulated robot ran ahead, its frames dropped and a
    # joystick script's timed presses played to a host that was not there yet.
    _native.lib()
    with tempfile.TemporaryDirectory(prefix="dwt-hil-") as tmp:
        # simulated time budget: generous, the run is stopped by us (SIGTERM) when done;
        # the simulator may run faster than real time, but no longer than it can (a long
        # --timeout). --sim-arg --duration S overrides.
        sim = Simulator(repo, simulator, elf, Path(tmp) / "pty",
                        min(max(3600.0, 10 * timeout), SIM_MAX_S),
                        joystick_sim_args(args) + alpha_sensor_sim_args(args) +
                        list(args.sim_arg))
        try:
            outcome = runner.run_on_port(sim.wait_pty(timeout=30), args, observe=observe)
        except PortError as e:
            # The pty vanished before it could be opened: the simulator died at once (an
            # ELF it cannot run, say). Its exit says more than the port does.
            sim.wait_exit(2.0)
            raise HilError(sim.exited() or str(e)) from None
        else:
            # A pty that vanished mid-run: the simulator is on its way out; its own exit
            # code and reason, not our SIGTERM's, are what to report.
            if outcome.log.reason == logger.REASON_PORT_LOST:
                sim.wait_exit(2.0)
            died = sim.exited()
        finally:
            code = sim.stop()
    if died and code != 0:
        print(outcome.log.message(), file=sys.stderr)
        raise HilError(died)
    if died and outcome.log.reason == logger.REASON_PORT_LOST:
        # Exit 0 by itself, mid-run: not a lost port but the simulator's end (a
        # --sim-arg --duration shorter than the run, or a firmware that stopped the core).
        print(outcome.log.message(), file=sys.stderr)
        raise HilError(f"the run did not finish: {SIM_ENDS.get(sim.end_state(), died)}")
    return runner.report("hil", args, outcome, f", simulator exit {code}",
                         hint=f"from {elf} in the simulator")
