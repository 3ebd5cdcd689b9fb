"""`dwt sim --loop firmware` (the firmware's ControlLoop with DC motors, natively) against
the firmware ELF on the simulated robot (`dwt hil`): the same library code runs in both,
in double on the host and in the AVR's float in simavr, so the runs must agree closely.
What they do not share: the plant step (1 ms RK4 against 10 kHz), the encoders' phase at
each step, the current sense, the host's command timing, and the path error itself (the
simulation's is the true pose's, `dwt hil`'s the firmware's estimate's: they differ by
the dead reckoning's error, a few millimetres). Hence 15 % + 3 mm on the path error RMS and
10 % on the peak torques, with the plant's own friction (the joint's, the axles') as without."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Dict, Sequence

import pytest

from dwt import sim
from test_backlash import hil_run, path_rms_mm


def peaks(text: str) -> tuple:
    m = re.search(r"peak \|tau1\| ([0-9.]+) N m, \|tau2\| ([0-9.]+) N m", text)
    assert m, text[-500:]
    return float(m.group(1)), float(m.group(2))


# plant: friction of the plant's own, as SimOptions fields; the simulator's options and its
# summary's plant keys have the same names (joint_viscous: --joint-viscous).
AXLES = {"front_axle_viscous": 2e-4, "rear_axle_coulomb": 5e-4}


@pytest.mark.parametrize("kind, controller, friction, plant", [
    ("circle", "paper", (), {}), ("parking", "computed-torque", (), {}),
    ("straight", "paper", (), {}), ("circle", "computed-torque", (0.002, 2e-6), {}),
    ("circle", "computed-torque", (), {"joint_viscous": 0.02}),
    ("circle", "computed-torque", (), AXLES)])
def test_the_native_firmware_loop_runs_as_the_elf_does(elf: Path, tmp_path: Path, kind: str,
                                                       controller: str,
                                                       friction: Sequence[float],
                                                       plant: Dict[str, float]) -> None:
    extra = ["--motor-coulomb", f"{friction[0]:g}", "--motor-viscous", f"{friction[1]:g}"] \
        if friction else []
    for key, value in plant.items():
        extra += [f"--{key.replace('_', '-')}", f"{value:g}"]
    r, summary, _, _ = hil_run(elf, tmp_path, kind, None, extra=extra,
                               controller=controller)
    for key in ("joint_viscous", *AXLES):
        assert summary["plant"][key] == pytest.approx(plant.get(key, 0.0)), key
    text = r.stdout + r.stderr
    hil_rms, hil_peaks = path_rms_mm(text), peaks(text)
    s = sim.simulate(sim.SimOptions(kind, controller=controller, loop="firmware",
                                    motor_coulomb=friction[0] if friction else 0.0,
                                    motor_viscous=friction[1] if friction else 0.0,
                                    **plant))  # type: ignore[arg-type]
    sim_rms = s.summary.rms_path_error * 1000
    sim_peaks = (s.summary.peak_tau1, s.summary.peak_tau2)
    print(f"{kind} {controller} friction {tuple(friction)} plant {plant}: path error RMS "
          f"hil {hil_rms:.2f} "
          f"mm, sim {sim_rms:.2f} mm; peak torques hil {hil_peaks}, sim "
          f"({sim_peaks[0]:.4f}, {sim_peaks[1]:.4f}) N m")
    assert abs(sim_rms - hil_rms) <= 0.15 * hil_rms + 3.0
    for h, p in zip(hil_peaks, sim_peaks):
        assert p == pytest.approx(h, rel=0.10)
