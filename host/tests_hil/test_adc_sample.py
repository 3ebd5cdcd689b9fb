"""The ADC's sample-and-hold in the simulated robot (sim/adc_hold.h): a conversion returns
the input 1.5 ADC clocks after it started, not the one when the firmware reads it.

The firmware alternates the two current channels (motor_driver.cpp sense_poll, called at
a control step's start, poll A, and after motor::drive near its end, poll B): motor 1 is
started at poll B of step k-1 and read at poll A of step k, motor 2 started at A_k and
read at B_k. Between a start and its read the current changes (the new compare value
written just before B; the speed), so the telemetry currents of step k must be the
plant's (the simulator's trace at every plant step) at the starts: motor 1's just before
step k-1 ended (the last plant steps before the trace's fw_steps reaches k, either side
of the compare value's write), motor 2's at step k's start (its end in the trace minus
its length, the next row's step_cycles). Before the model (simavr converts at the ADCL
read) they were the plant's at the reads: motor 1 off by up to 10 mA, motor 2 by 11 mA
from the starts' values on a parking run at 10 ms."""
from __future__ import annotations

from pathlib import Path
from typing import List, Tuple

import numpy as np

import simrobot
from dwt import csvlog

from test_reference_inputs import _dwt

CPU_HZ = 16e6
# The telemetry's current is below the plant's |i| by the ADC's truncations (1 V/A, 10
# bits of 5 V: 4.88 mA per count, simavr's 1023/5000 scale, then whole mA): 0..6.6 mA at
# the currents of this run, and at most 0.5 mA above (the mV rounding).
BELOW, ABOVE = 7e-3, 1e-3     # [A]
PLANT_STEPS_BEFORE_END = 4    # motor 1's candidates: the last 0.4 ms of step k-1 at 10 kHz


def _run(elf: Path, tmp: Path) -> Tuple[csvlog.Run, np.ndarray]:
    csv, trace = tmp / "parking.csv", tmp / "trace.csv"
    sim = ["--trace-csv", str(trace), "--trace-hz", "10000"]   # every plant step
    r = _dwt(["hil", "--trajectory", "parking", "--period-ms", "10", "--out", str(csv),
              "--elf", str(elf), "--simulator", str(simrobot.SIM),
              *[f"--sim-arg={a}" for a in sim]])
    assert r.returncode == 0, r.stderr[-2000:]
    return csvlog.read_run(csv), np.genfromtxt(trace, delimiter=",", names=True)


def _fits(reading: float, plant: np.ndarray) -> bool:
    """The reading is one of these plant currents through the ADC chain."""
    d = np.abs(plant) - reading
    return bool(np.any((d > -ABOVE) & (d < BELOW)))


def test_currents_are_sampled_at_the_conversion_start(elf: Path, tmp_path: Path) -> None:
    run, tr = _run(elf, tmp_path)
    fw = tr["fw_steps"]
    at_start: List[List[bool]] = [[], []]   # reading matches the plant at the start
    at_read: List[List[bool]] = [[], []]    # ... at the read
    for j in range(1, len(run["step"]) - 1):
        k = int(run["step"][j])
        if run["step"][j + 1] != k + 1 or run["state"][j] == 0:
            continue
        end_prev, end = int(np.searchsorted(fw, k)), int(np.searchsorted(fw, k + 1))
        if end_prev < PLANT_STEPS_BEFORE_END or end >= len(fw):
            continue
        start = tr["t_s"][end] - run["step_cycles"][j + 1] / CPU_HZ   # poll A of step k
        at_a = int(np.searchsorted(tr["t_s"], start, side="right")) - 1
        near_b_prev = slice(end_prev - PLANT_STEPS_BEFORE_END, end_prev + 1)
        near_b = slice(end - PLANT_STEPS_BEFORE_END, end + 1)
        i1, i2 = float(run["i1_A"][j]), float(run["i2_A"][j])
        at_start[0].append(_fits(i1, tr["i1_A"][near_b_prev]))
        at_read[0].append(_fits(i1, tr["i1_A"][at_a:at_a + 1]))
        at_start[1].append(_fits(i2, tr["i2_A"][at_a:at_a + 1]))
        at_read[1].append(_fits(i2, tr["i2_A"][near_b]))
    for m in (0, 1):
        start, read = np.array(at_start[m]), np.array(at_read[m])
        print(f"motor {m + 1}: {start.mean():.3f} of {start.size} readings match the plant at "
              f"the conversion's start, {read.mean():.3f} at the read")
        assert start.size > 300
        assert start.all(), f"motor {m + 1}: {np.flatnonzero(~start)[:10]}"
    # The test can tell: motor 1's current changed between start and read (the new compare
    # value) in many steps. (Motor 2's, 2.5 ms apart, mostly within the ADC's steps.)
    assert np.mean(at_read[0]) < 0.9
