"""Bad input to the `dwt` commands: a clear error and the right exit code, and nothing the
user had is lost (an input or an earlier output replaced by a command that failed)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import List

import pytest

from conftest import HOST, run_dwt


def sim_csv(path: Path, trajectory: str = "straight") -> Path:
    r = run_dwt(["sim", "--trajectory", trajectory, "--out", str(path)])
    assert r.returncode == 0, r.stderr
    return path


@pytest.mark.parametrize("args", [
    ["fit", "{a}", "--json", "{a}"],
    ["fit", "--json", "{a}", "{b}"],          # --json takes the first log's name
    ["plot", "{a}", "--out", "{a}"],
    ["sim", "--trajectory", "step", "--out", "{a}", "--plot", "{a}"],
    ["drive", "--port", "/dev/null", "--script", "{a}", "--out", "{a}"],
    ["hil", "--out", "{a}", "--joystick-script", "{a}", "--joystick-descriptor", "{b}"],
    # the port: the CSV went into the robot's serial port (exit 0, the log lost)
    ["log", "--port", "{a}", "--out", "{a}"],
    ["run", "--port", "{a}", "--trajectory", "step", "--out", "{a}"],
    ["drive", "--port", "{a}", "--path", "{b}", "--out", "{a}"],
])
def test_an_output_that_is_an_input_is_refused(tmp_path: Path, args: List[str]) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("precious\n")
    b.write_text("also precious\n")
    r = run_dwt([x.format(a=a, b=b) for x in args], cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "would be overwritten" in r.stderr and "Traceback" not in r.stderr
    assert a.read_text() == "precious\n" and b.read_text() == "also precious\n"


@pytest.mark.parametrize("args", [
    ["log", "--port", "/dev/null", "--out", "{gone}"],
    ["run", "--port", "/dev/null", "--trajectory", "step", "--out", "{gone}"],
    ["hil", "--trajectory", "step", "--out", "{gone}"],
    ["sim", "--trajectory", "step", "--out", "{gone}"],
    ["sim", "--trajectory", "step", "--out", "{ok}", "--plot", "{gone}"],
    ["plot", "{ok}", "--out", "{gone}"],
    ["fit", "{ok}", "--json", "{gone}"],
    ["log", "--port", "/dev/null", "--out", "{dir}"],
])
def test_an_output_in_no_directory_is_a_usage_error_for_every_command(
        tmp_path: Path, args: List[str]) -> None:
    # Caught before a port is opened or a run begins, alike for every output: `dwt log
    # --out nodir/x.csv` was exit 1 once the port was open, `--plot nodir/x.png` exit 2.
    ok = tmp_path / "ok.csv"
    ok.write_text("kept\n")
    gone = tmp_path / "no-such-dir" / "x.csv"
    r = run_dwt([x.format(ok=ok, gone=gone, dir=tmp_path) for x in args], cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert ("no directory" in r.stderr or "is a directory" in r.stderr), r.stderr
    assert "Traceback" not in r.stderr and ok.read_text() == "kept\n"


@pytest.mark.parametrize("args", [
    ["run", "--port", "/dev/zero", "--trajectory", "step", "--out", "/dev/null"],
    ["hil", "--trajectory", "step", "--out", "/dev/null"],
])
def test_a_run_whose_csv_cannot_be_read_back_is_refused_before_it_starts(
        tmp_path: Path, args: List[str]) -> None:
    # run and hil summarize from their CSV: with --out /dev/null the whole run went by,
    # and then "empty file", exit 1.
    r = run_dwt(args, cwd=tmp_path)
    assert r.returncode == 2 and "--out /dev/null is not a regular file" in r.stderr, r.stderr


def test_a_figure_that_fails_leaves_the_earlier_csv(tmp_path: Path) -> None:
    # /proc takes no new files: the figure fails after the simulation, and the CSV of the
    # earlier run at --out must still be there as it was.
    out = sim_csv(tmp_path / "run.csv")
    before = out.read_bytes()
    r = run_dwt(["sim", "--trajectory", "circle", "--out", str(out), "--plot", "/proc/x.png"])
    assert r.returncode == 1 and "/proc/x.png" in r.stderr and "Traceback" not in r.stderr
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]  # no temporary file left


def test_an_output_that_is_not_a_regular_file_is_written_not_replaced(tmp_path: Path) -> None:
    # `--out /dev/null` or `/dev/stdout`: the temporary file beside it then replaced it (the
    # device node itself, for root). A FIFO stands in for them here: it must stay a FIFO,
    # its reader get the CSV, and the figure still be drawn.
    import os
    import stat
    import threading
    fifo = tmp_path / "out.csv"
    os.mkfifo(fifo)
    got: List[bytes] = []

    def read() -> None:
        with open(fifo, "rb") as f:
            got.append(f.read())
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        r = run_dwt(["sim", "--trajectory", "step", "--out", str(fifo),
                     "--plot", str(tmp_path / "s.png")], cwd=tmp_path)
    finally:
        if reader.is_alive():  # unblock it, whatever happened
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        reader.join(timeout=10)
    assert r.returncode == 0, r.stderr
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert got and got[0].startswith(b"t_s,v5_ref_mps,") and got[0].count(b"\n") > 100
    assert (tmp_path / "s.png").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "s.png"]


def test_plot_titles_and_file_names_with_dollars(tmp_path: Path) -> None:
    # A '$' in a file name is shown as it is; a title that is broken mathtext is an error
    # that says so (matplotlib raised a parser traceback for both).
    src = sim_csv(tmp_path / "r_$^$.csv")
    r = run_dwt(["plot", str(src), "--out", str(tmp_path / "a.png")])
    assert r.returncode == 0, r.stderr
    r = run_dwt(["plot", str(src), "--out", str(tmp_path / "b.png"), "--title", r"$\foo$"])
    assert r.returncode == 1 and "cannot draw the figure" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "b.png").exists()


def test_an_unknown_option_shows_the_subcommands_usage() -> None:
    r = run_dwt(["fit", "x.csv", "--bogus"])
    assert r.returncode == 2
    assert r.stderr.startswith("usage: dwt fit") and "unrecognized arguments: --bogus" in r.stderr


@pytest.mark.parametrize("args, message", [
    (["fit", "x.csv", "--battery", "1e300"], "--battery: must be in [1, 60]"),
    (["fit", "x.csv", "--current-offset", "1"], "--current-offset: must be in [-0.1, 0.1]"),
    (["log", "--port", "p", "--out", "o.csv", "--baud", "9.6"], "--baud: not an integer"),
    # ... for every command with a port (friction and alpha took any int, -5 a failed open)
    (["friction", "--port", "p", "--baud", "-5"], "--baud: must be in [50, 4000000]"),
    (["alpha", "--port", "p", "--baud", "0"], "--baud: must be in [50, 4000000]"),
    (["hil", "--trajectory", "step", "--out", "o.csv", "--joystick-nak-rate", "5"],
     "--joystick-nak-rate: must be in [0, 1)"),
    (["hil", "--trajectory", "step", "--out", "o.csv", "--joystick-plug=-5"],
     "--joystick-plug: must be in [0, 1000000000]"),
    # ... and beyond the simulator's 1e9 s, which refused it (exit 1, "the simulator exited")
    (["hil", "--trajectory", "step", "--out", "o.csv", "--joystick-plug", "1e300"],
     "--joystick-plug: must be in [0, 1000000000]"),
    # Options the simulator refuses without another (sim/main.cpp), or that mean nothing
    # without a joystick: usage errors here, before it is started (or built)
    (["hil", "--trajectory", "step", "--out", "o.csv", "--joystick-replug", "5"],
     "--joystick-replug needs --joystick-unplug"),
    (["hil", "--trajectory", "step", "--out", "o.csv", "--joystick-script", "s.txt"],
     "--joystick-script needs --joystick-descriptor"),
    (["hil", "--trajectory", "step", "--out", "o.csv", "--joystick-unplug", "1"],
     "--joystick-unplug needs --joystick-descriptor"),
    # Signed values argparse would take for options ("expected one argument"):
    (["sim", "--trajectory", "step", "--rho", "-inf"], "--rho: must be finite"),
    (["sim", "--trajectory", "step", "--rho", "-1e-3"], "--rho: must be finite and > 0"),
    (["fit", "x.csv", "--current-offset", "-1e3"], "--current-offset: must be in [-0.1, 0.1]"),
    # dwt::kRhoMin (0.1 1/s, control_loop.h): what the firmware's Start/Manual refuse
    (["run", "--port", "p", "--trajectory", "circle", "--rho", "0.09", "--out", "o.csv"],
     "rho must be >= 0.1 1/s"),
    # A signed first value of an option that takes several: its own range check, not
    # "expected 4 arguments" (argparse takes -1 there, and -1e-3 once told it is a number).
    (["friction", "--port", "p", "--set", "-1", "0", "0", "0"], "motor 1: c = -1 N m"),
    (["friction", "--port", "p", "--joint", "-0.5", "0"], "the joint: c = -0.5 N m"),
    (["sim", "--trajectory", "step", "--out", "o.csv", "--loop", "firmware",
      "--compensate-friction", "-1e-3", "0"], "the compensation c = -0.001 N m"),
])
def test_values_out_of_range_are_usage_errors(tmp_path: Path, args: List[str],
                                              message: str) -> None:
    r = run_dwt(args, cwd=tmp_path)
    assert r.returncode == 2 and message in r.stderr, r.stderr


def test_a_broken_pipe_is_not_an_error_message() -> None:
    # `dwt info | head -0`: the reader is gone before dwt writes; no "Broken pipe" error
    # (nor Python's "Exception ignored" at exit) on stderr.
    import os
    env = dict(os.environ, PYTHONPATH=str(HOST))
    p = subprocess.Popen([sys.executable, "-m", "dwt", "info"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env)
    assert p.stdout is not None
    p.stdout.close()
    _, err = p.communicate(timeout=60)
    text = err.decode()
    assert "Broken pipe" not in text and "Traceback" not in text, text
    assert "Exception ignored" not in text, text


def silent_sim(tmp_path: Path, stderr_line: str = "", exit_code: int = -1) -> Path:
    """A stand-in simulator that prints its pty line and then sends nothing (or, with
    exit_code >= 0, prints stderr_line and exits at once)."""
    exe = tmp_path / "silent-sim"
    body = ("import os, sys, time\n"
            "m, s = os.openpty()\n"
            "print('pty:', os.ttyname(s), flush=True)\n")
    if exit_code >= 0:
        body += (f"print({stderr_line!r}, file=sys.stderr, flush=True)\n"
                 "os.close(s); os.close(m)\n"
                 f"sys.exit({exit_code})\n")
    else:
        body += "while True:\n    time.sleep(0.1)\n"
    exe.write_text(f"#!{sys.executable}\n" + body)
    exe.chmod(0o755)
    return exe


def joystick_files(tmp_path: Path) -> List[str]:
    desc, script = tmp_path / "d.hex", tmp_path / "s.txt"
    desc.write_text("00\n")
    script.write_text("0.0 0 0 0 0 c 1\n")
    return ["--joystick-descriptor", str(desc), "--joystick-script", str(script)]


def test_hil_joystick_run_without_telemetry_is_a_clear_error(tmp_path: Path) -> None:
    # No frame before the time-out on a joystick run (no --trajectory): this crashed in
    # the report, which asked the trajectory for the time-out.
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    r = run_dwt(["hil", "--out", str(tmp_path / "j.csv"), *joystick_files(tmp_path),
                 "--simulator", str(silent_sim(tmp_path)), "--elf", str(elf),
                 "--timeout", "1"], cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "no telemetry frame within 1 s" in r.stderr and "in the simulator" in r.stderr


def test_hil_says_why_the_simulator_died(tmp_path: Path) -> None:
    # It printed its pty and exited at once: the port then fails to open, but what the
    # user needs is the simulator's own reason.
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    sim = silent_sim(tmp_path, "dwt-robot-sim: not an AVR ELF file", exit_code=2)
    r = run_dwt(["hil", "--trajectory", "step", "--out", str(tmp_path / "x.csv"),
                 "--simulator", str(sim), "--elf", str(elf)], cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "the simulator exited (code 2): dwt-robot-sim: not an AVR ELF file" in r.stderr


def test_hil_shows_a_simulator_error_that_is_not_utf8(tmp_path: Path) -> None:
    # The simulator quotes a bad token of a joystick file as it is (`bad hex \x84R`): its
    # stderr is not UTF-8. That was a traceback in the thread reading it, and no reason.
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    sim = silent_sim(tmp_path)
    sim.write_text(f"#!{sys.executable}\n"
                   "import sys\n"
                   "sys.stderr.buffer.write(b'usb: d.hex: bad hex \\x84R\\n')\n"
                   "sys.exit(2)\n")
    r = run_dwt(["hil", "--trajectory", "step", "--out", str(tmp_path / "x.csv"),
                 "--simulator", str(sim), "--elf", str(elf)], cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "the simulator exited (code 2) before its pty was ready: usb: d.hex: bad hex" \
        in r.stderr, r.stderr


def duration_checking_sim(tmp_path: Path) -> Path:
    """A stand-in simulator that refuses a --duration over 1e9 s as the real one does, and
    otherwise exits at once (code 3) before its pty."""
    exe = tmp_path / "duration-sim"
    exe.write_text(f"#!{sys.executable}\n"
                   "import sys\n"
                   "d = float(sys.argv[sys.argv.index('--duration') + 1])\n"
                   "if not 0 < d <= 1e9:\n"
                   "    print(f'dwt-robot-sim: --duration: must be in (0, 1000000000]: {d:g}',\n"
                   "          file=sys.stderr)\n"
                   "    sys.exit(2)\n"
                   "print('dwt-robot-sim: duration ok', file=sys.stderr)\n"
                   "sys.exit(3)\n")
    exe.chmod(0o755)
    return exe


def test_hil_keeps_the_simulators_time_within_what_it_runs(tmp_path: Path) -> None:
    # A long --timeout asked the simulator for 10 x as much simulated time, past its 1e9 s:
    # its refusal of a --duration the user never gave was the error.
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    r = run_dwt(["hil", "--trajectory", "step", "--out", str(tmp_path / "x.csv"),
                 "--simulator", str(duration_checking_sim(tmp_path)), "--elf", str(elf),
                 "--timeout", "1e9"], cwd=tmp_path)
    assert "duration ok" in r.stderr and "must be in" not in r.stderr, r.stderr


@pytest.mark.parametrize("script, duration, message", [
    ("0 0 0 0 0 c 0\ninf 0 0 0 0 c 1\n", None, "line 2: not a finite time"),
    ("0 0 0 0 0 c 0\n1e308 0 0 0 0 c 1\n", None, "more than the simulator runs"),
    ("0 0 0 0 0 c 0\n", "2e9", "--duration: 2e+09 s, more than the simulator runs"),
])
def test_hil_joystick_time_the_simulator_cannot_run_is_a_usage_error(
        tmp_path: Path, script: str, duration: str, message: str) -> None:
    elf = tmp_path / "f.elf"
    elf.write_bytes(b"x")
    files = joystick_files(tmp_path)
    Path(files[3]).write_text(script)
    r = run_dwt(["hil", "--out", str(tmp_path / "j.csv"), *files,
                 "--simulator", str(duration_checking_sim(tmp_path)), "--elf", str(elf),
                 *(["--duration", duration] if duration else [])], cwd=tmp_path)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and "duration ok" not in r.stderr


@pytest.mark.parametrize("which", ["--elf", "--simulator"])
def test_hil_explicit_paths_must_exist(tmp_path: Path, which: str) -> None:
    # Given explicitly and missing: a usage error, and no `make` is started for it.
    other = tmp_path / "other"
    other.write_bytes(b"x")
    paths = {"--elf": str(other), "--simulator": str(other)}
    paths[which] = str(tmp_path / "missing")
    r = run_dwt(["hil", "--trajectory", "step", "--out", str(tmp_path / "x.csv"),
                 "--elf", paths["--elf"], "--simulator", paths["--simulator"]], cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert f"{which}: no such file" in r.stderr and "make" not in r.stderr


def test_scripts_that_are_not_text_are_usage_errors(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.txt"
    garbage.write_bytes(bytes(range(128, 256)))
    r = run_dwt(["drive", "--port", "/dev/null", "--out", str(tmp_path / "d.csv"),
                 "--script", str(garbage)])
    assert r.returncode == 2 and "not a text file" in r.stderr, r.stderr
    desc = tmp_path / "d.hex"
    desc.write_text("00\n")
    r = run_dwt(["hil", "--out", str(tmp_path / "j.csv"), "--joystick-descriptor", str(desc),
                 "--joystick-script", str(garbage)])
    assert r.returncode == 2 and "not a text file" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_plot_of_a_header_only_csv_is_an_error(tmp_path: Path) -> None:
    src = sim_csv(tmp_path / "r.csv")
    header = tmp_path / "h.csv"
    header.write_text(src.read_text().splitlines()[0] + "\n")
    r = run_dwt(["plot", str(header), "--out", str(tmp_path / "h.png")])
    assert r.returncode == 1 and "no rows to plot" in r.stderr, r.stderr
    assert not (tmp_path / "h.png").exists()


def test_sim_refuses_what_it_would_silently_round_away(tmp_path: Path) -> None:
    out = tmp_path / "x.csv"
    r = run_dwt(["sim", "--trajectory", "straight", "--out", str(out), "--duration=1e-300"])
    assert r.returncode == 2 and "shorter than one integration step" in r.stderr, r.stderr
    r = run_dwt(["sim", "--trajectory", "straight", "--out", str(out), "--continuous",
                 "--rho", "2000"])
    assert r.returncode == 2 and "rho x integration step" in r.stderr, r.stderr
    assert not out.exists()


@pytest.mark.parametrize("port, why", [("file", "not a serial device"),
                                        ("dir", "a directory, not a serial device")])
def test_a_port_that_is_not_a_tty_is_named(tmp_path: Path, port: str, why: str) -> None:
    path = tmp_path / port
    path.write_text("x") if port == "file" else path.mkdir()
    r = run_dwt(["log", "--port", str(path), "--out", str(tmp_path / "o.csv")])
    assert r.returncode == 1 and why in r.stderr, r.stderr


def test_the_cli_names_are_the_models() -> None:
    """The parser keeps its own copies of the names (it builds without the binding): each
    must be the model's, or an option would offer what the library refuses."""
    from dwt import cli, model
    assert set(cli.TRAJECTORY_NAMES) == set(model.TRAJECTORIES)
    assert set(cli.CONTROLLER_NAMES) == set(model.CONTROLLERS)
    assert cli.TORQUE_MAP_NAMES == model.TORQUE_MAPS
