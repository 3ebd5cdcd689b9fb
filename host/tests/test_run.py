"""`dwt run` on a serial port, against the stand-in robot (fake_robot_sim.py), which speaks
the firmware's protocol on a pty and records the commands it receives; the run on the real
firmware in simavr is in tests_hil/test_run_real.py."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import List

import numpy as np
import pytest

from conftest import HOST, StandIn, run_dwt
from procwait import signal_when
from dwt import csvlog, model


def dwt_run(robot: StandIn, out: Path, *extra: str) -> List[str]:
    return ["run", "--port", str(robot.link), "--out", str(out), *extra]


def test_run_commands_the_input_and_logs_it(robot: StandIn, tmp_path: Path) -> None:
    out, png = tmp_path / "r.csv", tmp_path / "r.png"
    r = run_dwt(dwt_run(robot, out, "--trajectory", "circle", "--controller", "feedforward",
                        "--period-ms", "20", "--plot", str(png)), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    line = r.stdout.strip()
    assert "\n" not in line and line.startswith("circle feedforward run rho=10 20 ms")
    assert robot.last_command() == "stop"
    assert robot.commands()[:3] == ["stop", "config", "start"]  # Stop first: re-arms
    run = csvlog.read_run(out)
    state = run["state"]
    assert state[0] == 1 and state[-1] == 0       # from the start until Idle again (+1 s)
    assert (run["kind"][state == 1] == model.TRAJECTORIES["circle"]).all()
    assert (run["mode"][state == 1] == model.CONTROLLERS["feedforward"]).all()
    assert np.diff(run["t_s"][state == 1]) == pytest.approx(0.02, abs=1e-6)
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("robot", [1.0], indirect=True)   # real time: the run lasts seconds
def test_an_interrupted_run_sends_stop(robot: StandIn, tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) or SIGTERM in the middle of the input: Stop reaches the robot, the
    CSV keeps what was logged, exit 130; the figure asked for is not drawn, and that is
    said with the command that draws it."""
    out, fig = tmp_path / "i.csv", tmp_path / "i.png"
    env = dict(os.environ, PYTHONPATH=str(HOST))
    proc = subprocess.Popen([sys.executable, "-m", "dwt", *dwt_run(robot, out, "--trajectory",
                             "parking", "--plot", str(fig))],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=tmp_path)
    # Once a row of the run is logged (the CSV is made with the first: a Trajectory frame),
    # well inside the 4 s input. Was: 0.5 s after the stand-in had the Start, which on a
    # loaded machine need not have brought a frame of the run to the log yet.
    stderr = signal_when(proc, out.exists, "nothing logged")
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    assert robot.last_command() == "stop"
    run = csvlog.read_run(out)
    assert len(run["t_s"]) > 0 and (run["state"] == 1).all()   # interrupted mid-input
    assert not fig.exists()
    assert f"no figure drawn, the run did not finish; `dwt plot {out} --out {fig}`" in stderr


def test_run_on_a_missing_port_is_a_one_line_error(tmp_path: Path) -> None:
    r = run_dwt(["run", "--port", str(tmp_path / "no-such-tty"), "--trajectory", "step",
                 "--out", str(tmp_path / "x.csv")], cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "no such device" in r.stderr
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("args, what", [
    (["--period-ms", "60"], "--period-ms must be 5..50"),
    (["--rho", "30"], "rho x period"),          # 30 x 0.05 >= 1
    (["--plot", "x.xyz"], "x.xyz"),
])
def test_run_refuses_bad_arguments_before_opening_the_port(robot: StandIn, tmp_path: Path,
                                                           args: List[str], what: str) -> None:
    r = run_dwt(dwt_run(robot, tmp_path / "x.csv", "--trajectory", "straight", *args),
                cwd=tmp_path)
    assert r.returncode == 2 and what in r.stderr and "Traceback" not in r.stderr
    assert robot.commands() == []


def test_run_on_a_silent_port_says_no_telemetry(tmp_path: Path) -> None:
    """A port with nothing behind it that speaks (a pty nobody writes to): exit 1 after
    --timeout, saying no frame came, and the Stop is still written."""
    import pty as ptymod
    master, slave = ptymod.openpty()
    try:
        r = run_dwt(["run", "--port", os.ttyname(slave), "--trajectory", "step", "--out",
                     str(tmp_path / "x.csv"), "--timeout", "1"], cwd=tmp_path)
        os.set_blocking(master, False)
        sent = os.read(master, 4096)
    finally:
        os.close(master)
        os.close(slave)
    assert r.returncode == 1 and "no telemetry frame within 1 s" in r.stderr
    assert "Traceback" not in r.stderr
    from dwt import link
    assert link.encode_frame(link.stop_command()) in sent


def test_a_robot_that_restarts_mid_run_is_not_a_finished_run(tmp_path: Path) -> None:
    """A reset during the input brings the robot back Idle by itself: that must not pass
    for the end of the run (exit 1, said why), and the log keeps what came before."""
    robot = StandIn(tmp_path, 10.0, "--restart-at", "2.0")   # rotation lasts 2.75 s
    try:
        out = tmp_path / "r.csv"
        r = run_dwt(dwt_run(robot, out, "--trajectory", "rotation", "--period-ms", "20"),
                    cwd=tmp_path)
    finally:
        robot.close()
    assert r.returncode == 1 and "the robot restarted" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    run = csvlog.read_run(out)
    assert (run["state"] == 1).all() and run["t_s"][-1] < 2.0


def test_a_restart_before_the_start_shows_only_sets_the_robot_up_again() -> None:
    """Opening an Uno's port resets it, and frames its USB-serial chip kept from before
    (Idle at the default period) can carry the set-up through Config to the Start before
    the reset shows, after the bootloader's silence. The new boot's frames (the step from
    0) then mean: set it up again; it was "restarted" (exit 1) before
    (tests_hil/test_reset_on_open.py's sim with the kept frames). Once a frame has shown
    the run, a restart ends it as before."""
    from dwt import link
    from dwt.runner import RunDriver
    from test_drive import FakeReader, frame
    r = FakeReader()
    d = RunDriver(r, 50)  # type: ignore[arg-type]
    d.on_frame(frame(500))                    # stale: Stop, Config
    d.on_frame(frame(501))                    # stale, the period as asked: Start
    assert d.phase == "start"
    d.on_frame(frame(0))                      # the new boot: Stop and Config again
    assert d.phase == "config" and not d.until(frame(0))
    assert [p[0] for p in r.sent] == [link.TYPE_STOP, link.TYPE_CONFIG, link.TYPE_START,
                                      link.TYPE_STOP, link.TYPE_CONFIG]
    d.on_frame(frame(1))
    assert d.phase == "start" and r.sent[-1][0] == link.TYPE_START
    d.on_frame(frame(2, link.STATE_TRAJECTORY))
    assert d.phase == "running" and d.keep(frame(2, link.STATE_TRAJECTORY))
    d.on_frame(frame(0))                      # a reset during the run ends it
    assert d.phase == "restarted" and d.until(frame(0))


def test_a_lost_stop_is_sent_again_until_the_robot_is_idle(tmp_path: Path) -> None:
    # The stand-in loses the first two Stops (as the firmware's full receive ring could):
    # the session's end sends Stop every 0.1 s until a frame shows Idle, then no more. Sent
    # once, as before, the robot would have gone on with its input.
    robot = StandIn(tmp_path, 1.0, "--lose-stops", "2")  # real time: the run lasts seconds
    try:
        env = dict(os.environ, PYTHONPATH=str(HOST))
        proc = subprocess.Popen([sys.executable, "-m", "dwt",
                                 *dwt_run(robot, tmp_path / "l.csv", "--trajectory", "parking")],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env, cwd=tmp_path)
        stderr = signal_when(proc, lambda: "start" in robot.commands(), "no Start sent",
                             settle=0.5)
        assert proc.returncode == 130, stderr
        time.sleep(0.3)  # the stand-in reads its pty once a period
        stops = robot.commands().count("stop")
    finally:
        robot.close()
    assert 3 <= stops <= 4, robot.commands()


def test_frames_that_never_show_idle_are_not_called_no_frame(tmp_path: Path) -> None:
    # A robot that goes on with its input whatever Stop it is sent (here: the stand-in
    # loses them all, after a first run left it driving the circle, 8.6 s): its frames came,
    # but none showed Idle before the time-out. That was "no telemetry frame within 1 s".
    robot = StandIn(tmp_path, 1.0, "--lose-stops", "1000000")
    try:
        r = run_dwt(dwt_run(robot, tmp_path / "a.csv", "--trajectory", "circle",
                            "--timeout", "1.5"), cwd=tmp_path)
        assert r.returncode == 1, r.stderr   # the first run: Start taken, then the time-out
        r = run_dwt(dwt_run(robot, tmp_path / "b.csv", "--trajectory", "step",
                            "--timeout", "1"), cwd=tmp_path)
    finally:
        robot.close()
    assert r.returncode == 1, r.stderr
    assert "no telemetry frame" not in r.stderr, r.stderr
    assert "did not stop" in r.stderr and "(the last: trajectory)" in r.stderr, r.stderr
