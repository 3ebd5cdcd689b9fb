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

from dwt import fit, fit_joint
from test_fit_friction import B_TRUE, BATTERY, C_TRUE, PERIOD, SUBSTEPS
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
