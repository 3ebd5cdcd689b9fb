"""The firmware's AS5047P driver (firmware/as5047.cpp) against the simulated sensor on the
shared SPI bus (sim/as5047p.cpp, sim/spi_bus.cpp): the frames it clocks, as the chip
counts them (the summary's alpha_sensor), and the reading telemetry carries."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

from dwt import link, model

import simrobot

DATA = simrobot.REPO / "test" / "data" / "joystick"


def _run(elf: Path, args: Sequence[str], duration: float, zero: int, reversed: bool = False,
         trajectory: str = "") -> Tuple[List[link.Telemetry], Dict]:
    """Telemetry and the summary. The AlphaSensor command goes with every frame (the robot
    is idle) until one shows the sensor configured; then, given a trajectory, Stop and
    Start until the run is on."""
    frames: List[link.Telemetry] = []
    with simrobot.SimRobot(elf, list(args), duration=duration) as s:
        configured = started = False
        for t in s.frames():
            frames.append(t)
            configured = configured or t.alpha_status != link.ALPHA_OFF
            if not configured:
                s.send(link.alpha_sensor_command(True, reversed, zero))
            elif trajectory and not started:
                started = t.state != 0
                if not started:
                    s.send(link.stop_command())
                    s.send(link.start_command(model.TRAJECTORIES[trajectory], 0, 10.0))
        summ = s.summary()
    return frames, summ


def _clean(a: Dict) -> None:
    assert a["fitted"], a
    assert a["frames"] > 0 and a["frames"] == 4 * a["angle_reads"], a  # four a step
    for k in ("mode_errors", "parity_errors", "framing_errors", "invalid_commands",
              "bus_conflicts"):
        assert a[k] == 0, (k, a)


def test_the_firmware_reads_the_sensor_at_rest(elf: Path) -> None:
    """At rest alpha is 0: the sensor reads ZERO, which telemetry carries with status ok."""
    frames, summ = _run(elf, ["--no-usb-chip", "--alpha-sensor", "12345"], 2.0, 12345)
    _clean(summ["alpha_sensor"])
    assert summ["plant"]["alpha"] == 0
    ok = [t for t in frames if t.alpha_status == link.ALPHA_OK]
    assert len(ok) >= 20 and all(t.alpha_angle == 12345 and t.alpha == 0 for t in ok)
    assert frames[-1].alpha_status == link.ALPHA_OK


def test_the_firmware_takes_alpha_from_a_reversed_sensor_over_a_turn(elf: Path) -> None:
    """The rotation turns alpha by more than a turn: the last reading is the formula's of
    the plant's alpha, and the firmware's alpha the true one within a count."""
    zero = 9000
    frames, summ = _run(elf, ["--no-usb-chip", "--alpha-sensor", str(zero),
                              "--alpha-sensor-reversed"], 6.0, zero, reversed=True,
                        trajectory="rotation")
    _clean(summ["alpha_sensor"])
    alpha = summ["plant"]["alpha"]
    assert alpha > 2 * math.pi  # a turn and more
    last = frames[-1]
    assert last.alpha_status == link.ALPHA_OK
    assert last.alpha_angle == math.floor(zero - alpha * 16384 / (2 * math.pi)) % 16384
    assert abs(last.alpha - alpha) <= 2 * math.pi / 16384 + 1e-6


def test_a_lost_magnet_is_an_error_from_then_on(elf: Path) -> None:
    frames, summ = _run(elf, ["--no-usb-chip", "--alpha-sensor", "100",
                              "--alpha-sensor-fail-at", "1.0"], 2.0, 100)
    _clean(summ["alpha_sensor"])  # DIAAGC says it; the frames stay sound
    statuses = [t.alpha_status for t in frames]
    first_error = statuses.index(link.ALPHA_ERROR)
    assert link.ALPHA_OK in statuses[:first_error]
    assert set(statuses[first_error:]) == {link.ALPHA_ERROR}
    assert all(t.alpha_angle == 0 for t in frames[first_error:])


def test_no_sensor_fitted_reads_as_an_error(elf: Path) -> None:
    frames, summ = _run(elf, ["--no-usb-chip"], 1.5, 0)
    assert not summ["alpha_sensor"]["fitted"] and summ["alpha_sensor"]["frames"] == 0
    assert frames[-1].alpha_status == link.ALPHA_ERROR  # MISO 0: DIAAGC's LF missing


def test_the_sensor_and_the_usb_chip_share_the_bus_without_a_conflict(elf: Path) -> None:
    """A joystick enumerated and reporting while the step reads the sensor: never both
    chip selects low, every frame in mode 1 and whole, no reset."""
    frames, summ = _run(elf, ["--alpha-sensor", "5000", "--joystick-descriptor",
                              str(DATA / "freedom24-synthetic.hex"), "--joystick-script",
                              str(DATA / "neutral.txt")], 3.0, 5000)
    _clean(summ["alpha_sensor"])
    assert summ["usb"]["enumerated"] and summ["usb"]["reports_delivered"] > 0, summ["usb"]
    assert summ["resets"] == 0
    assert sum(t.alpha_status == link.ALPHA_OK and t.alpha_angle == 5000 for t in frames) >= 30
