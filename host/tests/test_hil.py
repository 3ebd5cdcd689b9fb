"""`dwt hil` against a stand-in simulator (fake_robot_sim.py) with the real one's interface;
the end-to-end run with build/dwt-robot-sim is in test_hil_real when it exists."""
from __future__ import annotations

import os
import stat
import sys
from pathlib import Path
from typing import List

import pytest

from conftest import HOST, run_dwt
from procwait import has_open, signal_when
import numpy as np

from dwt import csvlog, hil, model

REPO = HOST.parent


def fake_sim(tmp_path: Path, *extra: str) -> Path:
    exe = tmp_path / "fake-sim"
    exe.write_text(f"#!/bin/sh\nPYTHONPATH={HOST} exec {sys.executable} "
                   f"{HOST / 'tests' / 'fake_robot_sim.py'} \"$@\" {' '.join(extra)}\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


@pytest.mark.parametrize("extra", [(), ("--ignore-first-start",)])
def test_hil_with_a_stand_in_simulator(tmp_path: Path, extra: tuple,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PYTHONDEVMODE", "1")   # reports unclosed pipes/files on stderr
    elf = tmp_path / "firmware.elf"
    elf.write_bytes(b"\x7fELF")
    out, png = tmp_path / "h.csv", tmp_path / "h.png"
    r = run_dwt(["hil", "--trajectory", "rotation", "--period-ms", "20", "--out", str(out),
                 "--controller", "computed-torque",
                 "--plot", str(png), "--simulator", str(fake_sim(tmp_path, *extra)),
                 "--elf", str(elf), "--timeout", "30"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "peak |tau1|" in r.stdout and len(r.stdout.strip().splitlines()) == 1
    assert "ResourceWarning" not in r.stderr   # the simulator's stdout pipe is closed
    run = csvlog.read_run(out)
    state = run["state"]
    assert state[0] == 1 and state[-1] == 0          # from the start until Idle again
    period = 0.02
    idle_rows = int((state == 0).sum())
    assert abs(idle_rows * period - 1.0) <= 2 * period  # plus 1 s of robot time
    assert (run["t_s"][state == 1] >= 0).all()
    # The stand-in echoes what it was sent: the Start's input and mode, the Config's period.
    assert (run["kind"][state == 1] == model.TRAJECTORIES["rotation"]).all()
    assert (run["mode"][state == 1] == model.CONTROLLERS["computed-torque"]).all()
    assert np.diff(run["t_s"][state == 1]) == pytest.approx(period, abs=1e-6)  # float32 t
    assert run["th5_rad"][-1] == pytest.approx(1.5707963 + 6.2831853, abs=0.05)
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("bits,why", [(1 << 13, "encoder 1 counts the wrong way"),
                                      (1 << 12, "while encoder 2 counted nothing"),
                                      (1 << 4, "implausible count jump"),
                                      (1 << 15, "a wheel did not turn")])
def test_a_run_the_firmware_stopped_on_a_fault_is_not_finished(tmp_path: Path, bits: int,
                                                              why: str) -> None:
    """The firmware went Idle by itself with a stopping fault: the log and the figure are
    written, but the run did not do what was asked (exit 1, and why)."""
    elf = tmp_path / "firmware.elf"
    elf.write_bytes(b"\x7fELF")
    out, png = tmp_path / "h.csv", tmp_path / "h.png"
    r = run_dwt(["hil", "--trajectory", "straight", "--out", str(out), "--plot", str(png),
                 "--simulator", str(fake_sim(tmp_path, "--trip-at", "0.5", "--trip-faults",
                                             str(bits))),
                 "--elf", str(elf), "--timeout", "30"], cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert "the firmware stopped the run" in r.stderr and why in r.stderr, r.stderr
    run = csvlog.read_run(out)
    assert run["t_s"][run["state"] == 1].max() < 0.55   # it stopped at the trip
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_hil_reports_a_simulator_that_dies(tmp_path: Path) -> None:
    exe = tmp_path / "dead-sim"
    exe.write_text("#!/bin/sh\necho 'boom' >&2\nexit 3\n")
    exe.chmod(0o755)
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    r = run_dwt(["hil", "--trajectory", "step", "--out", str(tmp_path / "x.csv"),
                 "--simulator", str(exe), "--elf", str(elf)], cwd=tmp_path)
    assert r.returncode == 1 and "exited" in r.stderr and "Traceback" not in r.stderr


SIM = REPO / hil.SIM_BINARY
ELF = REPO / hil.FIRMWARE_ELF


@pytest.mark.skipif(not (SIM.is_file() and ELF.is_file()) or os.environ.get("DWT_SKIP_HIL") == "1",
                    reason="needs build/dwt-robot-sim and the firmware ELF (make firmware sim)")
def test_hil_real_simulator_straight(tmp_path: Path) -> None:
    out = tmp_path / "real.csv"
    r = run_dwt(["hil", "--trajectory", "straight", "--out", str(out), "--repo", str(REPO),
                 "--timeout", "50"], timeout=58)
    assert r.returncode == 0, r.stderr
    run = csvlog.read_run(out)
    assert run["y5_m"][-1] == pytest.approx(2.0, abs=0.1)   # 2.0 m along +y (B.2)
    assert abs(run["tau1_Nm"]).max() <= 0.1165 + 1e-6


def test_sigterm_to_dwt_hil_stops_the_simulator(tmp_path: Path) -> None:
    """`kill` of `dwt hil` must not leave the simulator running."""
    import signal
    import subprocess
    import time
    pidfile, ptyfile = tmp_path / "sim.pid", tmp_path / "sim.pty"
    stub = tmp_path / "silent-sim"
    stub.write_text(
        f"#!{sys.executable}\n"
        "import os, sys, time\n"
        f"open({str(pidfile)!r}, 'w').write(str(os.getpid()))\n"
        "m, s = os.openpty()\n"
        f"open({str(ptyfile)!r}, 'w').write(os.ttyname(s))\n"
        "print('pty:', os.ttyname(s), flush=True)\n"
        "while True:\n"
        "    time.sleep(0.1)\n")
    stub.chmod(0o755)
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    out = tmp_path / "t.csv"
    env = dict(os.environ, PYTHONPATH=str(HOST))
    proc = subprocess.Popen([sys.executable, "-m", "dwt", "hil", "--trajectory", "step",
                             "--out", str(out), "--simulator", str(stub), "--elf", str(elf),
                             "--timeout", "60"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    # Logging: its status line has come (no frame comes, so no CSV). The pty open alone
    # was too early: a SIGTERM between the open and the logger's start (CI, loaded) got
    # the plain "interrupted" of any command, not the log's "not written".
    assert proc.stderr is not None
    os.set_blocking(proc.stderr.fileno(), False)
    early: List[str] = []

    def logging() -> bool:
        assert proc.stderr is not None
        try:
            early.append(os.read(proc.stderr.fileno(), 65536).decode(errors="replace"))
        except BlockingIOError:
            pass
        return bool(pidfile.exists() and pidfile.read_text() and ptyfile.exists() and
                    has_open(proc.pid, ptyfile.read_text()) and "frames/s" in "".join(early))
    try:
        stderr = signal_when(proc, logging, "dwt hil did not start", sig=signal.SIGTERM,
                             # dwt hil builds the binding first when lib/ changed (80 s
                             # seen on a loaded machine), and only then starts the stub
                             timeout=180)
        stderr = "".join(early) + stderr
    finally:
        left = pidfile.exists() and pidfile.read_text()
        if left:
            try:
                os.kill(int(left), 0)
            except ProcessLookupError:
                left = ""
            else:
                os.kill(int(left), signal.SIGKILL)   # do not leak it when the test fails
    assert not left, "the simulator was left running"   # stopped and reaped by `dwt hil`
    # 130 like any interrupted command (SIGTERM is handled as Ctrl-C), not "did not finish"
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    assert "interrupted" in stderr and "did not finish" not in stderr
    # The stub never sends a frame: nothing was logged, so no CSV was made (a SIGTERM
    # with frames logged keeps them all: test_logger's Ctrl-C test).
    assert not out.exists() and "not written" in stderr


@pytest.mark.parametrize("figure", ["h.xyz", "a-directory", "no-such-dir/h.png"])
def test_hil_checks_the_figure_path_before_running(tmp_path: Path, figure: str) -> None:
    (tmp_path / "a-directory").mkdir()
    started = tmp_path / "started"
    exe = tmp_path / "sim"
    exe.write_text(f"#!/bin/sh\ntouch {started}\nexec {fake_sim(tmp_path)} \"$@\"\n")
    exe.chmod(0o755)
    elf = tmp_path / "firmware.elf"
    elf.write_bytes(b"\x7fELF")
    out = tmp_path / "h.csv"
    r = run_dwt(["hil", "--trajectory", "rotation", "--out", str(out),
                 "--plot", str(tmp_path / figure), "--simulator", str(exe), "--elf", str(elf),
                 "--timeout", "30"], cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith("dwt hil: error:")
    assert not started.exists() and not out.exists()      # nothing was run


def test_a_joystick_run_passes_the_options_and_sends_no_start(tmp_path: Path) -> None:
    """Without --trajectory the simulated joystick drives: its options reach the simulator
    as they are, no Start is sent, and the run is logged for the script's length + 2 s of
    robot time."""
    script = tmp_path / "j.txt"
    script.write_text("# t_s x y rz throttle hat buttons\n0.0 0 0 0 0 c 0\n0.6 0 -1 0 0 c 1\n")
    desc = tmp_path / "d.hex"
    desc.write_text("00\n")
    record = tmp_path / "received.txt"
    out = tmp_path / "j.csv"
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    r = run_dwt(["hil", "--joystick-descriptor", str(desc), "--joystick-script", str(script),
                 "--joystick-low-speed", "--joystick-nak-rate", "0.25", "--period-ms", "20",
                 "--out", str(out), "--simulator",
                 str(fake_sim(tmp_path, "--record", str(record))), "--elf", str(elf)],
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("joystick j hil 20 ms")
    lines = record.read_text().splitlines()
    assert lines[0] == (f"args --joystick-descriptor {desc} --joystick-script {script} "
                        "--joystick-nak-rate 0.25 --joystick-low-speed")
    # (The final Stop may not be read before the simulator is stopped right after it.)
    assert "config" in lines and "start" not in lines
    run = csvlog.read_run(out)
    assert (len(run["t_s"]) - 1) * 0.02 == pytest.approx(0.6 + 2.0, abs=0.021)


def test_the_alpha_sensor_options_reach_the_simulator(tmp_path: Path) -> None:
    """--alpha-sensor ZERO, --alpha-sensor-reversed and --alpha-sensor-fail-at S are the
    simulator's own (sim/README.md), passed through as they are."""
    record = tmp_path / "received.txt"
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    r = run_dwt(["hil", "--trajectory", "rotation", "--period-ms", "20",
                 "--out", str(tmp_path / "a.csv"), "--alpha-sensor", "5000",
                 "--alpha-sensor-reversed", "--alpha-sensor-fail-at", "2.5", "--simulator",
                 str(fake_sim(tmp_path, "--record", str(record))), "--elf", str(elf),
                 "--timeout", "30"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = record.read_text().splitlines()
    assert lines[0] == "args --alpha-sensor 5000 --alpha-sensor-fail-at 2.5 --alpha-sensor-reversed"


@pytest.mark.parametrize("args, what", [
    ([], "--trajectory, or a joystick run"),
    (["--joystick-script", "j.txt"], "--trajectory, or a joystick run"),
    (["--trajectory", "step", "--duration", "3"], "--duration is for joystick runs"),
    (["--joystick-script", "nope.txt", "--joystick-descriptor", "d.hex"], "no such file"),
    (["--trajectory", "step", "--alpha-sensor-reversed"], "needs --alpha-sensor"),
    (["--trajectory", "step", "--alpha-sensor-fail-at", "1"], "needs --alpha-sensor"),
    (["--trajectory", "step", "--alpha-sensor", "16384"], "must be in [0, 16383]"),
    (["--trajectory", "step", "--alpha-sensor", "0", "--alpha-sensor-fail-at", "-1"],
     "must be in [0, 1000000000]"),
])
def test_hil_joystick_usage_errors(tmp_path: Path, args: list, what: str) -> None:
    (tmp_path / "j.txt").write_text("0 0 0 0 0 c 0\n")
    (tmp_path / "d.hex").write_text("00\n")
    r = run_dwt(["hil", "--out", str(tmp_path / "x.csv"), *args], cwd=tmp_path)
    assert r.returncode == 2 and what in r.stderr and "Traceback" not in r.stderr


def test_the_binding_is_built_before_the_simulator_starts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """After a change of lib/ the binding takes about 80 s to build. Built at the port's
    open, the simulated robot ran on alone meanwhile: its frames were dropped and a joystick
    script's timed presses played to nobody. So it comes first, before the simulator."""
    order: List[str] = []

    class Started(Exception):
        pass

    def simulator(*_args: object, **_kwargs: object) -> None:
        order.append("simulator")
        raise Started

    monkeypatch.setattr(hil, "ensure_built", lambda *_args: None)
    from dwt import _native
    monkeypatch.setattr(_native, "lib", lambda: order.append("binding"))
    monkeypatch.setattr(hil, "Simulator", simulator)
    from dwt import cli
    # A joystick run: nothing of the model (the binding) is asked for before the port opens.
    args = cli.build_parser().parse_args(
        ["hil", "--joystick-script", str(REPO / "test/data/joystick/circle_button9.txt"),
         "--joystick-descriptor", str(REPO / "test/data/joystick/freedom24-synthetic.hex"),
         "--out", str(tmp_path / "x.csv"),
         "--simulator", str(tmp_path / "sim"), "--elf", str(tmp_path / "firmware.elf")])
    with pytest.raises(Started):
        hil.run_cli(args)
    assert order == ["binding", "simulator"]
