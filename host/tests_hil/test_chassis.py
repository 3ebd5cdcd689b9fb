"""Chassis velocity control (report §5; dwt::ControlLoop::manual_chassis) on the firmware
in simavr: `dwt drive --chassis` set-points are the chassis' (v6, w6), and the chassis
follows them. The chassis twist is computed from the logged wheel rates and alpha with the
report's eqs. 13-14, written out here: v6 = v5 cos(alpha), w6 = v5 sin(alpha) / l0."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dwt import csvlog, link, model
from simrobot import SimRobot
from test_run_real import dwt


def chassis_twist(run: dict, rows: np.ndarray) -> tuple:
    """The chassis' mean (v6, w6) over the log's rows, from its wheel rates and alpha."""
    prm = model.params()
    v5 = 0.5 * prm.r * (run["thd1_radps"][rows] + run["thd2_radps"][rows])
    alpha = run["alpha_rad"][rows]
    return (float(np.mean(v5 * np.cos(alpha))), float(np.mean(v5 * np.sin(alpha) / prm.l0)))


@pytest.mark.parametrize("v6,w6", [(0.4, 0.8), (0.3, -1.5), (0.0, 1.0)])
def test_the_chassis_follows_its_set_point(elf: Path, tmp_path: Path, v6: float,
                                           w6: float) -> None:
    path, out = tmp_path / "s.txt", tmp_path / "d.csv"
    path.write_text(f"0 {v6} {w6}\n4.0 stop\n")
    with SimRobot(elf, ["--realtime"], duration=600) as robot:
        robot.release()
        p = dwt(["drive", "--port", robot.pty, "--out", str(out), "--script", str(path),
                 "--chassis"])
        _, stderr = p.communicate(timeout=60)
    assert p.returncode == 0, stderr
    run = csvlog.read_run(out)
    # Telemetry says the set-point is the chassis' (state 3), never the carrier's (2).
    assert (run["state"] == link.STATE_CHASSIS).sum() >= 70
    assert not (run["state"] == link.STATE_MANUAL).any()
    late = (run["state"] == link.STATE_CHASSIS) & (run["t_s"] > 3.0)  # the last second
    assert late.sum() >= 15
    got_v6, got_w6 = chassis_twist(run, late)
    alpha = run["alpha_rad"][late]
    assert got_v6 == pytest.approx(v6, abs=0.03), (got_v6, got_w6)
    assert got_w6 == pytest.approx(w6, abs=0.05 * abs(w6) + 0.05), (got_v6, got_w6)
    if v6 == 0:  # spinning on its axle: the planet-carrier runs round it sideways
        assert float(np.mean(np.abs(alpha))) == pytest.approx(math.pi / 2, abs=0.05)


def test_the_joystick_drives_the_chassis_after_button_5(elf: Path) -> None:
    """chassis_button5.txt: button 5 toggles chassis driving; the stick forward and right
    then asks the chassis for v6 = 1.0 m/s x y / 127 and w6 = -5 rad/s x x / 127 (the full
    stick's 1.0 m/s and 5 rad/s, dwt/joystick_driver.h), with the stick as the firmware
    decoded it (telemetry joy_x, joy_y: after the dead zone, about 0.46 and 0.14 here)."""
    data = Path(__file__).resolve().parents[2] / "test" / "data" / "joystick"
    with SimRobot(elf, ["--joystick-descriptor", str(data / "freedom24-synthetic.hex"),
                        "--joystick-script", str(data / "chassis_button5.txt")],
                  duration=3.6) as robot:
        frames = list(robot.frames())
        robot.summary()
    prm = model.params()
    late = [f for f in frames if 2.6 <= (f.step + 1) * f.period_us * 1e-6 < 3.4]
    assert late and all(f.state == link.STATE_CHASSIS for f in late)
    v5 = np.array([0.5 * prm.r * (f.thd1 + f.thd2) for f in late])
    alpha = np.array([f.alpha for f in late])
    got_v6 = float(np.mean(v5 * np.cos(alpha)))
    got_w6 = float(np.mean(v5 * np.sin(alpha) / prm.l0))
    want_v6, want_w6 = 1.0 * late[-1].joy_y / 127, -5.0 * late[-1].joy_x / 127
    assert want_v6 > 0.3 and want_w6 < -0.5  # the script's stick got through
    assert got_v6 == pytest.approx(want_v6, rel=0.03), (got_v6, got_w6)
    assert got_w6 == pytest.approx(want_w6, rel=0.05), (got_v6, got_w6)
