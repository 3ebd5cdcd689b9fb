"""`dwt fit`'s friction balance where the firmware's timing is not the ideal one: the
compare value written at the end of the control step (t_j + its length, the next row's
step_cycles), not at t_j, and a current read late (the simulator's motor 2, ~0.2 period
after t_j). The current paired with tau_need's central difference must be weighted as that
difference weights the acceleration (fit._current_at_rows): checked here against the
triangle kernel integrated numerically, and end to end on test_fit_joint's synthetic robot
with that timing."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dwt import csvlog, fit, fit_joint
from test_fit_friction import (B_TRUE, BATTERY, C_TRUE, K_TRUE, PERIOD, R_TRUE,
                                SUBSTEPS)
from test_fit_joint import (C_TOL, B_TOL, CJ_TRUE, BJ_TRUE, SE_BAND, expected_errors,
                            robot_log)

CPU_HZ = 16e6     # the Uno's clock: step_cycles counts it


def test_drive_delays_from_step_cycles() -> None:
    # Row j's pwm is written step_cycles[j + 1] cycles after t_j: 40000 cycles at 16 MHz are
    # 2.5 ms, a quarter of 10 ms; 32000 a fifth. Unknown (saturated count, a lost row, the
    # last row): the known ones' median.
    t = np.arange(6) * 0.01
    step = np.array([3, 4, 5, 6, 8, 9])
    cycles = np.array([0, 40000, 32000, 0xFFFF, 40000, 40000])
    d = fit.drive_delays(t, step, cycles)
    assert d == pytest.approx([0.25, 0.2, 0.25, 0.25, 0.25, 0.25])
    assert fit.drive_delays(t, step, np.zeros(6)) == pytest.approx(np.zeros(6))


def _kernel_mean_current(r: float, k: float, volts: tuple, delays: tuple, w0: float,
                         acc: float, period: float) -> float:
    """(V(t) - K w(t)) / R weighted by 1 - |t| / T over t_j +- T (t_j = 0), by the midpoint
    rule: V steps from volts[0] to [1] at -T + delays[0] T, to [2] at delays[1] T."""
    n = 400000
    t = (np.arange(n) + 0.5) / n * 2 * period - period
    v = np.where(t < -period + delays[0] * period, volts[0],
                 np.where(t < delays[1] * period, volts[1], volts[2]))
    weight = 1 - np.abs(t) / period
    return float(np.sum(weight * (v - k * (w0 + acc * t)) / r) / np.sum(weight))


@pytest.mark.parametrize("late,side", [(0.0, "before"), (0.15, "before"), (0.3, "after")])
def test_the_current_is_the_kernel_mean(late: float, side: str) -> None:
    """A rotor at constant acceleration (the kernel mean of its speed is w(t_j) then), the
    voltage stepping at 0.22 T and 0.25 T after the rows; the reading at t_j + late T, on
    the side of the row's step it falls on (0.25 T)."""
    r, k, w0, acc = 16.0, 0.019, 300.0, 2000.0
    volts, delays = (4.0, 9.0, -3.0), (0.22, 0.25)
    v_read = volts[1] if side == "before" else volts[2]
    w_read = w0 + acc * late * PERIOD
    reading = (v_read - k * w_read) / r
    rows = fit.MotorRows(volts=np.array(volts), w_mean=np.full(3, w0),
                         amps=np.full(3, abs(reading)), rows=3,
                         drive_delay=np.array([0.0, *delays]))
    got = fit._current_at_rows(rows, np.full(3, reading), np.full(3, v_read),
                               np.full(3, w_read - w0), r, k)[2]
    want = _kernel_mean_current(r, k, volts, delays, w0, acc, PERIOD)
    assert got == pytest.approx(want, abs=1e-6)
    # the half step at t_j (what the fit took before) is off by ~0.2 of the 12 V step / R
    half = reading + (volts[1] - v_read) / r + (volts[2] - volts[1]) / (2 * r)
    assert abs(half - want) > 0.05


def test_recovers_the_friction_with_the_simulators_timing(tmp_path: Path) -> None:
    """The pwm in effect 5 plant steps (0.25 T) after t_j, motor 2 read 4 (0.2 T) after
    t_j, the fit told so (--timing 0,before --timing 0.2,before): the tolerances of
    test_fit_joint's recovery. (Before the fix: b_J 2.012e-2, 4.5 expected standard errors
    high, the motors' b 6 % low.)"""
    path = tmp_path / "late.csv"
    truth = robot_log(path, (CJ_TRUE, BJ_TRUE), drive=5, late2=4)
    timing = [fit.Timing(0.0, "before"), fit.Timing(4 / SUBSTEPS, "before")]
    f = fit.fit_runs([path], battery=BATTERY, current_offset=0.0, timing=timing).joint
    assert f is not None and f.refused is None, f
    m1, m2 = f.motors
    x = np.array([m1.coulomb, m1.viscous, m2.coulomb, m2.viscous, f.coulomb, f.viscous])
    true = np.array([C_TRUE[0], B_TRUE[0], C_TRUE[1], B_TRUE[1], CJ_TRUE, BJ_TRUE])
    expected = expected_errors(truth)
    tol = np.where(np.arange(6) < 4, 3.0, SE_BAND) * expected + np.array(
        [C_TOL * C_TRUE[0], B_TOL * B_TRUE[0], C_TOL * C_TRUE[1], B_TOL * B_TRUE[1], 0, 0])
    for name, xi, ti, tl in zip(fit_joint.UNKNOWNS, x, true, tol):
        assert abs(xi - ti) < tl, (name, xi, ti, tl, f)


# ---- the default Timing: the firmware's ADC polling (fit.firmware_timings) -----------------

def _log_rows(tmp_path: Path, period: float, cycles: float, n: int = 8) -> fit.MotorRows:
    """Motor 1's rows of a firmware log at `period` whose every step took `cycles`."""
    cols = {c: np.zeros(n) for c in (*csvlog.COLUMNS, *csvlog.FIRMWARE_COLUMNS)}
    cols.update(t_s=np.arange(n) * period, step=np.arange(n) + 3, state=np.ones(n),
                thd1_radps=np.arange(n) * 1.0, thd2_radps=np.ones(n),
                pwm1=np.arange(n) * 10.0, pwm2=np.full(n, 50.0), i1_A=np.full(n, 0.1),
                i2_A=np.full(n, 0.1), step_cycles=np.full(n, cycles))
    path = tmp_path / "rows.csv"
    csvlog.write_array(path, np.column_stack(list(cols.values())), list(cols))
    return fit.rows_from_run(csvlog.read_run(path), BATTERY)[0]


@pytest.mark.parametrize("period,d", [(0.01, 0.22), (0.05, 0.044)])
def test_motor_1_is_sampled_when_the_previous_step_wrote_its_pwm(
        tmp_path: Path, period: float, d: float) -> None:
    """A step of 2.2 ms (35200 cycles at 16 MHz: the firmware's at 10 ms) writes its
    compare value, and starts motor 1's conversion, 0.22 of a 10 ms period after t_j,
    0.044 of 50 ms: row j's motor 1 reading is of t_j - (1 - d) T, under row j-2's pwm;
    motor 2's of t_j, under row j-1's."""
    rows = _log_rows(tmp_path, period, 2.2e-3 * CPU_HZ)
    t1, t2 = fit.firmware_timings(rows)
    assert (str(t1), str(t2)) == ("-1+d,before", "+0.00,before")
    s = fit.samples(rows, t1)
    j = 4
    assert s.v_primary[j] == pytest.approx(rows.volts[j - 2])     # row j-2's pwm
    assert s.v_alt[j] == pytest.approx(rows.volts[j - 1])
    # samples j and j+1 at t_{j-1} + d T and t_j + d T: the mean speed between them
    m = rows.w_mean
    assert s.w_pair[j] == pytest.approx((1 - d) * m[j] + d * m[j + 1])
    s2 = fit.samples(rows, t2)
    assert s2.v_primary[j] == pytest.approx(rows.volts[j - 1]) and s2.w_pair[j] == m[j + 1]


def test_without_step_cycles_the_default_is_offset_0_side_fitted(tmp_path: Path) -> None:
    """A log whose step_cycles are all 0 (not measured) tells no step length: no derived
    Timing, the fit tries offset 0 on both sides as before."""
    assert fit.firmware_timings(_log_rows(tmp_path, 0.01, 0.0)) is None
    assert fit.Timing.parse("-1+d,after") == fit.Timing(-1.0, "after", steps=True)


def test_the_default_timing_recovers_the_friction_of_the_firmwares_readings(
        tmp_path: Path) -> None:
    """The synthetic robot read as the firmware reads it (drive 5 plant steps, 0.25 T, in
    step_cycles: 40000 cycles; motor 1 at the previous step's write, motor 2 at t_j), fitted
    with the default Timing: test_fit_joint's tolerances. Told the old default instead
    (both at t_j), motor 1's reading 0.75 T early goes unaccounted."""
    path = tmp_path / "firmware.csv"
    truth = robot_log(path, (CJ_TRUE, BJ_TRUE), drive=5, early1=True)
    res = fit.fit_runs([path], battery=BATTERY, current_offset=0.0)
    assert [m.timing for m in res.motors] == ["-1+d,before", "+0.00,before"]
    f = res.joint
    assert f is not None and f.refused is None, f
    m1, m2 = f.motors
    x = np.array([m1.coulomb, m1.viscous, m2.coulomb, m2.viscous, f.coulomb, f.viscous])
    true = np.array([C_TRUE[0], B_TRUE[0], C_TRUE[1], B_TRUE[1], CJ_TRUE, BJ_TRUE])
    tol = np.where(np.arange(6) < 4, 3.0, SE_BAND) * expected_errors(truth) + np.array(
        [C_TOL * C_TRUE[0], B_TOL * B_TRUE[0], C_TOL * C_TRUE[1], B_TOL * B_TRUE[1], 0, 0])
    for name, xi, ti, tl in zip(fit_joint.UNKNOWNS, x, true, tol):
        assert abs(xi - ti) < tl, (name, xi, ti, tl, f)
    for m, r_true, k_true in zip(res.motors, R_TRUE, K_TRUE):
        assert m.resistance == pytest.approx(r_true, rel=0.01), m
        assert m.k_emf == pytest.approx(k_true, rel=0.002), m
    old = fit.fit_runs([path], battery=BATTERY, current_offset=0.0,
                       timing=[fit.Timing(0.0, "before"), fit.Timing(0.0, "before")])
    assert old.motors[0].rms_residual > 2 * res.motors[0].rms_residual, old.motors[0]
