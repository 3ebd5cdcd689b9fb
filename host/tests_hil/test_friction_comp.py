"""Friction compensation on the simulated robot: `dwt friction` sets c and b of both
motors and of the carrier-chassis joint, the firmware keeps them in its EEPROM (the
simulator's --eeprom file stands for the chip's over a power-off; a record of the firmware
before the joint still loads), refuses them while running or out of range, and with the
rotors' or the joint's friction compensated a run comes back to the frictionless robot's."""
from __future__ import annotations

import struct
from pathlib import Path
from typing import List, Tuple

import pytest

import simrobot
from dwt import friction, link, logger
from test_backlash import hil_run, path_rms_mm
from test_reference_inputs import _dwt

FITTED = link.FrictionRecord(0.002, 2e-6, 0.0021, 1.9e-6, 0.005, 0.02)
JOINT = ["--joint-coulomb", "0.005", "--joint-viscous", "0.02"]  # the simulator's, c then b


class Port:
    """The simulator's pty through pyserial, as `dwt friction` opens a robot's."""

    def __init__(self, sim: simrobot.SimRobot) -> None:
        self.sim = sim
        sim.release()
        self.port = logger.open_port(sim.pty)
        self.reader = link.Reader(self.port, in_waiting=lambda: self.port.in_waiting)

    def close(self) -> None:
        self.port.close()
        self.sim.reopen()


@pytest.fixture
def eeprom(tmp_path: Path) -> Path:
    return tmp_path / "eeprom.bin"


def robot(elf: Path, eeprom: Path, duration: float = 30.0) -> simrobot.SimRobot:
    return simrobot.SimRobot(elf, ["--realtime", "--eeprom", str(eeprom)], duration=duration)


def test_set_read_back_and_kept_over_a_power_off(elf: Path, eeprom: Path) -> None:
    with robot(elf, eeprom) as sim:
        p = Port(sim)
        try:
            assert friction.read(p.reader) == link.FrictionRecord(0, 0, 0, 0)  # erased
            got = friction.write(p.reader, FITTED)
        finally:
            p.close()
        sim.stop()  # the simulator writes its EEPROM to the file as it ends
    assert got == friction.as_float32(FITTED)
    raw = eeprom.read_bytes()
    assert len(raw) == 1024
    # settings.h: 'F', version 3, c1 b1 c2 b2 c_J b_J (binary32), the alpha sensor's u16
    # zero, u8 flags, u8 0 (off: all 0), CRC-16 of those 30 bytes.
    assert raw[:2] == b"F\x03"
    assert struct.unpack("<6f", raw[2:26]) == pytest.approx(FITTED.values(), rel=1e-6)
    assert raw[26:30] == bytes(4)
    assert struct.unpack("<H", raw[30:32])[0] == link.crc16(raw[:30])
    with robot(elf, eeprom) as sim:  # powered on again
        p = Port(sim)
        try:
            assert friction.read(p.reader) == friction.as_float32(FITTED)
        finally:
            p.close()


def test_joint_alone_keeps_the_motors(elf: Path, eeprom: Path) -> None:
    """`dwt friction --joint C B` changes the joint's and keeps the motors' as the robot
    holds them: the program reads the record first (friction._target; the other way
    round, --set alone, in host/tests/test_friction.py)."""
    with robot(elf, eeprom, duration=60.0) as sim:
        p = Port(sim)
        try:
            friction.write(p.reader, FITTED)
        finally:
            p.close()
        sim.release()
        r = _dwt(["friction", "--port", sim.pty, "--joint", "0.001", "0.002"])
        sim.reopen()
    assert r.returncode == 0, r.stderr
    # What it prints is what telemetry showed in force (friction.write).
    assert ("set: motor 1 c = 0.002 N m, b = 2e-06 N m s/rad; motor 2 c = 0.0021 N m, "
            "b = 1.9e-06 N m s/rad; the joint c = 0.001 N m, b = 0.002 N m s/rad") in r.stdout, \
        r.stdout


def _stored(eeprom: Path, body: bytes, crc_ok: bool = True) -> None:
    crc = link.crc16(body) ^ (0 if crc_ok else 0x0101)
    eeprom.write_bytes(body + struct.pack("<H", crc) + b"\xff" * (1024 - len(body) - 2))


def _boot_and_read(elf: Path, eeprom: Path) -> Tuple[link.FrictionRecord, List[link.Telemetry]]:
    """What a robot booted with this EEPROM compensates, and 5 frames after that."""
    with robot(elf, eeprom) as sim:
        p = Port(sim)
        try:
            got = friction.read(p.reader)
        finally:
            p.close()
        return got, sim.next_frames(5)


def test_a_record_of_the_firmware_before_the_joint_still_loads(elf: Path, eeprom: Path) -> None:
    """Version 1 (settings.h): the motors' 16 bytes, no joint. Flashing the new firmware
    keeps what the robot had; the joint is uncompensated."""
    _stored(eeprom, b"F\x01" + struct.pack("<4f", 0.002, 2e-6, 0.0021, 1.9e-6))
    got, _ = _boot_and_read(elf, eeprom)
    assert got == friction.as_float32(link.FrictionRecord(0.002, 2e-6, 0.0021, 1.9e-6))


def test_a_record_of_the_firmware_before_the_alpha_sensor_still_loads(elf: Path,
                                                                     eeprom: Path) -> None:
    """Version 2 (settings.h): the 24-byte friction record, no alpha sensor. Flashing the
    new firmware keeps the motors' and the joint's; the sensor is off."""
    _stored(eeprom, b"F\x02" + struct.pack("<6f", *FITTED.values()))
    got, frames = _boot_and_read(elf, eeprom)
    assert got == friction.as_float32(FITTED)
    assert all(t.alpha_sensor == 0 for t in frames)  # status 0: off


@pytest.mark.parametrize("case", ["bad-crc", "out-of-range", "joint-out-of-range",
                                  "other-version"])
def test_a_damaged_or_foreign_record_boots_uncompensated(elf: Path, eeprom: Path,
                                                         case: str) -> None:
    """A write cut by a power-off (bad CRC), values the firmware would refuse (a record of
    another build), another layout version: no compensation rather than a wrong one."""
    values = struct.pack("<6f", 0.002, 2e-6, 0.002, 2e-6, 0.005, 0.02)
    if case == "bad-crc":
        _stored(eeprom, b"F\x02" + values, crc_ok=False)
    elif case == "out-of-range":
        _stored(eeprom, b"F\x02" + struct.pack("<6f", 0.002, 2e-6, 0.02, 2e-6, 0, 0))
    elif case == "joint-out-of-range":  # c_J = 0.1 N m is the excluded bound
        _stored(eeprom, b"F\x02" + struct.pack("<6f", 0.002, 2e-6, 0.002, 2e-6, 0.1, 0))
    else:  # a later version than this firmware's 3
        _stored(eeprom, b"F\x04" + values + bytes(4))
    with robot(elf, eeprom) as sim:
        p = Port(sim)
        try:
            assert friction.read(p.reader) == link.FrictionRecord(0, 0, 0, 0)
        finally:
            p.close()



def test_refused_while_running_and_out_of_range_counted_and_nothing_changes(
        elf: Path, eeprom: Path) -> None:
    with robot(elf, eeprom) as sim:
        first = sim.next_frames(1)[0]
        # Out of range (c = 5 mN m is the excluded bound; the joint's is 0.1 N m), a
        # negative b, a wrong length, a "motor" 4: refused by the robot's frame checks,
        # counted.
        for payload in (link.friction_command(1, 0.005, 0.0),
                        link.friction_command(2, 0.001, -1e-7),
                        link.friction_command(1, 0.001, 0.0)[:-1],
                        link.friction_command(4, 0.001, 0.0),
                        link.friction_command(link.JOINT_FRICTION, 0.1, 0.0)):
            sim.send(payload)
        frames = sim.next_frames(200)
        assert (frames[-1].rx_rejects - first.rx_rejects) & 0xFF == 5
        pages = link.FrictionPages()
        for t in frames:
            pages.feed(t)
        assert pages.record == link.FrictionRecord(0, 0, 0, 0)
        # Running: a Start, then friction.write must refuse without sending anything the
        # robot would take.
        sim.send(link.start_command(4, 0, 10.0))  # circle, paper law
        running = next(t for t in sim.frames(30) if t.state == link.STATE_TRAJECTORY)
        p = Port(sim)
        try:
            with pytest.raises(friction.FrictionError, match="running"):
                friction.write(p.reader, FITTED)
        finally:
            p.close()
        # Sent raw while running: refused by the robot's frame checks (not idle), counted.
        sim.send(link.friction_command(1, 0.001, 0.0))
        after = sim.next_frames(200)
        assert after[-1].rx_rejects != running.rx_rejects
        pages = link.FrictionPages()
        for t in after:
            pages.feed(t)
        assert pages.record == link.FrictionRecord(0, 0, 0, 0)


def test_compensating_the_rotors_friction_gives_the_frictionless_path_back(
        elf: Path, tmp_path: Path, eeprom: Path) -> None:
    """The simulated rotors lose c tanh(phid) + b phid (sim/motor.cpp); the firmware, told
    the same c and b, asks for them on top of the law's torque. The oracle is the robot
    without friction: the compensated run comes within 10 % (+ 1 mm) of its path error,
    while the uncompensated one is several times worse."""
    c, b = 0.002, 2e-6
    with robot(elf, eeprom) as sim:
        p = Port(sim)
        try:
            friction.write(p.reader, link.FrictionRecord(c, b, c, b))
        finally:
            p.close()
        sim.stop()
    lossy = ["--motor-coulomb", f"{c:g}", "--motor-viscous", f"{b:g}"]
    rms = {}
    for name, extra in (("frictionless", []), ("uncompensated", lossy),
                        ("compensated", lossy + ["--eeprom", str(eeprom)])):
        (tmp_path / name).mkdir()
        r, _, run, _ = hil_run(elf, tmp_path / name, "circle", None, extra=extra)
        rms[name] = path_rms_mm(r.stdout + r.stderr)
    print("circle, paper law, path error RMS [mm]:", rms)
    assert rms["compensated"] <= 1.1 * rms["frictionless"] + 1.0
    assert rms["uncompensated"] >= 3 * rms["compensated"]


def test_compensating_the_joints_friction_gives_the_frictionless_path_back(
        elf: Path, tmp_path: Path, eeprom: Path) -> None:
    """The simulated robot's alpha joint loses b alphadot + c tanh(alphadot / 0.01 rad/s)
    (dynamics.h); the firmware, told the same c and b, adds their wheel torques at the
    desired rates. Parking swings alpha most; under computed torque the robot's alphadot
    stays near the desired one. The oracle is the robot without that friction: the
    compensated run comes within 10 % (+ 2 mm: the ramp and tanh differ where alphadot
    turns) of its path error, and the friction's own cost shrinks at least five-fold."""
    with robot(elf, eeprom) as sim:
        p = Port(sim)
        try:
            friction.write(p.reader, link.FrictionRecord(0, 0, 0, 0, 0.005, 0.02))
        finally:
            p.close()
        sim.stop()
    rms = {}
    for name, extra in (("frictionless", []), ("uncompensated", JOINT),
                        ("compensated", JOINT + ["--eeprom", str(eeprom)])):
        (tmp_path / name).mkdir()
        r, _, run, _ = hil_run(elf, tmp_path / name, "parking", None, extra=extra,
                               controller="computed-torque")
        rms[name] = path_rms_mm(r.stdout + r.stderr)
    print("parking, computed torque, path error RMS [mm]:", rms)
    assert rms["compensated"] <= 1.1 * rms["frictionless"] + 2.0
    cost = rms["uncompensated"] - rms["frictionless"]
    assert abs(rms["compensated"] - rms["frictionless"]) <= cost / 5
