"""`dwt sim --loop firmware` (the firmware's ControlLoop with DC motors, natively) against
the firmware ELF on the simulated robot (`dwt hil`): the same library code runs in both,
in double on the host and in the AVR's float in simavr, so the runs must agree closely.
What they do not share: the plant step (1 ms RK4 against 10 kHz), the encoders' phase at
each step, the current sense, the host's command timing, and the path error itself (the
simulation's is the true pose's, `dwt hil`'s the firmware's estimate's: they differ by
the dead reckoning's error, a few millimetres). Hence 15 % + 3 mm on the path error RMS and
10 % on the peak torques."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

import pytest

from dwt import sim
from test_backlash import hil_run, path_rms_mm


def peaks(text: str) -> tuple:
    m = re.search(r"peak \|tau1\| ([0-9.]+) N m, \|tau2\| ([0-9.]+) N m", text)
    assert m, text[-500:]
    return float(m.group(1)), float(m.group(2))


@pytest.mark.parametrize("kind, controller, friction, joint", [
    ("circle", "paper", (), 0.0), ("parking", "computed-torque", (), 0.0),
    ("straight", "paper", (), 0.0), ("circle", "computed-torque", (0.002, 2e-6), 0.0),
    ("circle", "computed-torque", (), 0.02)])
def test_the_native_firmware_loop_runs_as_the_elf_does(elf: Path, tmp_path: Path, kind: str,
                                                       controller: str,
                                                       friction: Sequence[float],
                                                       joint: float) -> None:
    extra = ["--motor-coulomb", f"{friction[0]:g}", "--motor-viscous", f"{friction[1]:g}"] \
        if friction else []
    if joint:
        extra += ["--joint-viscous", f"{joint:g}"]
    r, summary, _, _ = hil_run(elf, tmp_path, kind, None, extra=extra,
                               controller=controller)
    assert summary["plant"]["joint_viscous"] == pytest.approx(joint)
    text = r.stdout + r.stderr
    hil_rms, hil_peaks = path_rms_mm(text), peaks(text)
    s = sim.simulate(sim.SimOptions(kind, controller=controller, loop="firmware",
                                    motor_coulomb=friction[0] if friction else 0.0,
                                    motor_viscous=friction[1] if friction else 0.0,
                                    joint_viscous=joint))
    sim_rms = s.summary.rms_path_error * 1000
    sim_peaks = (s.summary.peak_tau1, s.summary.peak_tau2)
    print(f"{kind} {controller} friction {tuple(friction)} joint {joint:g}: path error RMS "
          f"hil {hil_rms:.2f} "
          f"mm, sim {sim_rms:.2f} mm; peak torques hil {hil_peaks}, sim "
          f"({sim_peaks[0]:.4f}, {sim_peaks[1]:.4f}) N m")
    assert abs(sim_rms - hil_rms) <= 0.15 * hil_rms + 3.0
    for h, p in zip(hil_peaks, sim_peaks):
        assert p == pytest.approx(h, rel=0.10)
