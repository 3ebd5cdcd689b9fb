"""The firmware on a robot that is not the one it was compiled for (report §5: is the
configuration-dependent control fit for small changes in the geometric or inertial
parameters?): the simulator's --plant-wheel-radius and --plant-inertia-scale change the
simulated robot, while the firmware keeps params.h. Expected figures from the kinematics,
not from the simulator."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Tuple

import pytest

from dwt import model

from test_backlash import MONITOR_BITS, hil_run, path_rms_mm
from test_reference_inputs import loop_deviation, trace_offset

R_FIRMWARE = 0.040  # params.h


def test_a_wheel_larger_than_the_firmware_assumes_goes_farther_than_it_thinks(
        elf: Path, tmp_path: Path) -> None:
    """The firmware dead-reckons with r = 40 mm from the encoder counts: on 42 mm wheels
    the robot goes 42/40 of the distance the firmware believes (straight ahead, from
    Fig. 22: along +y). With the right wheels the two agree: the test's control."""
    (tmp_path / "right").mkdir()
    (tmp_path / "big").mkdir()
    _, right, run_right, _ = hil_run(elf, tmp_path / "right", "straight", None)
    _, big, run_big, _ = hil_run(elf, tmp_path / "big", "straight", None,
                                 extra=["--plant-wheel-radius", "0.042"])
    assert big["plant"]["wheel_radius_m"] == pytest.approx(0.042)
    assert right["plant"]["wheel_radius_m"] == pytest.approx(R_FIRMWARE)
    for summary, run, ratio in ((right, run_right, 1.0), (big, run_big, 0.042 / R_FIRMWARE)):
        believed, true = float(run["y5_m"][-1]), summary["plant"]["y5"]
        print(f"r ratio {ratio:.3f}: the firmware believes y5 = {believed:.4f} m, the "
              f"robot is at {true:.4f} m (ratio {true / believed:.4f})")
        assert believed == pytest.approx(2.0, abs=0.05)  # it tracked its own reference
        assert true / believed == pytest.approx(ratio, abs=0.003)


def _other_robot(elf: Path, tmp_path: Path, kind: str, extra: List[str]
                 ) -> Tuple[float, float, Dict, Dict]:
    """`kind` on the robot params.h describes and on one changed by `extra`: both runs'
    path error RMS [mm] and summaries. The changed one must run to its end without a
    feedback-monitor bit and end at rest (the Hold phase ran until the wheels stood
    still), within twice the other's path error (+ 10 mm): changed, not unstable."""
    (tmp_path / "as-compiled").mkdir()
    r0, s0, _, _ = hil_run(elf, tmp_path / "as-compiled", kind, None)
    r1, s1, run1, _ = hil_run(elf, tmp_path, kind, None, extra=extra)
    rms0, rms1 = path_rms_mm(r0.stdout + r0.stderr), path_rms_mm(r1.stdout + r1.stderr)
    print(f"{kind}: path error RMS {rms0:.2f} mm as compiled, {rms1:.2f} mm with {extra}")
    tripped = [int(f) & MONITOR_BITS for f in run1["faults"] if int(f) & MONITOR_BITS]
    assert not tripped, f"the feedback monitor tripped: faults {tripped[0]:#x}"
    assert rms1 <= 2 * rms0 + 10.0
    assert abs(s1["plant"]["thd1"]) < 0.2 and abs(s1["plant"]["thd2"]) < 0.2
    return rms0, rms1, s0, s1


@pytest.mark.parametrize("kind", ["step", "circle", "parking"])
def test_the_loop_carries_half_again_the_inertia(elf: Path, tmp_path: Path,
                                                 kind: str) -> None:
    """A payload that adds half the robot's inertia: each input still runs to its end,
    the feedback monitor does not mistake the slower start for a silent encoder, and the
    planet-carrier path error stays within twice the tuned robot's (+ 10 mm): the loop's
    pole moves from rho to rho / 1.5 (host/tests/test_sim_mismatch.py), it does not
    go unstable."""
    _, _, _, s1 = _other_robot(elf, tmp_path, kind, ["--plant-inertia-scale", "1.5"])
    assert s1["plant"]["inertia_scale"] == 1.5


@pytest.mark.parametrize("kind", ["circle", "parking"])
def test_the_loop_drives_a_robot_whose_motors_act_by_virtual_work(
        elf: Path, tmp_path: Path, kind: str) -> None:
    """The controller maps wheel torques to the motors by eqs. 91-92; a robot whose gear
    trains obey the energy balance (--plant-torque-map virtual-work: M(alpha)^T, lib/dwt
    wheel_torques_virtual_work, test_model) gives a turn 1 - 2 r/l5 = 0.6 of the torque
    asked. The loop must still run each input to its end without tripping the feedback
    monitor, within twice the path error of the robot it assumes (+ 10 mm): the turning
    mode's gain drops to 0.6 of rho's, the loop does not go unstable."""
    rms0, rms1, s0, s1 = _other_robot(elf, tmp_path, kind,
                                      ["--plant-torque-map", "virtual-work"])
    assert s0["plant"]["torque_map"] == "report" and s1["plant"]["torque_map"] == "virtual-work"
    assert rms1 != rms0  # the plant took the option


def test_the_virtual_work_robot_in_simavr_is_dwt_sims(elf: Path, tmp_path: Path) -> None:
    """The two simulated robots take the option alike: the firmware in simavr on
    --plant-torque-map virtual-work (sim/plant.cpp) moves as `dwt sim --loop firmware
    --plant-torque-map virtual-work` (the native loop on the MotorRig) says, within the
    bounds test_reference_inputs holds the two to on the robot of eqs. 91-92; and that
    deviation is well below the difference the map makes (18.6 mm of path error RMS on the
    circle when this was written)."""
    _, _, run, tr = hil_run(elf, tmp_path, "circle", None, trace_hz=1000,
                            extra=["--plant-torque-map", "virtual-work"])
    T = model.trajectory_duration("circle")
    off = trace_offset(run, tr, T)
    path, head, rate = loop_deviation("circle", tmp_path, tr, off, T,
                                      ["--plant-torque-map", "virtual-work"])
    length = 2 * math.pi * 0.5  # B.4: a circle of 0.5 m radius
    print(f"virtual-work circle against dwt sim --loop firmware: path {path*1e3:.1f} mm, "
          f"heading {head:.4f} rad, wheel rate {rate:.3f} rad/s")
    assert path <= 0.002 + 0.003 * length
    assert head <= 0.02
    assert rate <= 1.0
    # Against the other map the same comparison fails: the option is what moves it.
    other, _, _ = loop_deviation("circle", tmp_path, tr, off, T)
    assert other > 3 * (0.002 + 0.003 * length), other
