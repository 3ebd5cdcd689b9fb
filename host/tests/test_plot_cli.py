"""The figure and the console script: help, exit codes, outputs."""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest

from conftest import run_dwt
from dwt import csvlog, link, logger

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_png(path: Path, min_w: int = 600) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR"
    w, h = struct.unpack(">II", data[16:24])
    assert w >= min_w and h >= 400
    assert zlib.crc32(data[12:29]) == struct.unpack(">I", data[29:33])[0]  # IHDR chunk CRC
    assert data[-8:-4] == b"IEND"


def test_help_explains_each_subcommand() -> None:
    r = run_dwt(["--help"])
    assert r.returncode == 0
    for cmd in ("sim", "plot", "log", "hil", "info", "fit"):
        assert f"  {cmd} " in r.stdout
    assert "exit codes" in r.stdout
    for cmd in ("sim", "plot", "log", "hil", "fit"):
        h = run_dwt([cmd, "--help"])
        assert h.returncode == 0 and "usage: dwt " + cmd in h.stdout
    assert "130 when interrupted" in " ".join(run_dwt(["hil", "--help"]).stdout.split())


def test_help_lists_every_subcommand_once() -> None:
    """Each subcommand the parser has gets one line of `dwt --help` that begins with its
    name (the description's list, not argparse's second one), and the usage names COMMAND."""
    import argparse
    from dwt import cli
    sub = next(a for a in cli.build_parser()._actions
               if isinstance(a, argparse._SubParsersAction))
    out = run_dwt(["--help"]).stdout
    assert out.startswith("usage: dwt [-h] [--version] COMMAND ...")
    lines = out.splitlines()
    for name in sub.choices:
        starts = [ln for ln in lines if ln.strip().split(" ")[0] == name]
        assert len(starts) == 1, (name, starts)


def test_usage_errors_exit_2() -> None:
    assert run_dwt([]).returncode == 2
    assert run_dwt(["sim", "--out", "x.csv"]).returncode == 2                      # no trajectory
    assert run_dwt(["sim", "--trajectory", "loop", "--out", "x.csv"]).returncode == 2
    assert run_dwt(["sim", "--trajectory", "step", "--rho", "-1", "--out", "x"]).returncode == 2
    assert run_dwt(["sim", "--trajectory", "step", "--continuous", "--period-ms", "20",
                    "--out", "x"]).returncode == 2
    r = run_dwt(["sim", "--trajectory", "straight", "--rho", "25", "--out", "x.csv"])
    assert r.returncode == 2 and "rho x period" in r.stderr and "Traceback" not in r.stderr
    assert run_dwt(["nosuch"]).returncode == 2
    assert run_dwt(["log", "--port", "/dev/null", "--out", "x.csv", "--baud", "0"]).returncode == 2


def test_sim_writes_csv_plot_and_one_summary_line(tmp_path: Path) -> None:
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    r = run_dwt(["sim", "--trajectory", "straight", "--controller", "computed-torque",
                 "--out", str(out), "--plot", str(png)])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    assert "peak |tau1|" in lines[0] and "|tau2|" in lines[0] and "RMS" in lines[0] and "max" in lines[0]
    assert csvlog.header_of(out) == list(csvlog.COLUMNS)
    assert_png(png)


def test_plot_of_a_firmware_log_and_errors(tmp_path: Path) -> None:
    # a firmware-log-shaped CSV: the 46 columns, a few rows
    p = tmp_path / "fw.csv"
    with csvlog.CsvWriter(p, logger.LOG_COLUMNS) as w:
        for i in range(30):
            t = i * 0.05
            w.write([t, 0.5, 0.45, 0, 0, 12.5, 12.0, 12.5, 12.0, 0, 0.5 * t, 0, 0.45 * t, 1.57,
                     0, 0, 0.45 * t - 0.172, 1.57, 0.02, 0.02] + [i] * 26)
    png = tmp_path / "fw.png"
    r = run_dwt(["plot", str(p), "--out", str(png)])
    assert r.returncode == 0, r.stderr
    assert_png(png)
    r = run_dwt(["plot", str(tmp_path / "missing.csv"), "--out", str(png)])
    assert r.returncode == 1 and "Traceback" not in r.stderr and r.stderr.startswith("dwt: error")
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    r = run_dwt(["plot", str(bad), "--out", str(png)])
    assert r.returncode == 1 and "not a DWT run CSV" in r.stderr


def test_info_and_version() -> None:
    r = run_dwt(["info"])
    assert r.returncode == 0 and "wheel_torque_limit = 0.1165" in r.stdout
    assert run_dwt(["--version"]).returncode == 0


def firmware_like_csv(path: Path, columns: "tuple[str, ...]", rows: int = 30,
                      t_restarts: bool = False, t0: float = 0.0, dt: float = 0.05) -> None:
    """A CSV of the 20 run columns plus `columns`, each constant or linear in t_s (t0, then
    every dt); t_s restarts at row 15 if asked."""
    with csvlog.CsvWriter(path, (*csvlog.COLUMNS, *columns)) as w:
        for i in range(rows):
            t = t0 + (i % 15 if t_restarts else i) * dt
            w.write([t, 0.5, 0.45, 0, 0, 12.5, 12.0, 12.5, 12.0, 0, 0.5 * t, 0, 0.45 * t, 1.57,
                     0, 0, 0.45 * t - 0.172, 1.57, 0.02, 0.02] + [i] * len(columns))


def test_plot_says_where_the_figure_went_and_a_cut_off_last_line(tmp_path: Path) -> None:
    p, png = tmp_path / "fw.csv", tmp_path / "fw.png"
    firmware_like_csv(p, tuple(logger.LOG_COLUMNS[20:]))
    r = run_dwt(["plot", str(p), "--out", str(png)])
    assert r.returncode == 0 and f"wrote {png}" in r.stderr and "cut off" not in r.stderr
    assert_png(png)
    text = p.read_text()
    p.write_text(text[:-7])                    # the last row cut off mid-write
    png.unlink()
    r = run_dwt(["plot", str(p), "--out", str(png)])
    assert r.returncode == 0, r.stderr
    assert f"wrote {png}" in r.stderr and "cut off" in r.stderr
    assert_png(png)


def test_plot_of_a_log_from_before_the_alpha_sensor(tmp_path: Path) -> None:
    """Logs of schema 1 and 2 end at usb_state, without alpha_angle and alpha_status."""
    p, png = tmp_path / "old.csv", tmp_path / "old.png"
    firmware_like_csv(p, tuple(csvlog.FIRMWARE_COLUMNS))
    assert "alpha_status" not in csvlog.header_of(p)
    r = run_dwt(["plot", str(p), "--out", str(png)])
    assert r.returncode == 0 and f"wrote {png}" in r.stderr, r.stderr
    assert_png(png)


def test_plot_of_a_csv_with_seq_but_no_step(tmp_path: Path) -> None:
    # before: taken for a firmware log, and its non-increasing t_s needed `step` (KeyError)
    p, png = tmp_path / "seq.csv", tmp_path / "seq.png"
    firmware_like_csv(p, ("seq",), t_restarts=True)
    r = run_dwt(["plot", str(p), "--out", str(png)])
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert_png(png)


@pytest.mark.parametrize("figure", ["s.xyz", "a-directory", "no-such-dir/s.png", "noext"])
def test_sim_and_plot_check_the_figure_path_before_any_work(tmp_path: Path, figure: str) -> None:
    (tmp_path / "a-directory").mkdir()
    out, fig = tmp_path / "s.csv", tmp_path / figure
    r = run_dwt(["sim", "--trajectory", "step", "--out", str(out), "--plot", str(fig)])
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith("dwt sim: error:") and str(fig) in r.stderr
    assert not out.exists()                    # not simulated only to fail at the figure
    log = tmp_path / "fw.csv"
    firmware_like_csv(log, tuple(logger.LOG_COLUMNS[20:]))
    r = run_dwt(["plot", str(log), "--out", str(fig)])
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith("dwt plot: error:")


@pytest.mark.parametrize("args", [
    ["sim", "--trajectory", "step", "--out", "x.csv", "--duration", "inf"],
    ["sim", "--trajectory", "step", "--out", "x.csv", "--rho", "inf"],
    ["sim", "--trajectory", "step", "--out", "x.csv", "--sample-ms", "Infinity"],
    ["fit", "x.csv", "--battery", "inf"],
    ["hil", "--trajectory", "step", "--out", "x.csv", "--timeout", "inf",   # never `make`
     "--simulator", "/bin/false", "--elf", "/bin/false"],
    ["fit", "x.csv", "--current-offset", "nan"],
    ["fit", "x.csv", "--current-offset=-inf"],
])
def test_infinite_and_nan_arguments_are_usage_errors(tmp_path: Path, args: list) -> None:
    r = run_dwt(args, cwd=tmp_path)
    opt = next(a.split("=")[0] for a in args
               if a.startswith("--") and a not in ("--trajectory", "--out", "--simulator",
                                                   "--elf"))
    assert r.returncode == 2 and f"argument {opt}: must be finite" in r.stderr, r.stderr
    assert not (tmp_path / "x.csv").exists()


def test_fit_timing_help_and_a_negative_offset(tmp_path: Path) -> None:
    r = run_dwt(["fit", "--help"])
    text = " ".join(r.stdout.split())          # argparse wraps the help text
    assert "OFFSET in [-1, 1)" in text and "--timing=-0.2,before" in text
    # the way the help says works: a missing file (exit 1), not a usage error (exit 2)
    r = run_dwt(["fit", str(tmp_path / "none.csv"), "--timing=-0.2,before"])
    assert r.returncode == 1, r.stderr


def test_checking_a_figure_path_leaves_the_callers_figures_open(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt
    from dwt import plot
    fig = plt.figure()
    try:
        assert plot.output_problem(tmp_path / "f.png") is None
        assert "extension" in (plot.output_problem(tmp_path / "f.xyz") or "")
        assert plt.fignum_exists(fig.number)
    finally:
        plt.close(fig)


def test_a_stop_on_a_fault_is_marked_where_and_when(tmp_path: Path) -> None:
    """Driving (Manual) until row 12 latches wheel-stalled (bit 15) and the robot goes
    Idle; row 15 has an encoder glitch while idle (stops nothing); a new run from row 18
    (the latch cleared), stopped at row 20 by an implausible count jump. The saturation
    bit (5, not a stop) is set throughout. Each stop gets a line at its time on every
    time panel and a cross at its place on the path, named."""
    from dwt import plot
    p = tmp_path / "fw.csv"
    cols = logger.LOG_COLUMNS
    with csvlog.CsvWriter(p, cols) as w:
        for i in range(30):
            t = i * 0.05
            row = [t, 0.5, 0.45, 0, 0, 12.5, 12.0, 12.5, 12.0, 0, 0.5 * t, 0, 0.45 * t, 1.57,
                   0, 0, 0.45 * t - 0.172, 1.57, 0.02, 0.02] + [0] * (len(cols) - 20)
            row[cols.index("step")] = i
            running = i < 12 or 18 <= i < 20
            row[cols.index("state")] = link.STATE_MANUAL if running else link.STATE_IDLE
            faults = 1 << 5
            faults |= (1 << 15) if 12 <= i < 18 else 0
            faults |= (1 << 4) if i in (15, 20) else 0
            row[cols.index("faults")] = faults
            w.write(row)
    run = csvlog.read_run(p)
    assert plot.stop_events(run) == [(12, ["wheel-stalled"]), (20, ["encoder"])]
    fig = plot.figure(run)
    try:
        time_panels = [a for a in fig.axes if a.get_title() != "path in the plane"]
        path_panel = next(a for a in fig.axes if a.get_title() == "path in the plane")
        assert len(time_panels) == 7
        for ax in time_panels:
            xs = sorted({round(float(ln.get_xdata()[0]), 6) for ln in ax.lines
                         if ln.get_linestyle() == ":"})
            assert xs == [0.6, 1.0], ax.get_title()
        crosses = [ln for ln in path_panel.lines if ln.get_marker() == "x"]
        assert [(float(c.get_xdata()[0]), round(float(c.get_ydata()[0]), 6)) for c in crosses] \
            == [(0.0, 0.27), (0.0, 0.45)]
        labels = [t.get_text() for t in path_panel.get_legend().get_texts()]
        assert "stopped: wheel-stalled" in labels and "stopped: encoder" in labels
    finally:
        import matplotlib.pyplot as plt
        plt.close(fig)
    # A log that begins with the fault latched (an earlier run's) marks nothing either.
    late = tmp_path / "late.csv"
    lines = p.read_text().splitlines()
    late.write_text("\n".join([lines[0], *lines[13:18]]) + "\n")
    assert plot.stop_events(csvlog.read_run(late)) == []
    # A simulation CSV has no faults: nothing to mark.
    sim_csv = tmp_path / "sim.csv"
    firmware_like_csv(sim_csv, ())
    assert plot.stop_events(csvlog.read_run(sim_csv)) == []



def test_an_overrun_is_marked_as_a_stop_only_with_idle(tmp_path: Path) -> None:
    """kFaultOverrun (bit 3) in a row of the running robot is a step that started late,
    and nothing stopped (row 4); a hung step's stop is Idle with the bit kept (row 7 on),
    and one late step while idle after that (row 12, the bit cleared between) is none."""
    from dwt import plot
    p = tmp_path / "overrun.csv"
    cols = logger.LOG_COLUMNS
    with csvlog.CsvWriter(p, cols) as w:
        for i in range(14):
            row = [0.0] * len(cols)
            row[cols.index("t_s")] = i * 0.005
            row[cols.index("step")] = i
            row[cols.index("state")] = link.STATE_MANUAL if i < 7 else link.STATE_IDLE
            row[cols.index("faults")] = link.FAULT_OVERRUN if i in (4, 7, 8, 9, 12) else 0
            w.write(row)
    assert plot.stop_events(csvlog.read_run(p)) == [(7, ["overrun"])]
