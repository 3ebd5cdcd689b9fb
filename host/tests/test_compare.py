"""dwt plot --compare: the differences between two runs, the figure with both, the errors.

The runs are firmware_like_csv's: every column constant or linear in t, so that OTHER
interpolated onto RUN's times is exact and each expected difference is the one made."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import matplotlib.pyplot as plt
import numpy as np
import pytest

from conftest import run_dwt
from dwt import compare, csvlog, plot
from test_plot_cli import assert_png, firmware_like_csv


def shifted(src: Path, dest: Path, change: Callable[[csvlog.Run], None]) -> csvlog.Run:
    """A copy of the run at `src` changed in place by `change`, written to `dest`."""
    run = csvlog.read_run(src)
    change(run)
    csvlog.write_array(dest, run.data, run.columns)
    return csvlog.read_run(dest)


def column(run: csvlog.Run, name: str) -> np.ndarray:
    """The column itself (Run.__getitem__ gives a view of run.data), to change it."""
    return run.data[:, run.columns.index(name)]


@pytest.fixture
def ref(tmp_path: Path) -> Path:
    p = tmp_path / "robot.csv"
    firmware_like_csv(p, ())          # t = 0, 0.05 .. 1.45 s: 30 rows
    return p


def test_a_constant_offset_is_its_rms_and_its_max(tmp_path: Path, ref: Path) -> None:
    def change(r: csvlog.Run) -> None:
        column(r, "v5_mps")[:] += 0.1
        column(r, "x5_m")[:] += 0.003
        column(r, "y5_m")[:] += 0.004
        # +0.01 and -0.03 N m in turn: RMS sqrt((0.01^2 + 0.03^2) / 2), max 0.03
        column(r, "tau1_Nm")[:] += np.where(np.arange(len(r.data)) % 2, -0.03, 0.01)
    other = shifted(ref, tmp_path / "sim.csv", change)
    c = compare.compare(csvlog.read_run(ref), other)
    assert (c.rows, c.left_out) == (30, 0)
    assert c.overlap_s == pytest.approx(1.45)
    d = c.differences
    assert (d["v5"].rms, d["v5"].max) == (pytest.approx(0.1), pytest.approx(0.1))
    assert (d["path"].rms, d["path"].max) == (pytest.approx(5.0), pytest.approx(5.0))
    assert d["path"].unit == "mm"
    assert d["tau1"].rms == pytest.approx(math.sqrt((0.01 ** 2 + 0.03 ** 2) / 2))
    assert d["tau1"].max == pytest.approx(0.03)
    for name in ("w5", "thd1", "thd2", "tau2", "alpha"):
        assert d[name].rms == pytest.approx(0.0, abs=1e-12) and d[name].max < 1e-12, name


def test_another_rate_over_a_shorter_span(tmp_path: Path, ref: Path) -> None:
    """OTHER every 20 ms from 0.51 to 1.01 s: RUN's rows at 0.55 .. 1.00 s are compared."""
    other = tmp_path / "sim.csv"
    firmware_like_csv(other, (), rows=26, t0=0.51, dt=0.02)
    run = csvlog.read_run(ref)
    c = compare.compare(run, csvlog.read_run(other))
    assert c.overlap_s == pytest.approx(0.5) and c.rows == 10
    assert c.differences["path"].max == pytest.approx(0.0, abs=1e-9)  # linear: exact
    # and the other way round: RUN's rows every 50 ms interpolated at OTHER's 26
    c = compare.compare(csvlog.read_run(other), run)
    assert c.overlap_s == pytest.approx(0.5) and c.rows == 26


def test_rows_with_nan_are_left_out_and_counted(tmp_path: Path, ref: Path) -> None:
    def change(r: csvlog.Run) -> None:
        column(r, "v5_mps")[:] += 0.1
        column(r, "t_s")[:] += 0.025   # half a step later: between RUN's rows
        column(r, "w5_radps")[10] = math.nan
    other = shifted(ref, tmp_path / "sim.csv", change)
    run = csvlog.read_run(ref)
    column(run, "tau2_Nm")[3] = math.nan
    c = compare.compare(run, other)
    # OTHER's NaN at 0.525 s reaches RUN's rows at 0.50 and 0.55 s (each between it and a
    # neighbour); RUN's own at row 3. Overlap: 0.025 .. 1.45 s, RUN's rows 1..29.
    assert (c.rows, c.left_out) == (29 - 3, 3)
    assert c.overlap_s == pytest.approx(1.425)
    assert c.differences["v5"].rms == pytest.approx(0.1)
    assert all(math.isfinite(d.rms) and math.isfinite(d.max) for d in c.differences.values())
    assert "left out 3 rows with NaN" in c.summary("sim.csv")


def test_runs_that_cannot_be_compared(tmp_path: Path, ref: Path) -> None:
    run = csvlog.read_run(ref)
    later = tmp_path / "later.csv"
    firmware_like_csv(later, (), t0=2.0)
    with pytest.raises(compare.CompareError, match="do not overlap in time"):
        compare.compare(run, csvlog.read_run(later))
    one = tmp_path / "one.csv"             # 0.51 .. 0.57 s: only RUN's row at 0.55 s
    firmware_like_csv(one, (), rows=3, t0=0.51, dt=0.03)
    with pytest.raises(compare.CompareError, match="1 common sample "):
        compare.compare(run, csvlog.read_run(one))
    restarts = tmp_path / "restarts.csv"
    firmware_like_csv(restarts, (), t_restarts=True)
    with pytest.raises(compare.CompareError, match="not increasing"):
        compare.compare(run, csvlog.read_run(restarts))
    keep = [i for i, c in enumerate(run.columns) if c != "alpha_rad"]
    no_alpha = csvlog.Run(tmp_path / "no-alpha.csv", [run.columns[i] for i in keep],
                          run.data[:, keep])
    with pytest.raises(compare.CompareError, match="without the columns alpha_rad"):
        compare.compare(run, no_alpha)


def test_the_figure_draws_the_other_runs_traces_on_every_panel(tmp_path: Path,
                                                                 ref: Path) -> None:
    def change(r: csvlog.Run) -> None:
        column(r, "v5_mps")[:] += 0.1
    other = shifted(ref, tmp_path / "sim.csv", change)
    fig = plot.figure(csvlog.read_run(ref), compare=other)
    try:
        assert len(fig.axes) == 8
        for ax in fig.axes:
            labels = [t.get_text() for t in ax.get_legend().get_texts()]
            assert any(lb.endswith(": robot.csv") for lb in labels), ax.get_title()
            theirs = [ln for ln in ax.lines if ln.get_label().endswith(": sim.csv")]
            want = 2 if ax.get_title() == "path in the plane" else 1
            assert len(theirs) == want and all(ln.get_linestyle() == "-." for ln in theirs)
        v5 = next(ln for ln in fig.axes[0].lines if ln.get_label() == "actual: sim.csv")
        assert np.allclose(v5.get_ydata(), 0.55)
        assert fig.get_suptitle() == "robot.csv compared with sim.csv"
    finally:
        plt.close(fig)


def test_plot_compare_writes_the_figure_and_the_summary(tmp_path: Path, ref: Path) -> None:
    def change(r: csvlog.Run) -> None:
        column(r, "v5_mps")[:] += 0.1
        column(r, "x5_m")[:] += 0.003
        column(r, "y5_m")[:] += 0.004
    shifted(ref, tmp_path / "sim.csv", change)
    png = tmp_path / "both.png"
    r = run_dwt(["plot", str(ref), "--out", str(png), "--compare", str(tmp_path / "sim.csv")])
    assert r.returncode == 0, r.stderr
    assert_png(png)
    lines = r.stderr.splitlines()
    assert lines[0] == f"wrote {png}" and len(lines) == 2
    assert lines[1].startswith("compared with sim.csv over 1.45 s (30 rows): "
                               "v5 RMS 0.1 m/s (max 0.1), w5 RMS 0 rad/s (max 0)")
    assert lines[1].endswith("path RMS 5 mm (max 5 mm)")


def test_plot_compare_errors_exit_1_with_one_line(tmp_path: Path, ref: Path) -> None:
    png = tmp_path / "both.png"

    def plot_with(other: Path) -> "tuple[int, str]":
        r = run_dwt(["plot", str(ref), "--out", str(png), "--compare", str(other)])
        assert "Traceback" not in r.stderr and not png.exists(), r.stderr
        return r.returncode, r.stderr
    later = tmp_path / "later.csv"
    firmware_like_csv(later, (), t0=2.0)
    assert plot_with(later) == (1, "dwt: error: robot.csv (0.000..1.450 s) and later.csv "
                                   "(2.000..3.450 s) do not overlap in time\n")
    code, err = plot_with(tmp_path / "missing.csv")
    assert code == 1 and err.startswith("dwt: error: ") and "missing.csv" in err
    assert len(err.splitlines()) == 1
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    code, err = plot_with(bad)
    assert code == 1 and "not a DWT run CSV" in err
    # the figure's file as OTHER: a usage error, as when it is RUN
    r = run_dwt(["plot", str(ref), "--out", str(png), "--compare", str(png)])
    assert r.returncode == 2 and f"--out {png} is also --compare" in r.stderr


def test_plot_compare_with_a_cut_off_other_says_so(tmp_path: Path, ref: Path) -> None:
    other = tmp_path / "sim.csv"
    firmware_like_csv(other, ())
    other.write_text(other.read_text()[:-7])  # the last row cut off mid-write
    png = tmp_path / "both.png"
    r = run_dwt(["plot", str(ref), "--out", str(png), "--compare", str(other)])
    assert r.returncode == 0, r.stderr
    assert "(29 rows)" in r.stderr and f"the last line of {other} was cut off" in r.stderr


def test_plot_help_explains_compare() -> None:
    text = " ".join(run_dwt(["plot", "--help"]).stdout.split())
    assert "--compare OTHER" in text and "starts at its run's start" in text
