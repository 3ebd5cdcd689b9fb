"""`dwt fit`'s joint fit on the simulated robot: the simulator's friction at the carrier-
chassis joint (--joint-viscous B_J --joint-coulomb C_J: tau_J = -(B_J alphadot + C_J
tanh(alphadot / 0.01 rad/s)), dynamics.cpp) with the rotors' (--motor-coulomb C
--motor-viscous B) is what the fit has to find from the firmware's logs, and no joint
friction where there is none. Three runs at 10 ms, shared by the tests (module fixture):
circle and parking with both frictions, parking with the rotors' alone."""
from __future__ import annotations

import json
import struct
import time
from pathlib import Path
from typing import Dict, List

import pytest

import simrobot
from dwt import link

from test_friction_fit import B_SIM, C_SIM, C_TOL, FRICTION, SE_BAND, _hil
from test_reference_inputs import _dwt

CJ_SIM, BJ_SIM = 0.005, 0.02      # [N m], [N m s/rad] at the joint
JOINT = ["--joint-viscous", f"{BJ_SIM:g}", "--joint-coulomb", f"{CJ_SIM:g}"]

# Tolerances. The simulated robot runs the model the fit uses, so what is left are the
# log's limits, as in test_friction_fit: the encoder's steps differenced into
# accelerations (~3e-4 N m per row), the current's ADC steps. They reach the joint's
# unknowns through its small share of each rotor's torque (g ~ 0.01: the joint's 5e-3 N m
# Coulomb is 5e-5 N m on a rotor, a sixth of a row's residual), so that the standard
# errors are ~10 % of the simulator's values, not test_friction_fit's 1 %: c_J and b_J
# within SE_BAND (3) standard errors of the simulator's; and those errors below a quarter
# of the values (a fit that found none would then be 4 of them off: the test means
# something). The motors' joint-aware values as test_friction_fit demands of the motors'
# own. Without the joint's friction both within SE_BAND standard errors of 0, the errors
# again below a quarter of the simulator's values.
SE_MAX = 0.25
# When the simulated firmware's currents are sampled (sim/adc_hold.h, fit.py's docstring:
# motor 1 at the previous step's second ADC poll, motor 2 at t_j) is what `dwt fit` now
# derives from the log's step_cycles by default (fit.firmware_timings): no --timing.
# (When the simulator converted at the ADCL read, motor 2 ~0.22 period late, this test had
# to tell the fit so: without it b_J came 10 % high on average.)


def _fit(logs: List[Path], out: Path) -> None:
    r = _dwt(["fit", *map(str, logs), "--json", str(out)])
    assert r.returncode == 0, r.stderr
    print(r.stdout)


@pytest.fixture(scope="module")
def fit_files(elf: Path, tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Path]:
    """`dwt fit --json` files of: both runs with joint friction ("joint"), the circle alone
    ("circle"), the parking run without ("none")."""
    tmp = tmp_path_factory.mktemp("joint-fit")
    runs = {"circle": ("circle", FRICTION + JOINT), "parking": ("parking", FRICTION + JOINT),
            "parking-none": ("parking", FRICTION)}
    logs: Dict[str, Path] = {}
    for name, (kind, extra) in runs.items():
        logs[name] = tmp / f"{name}.csv"
        _hil(elf, kind, logs[name], extra)
    which = {"joint": ["circle", "parking"], "circle": ["circle"], "none": ["parking-none"]}
    files = {}
    for name, ws in which.items():
        files[name] = tmp / f"{name}.json"
        _fit([logs[w] for w in ws], files[name])
    return files


@pytest.fixture(scope="module")
def fits(fit_files: Dict[str, Path]) -> Dict[str, Dict]:
    return {name: json.loads(f.read_text()) for name, f in fit_files.items()}


def test_fit_finds_the_joint_friction(fits: Dict[str, Dict]) -> None:
    j = fits["joint"]["joint_friction"]
    assert j["refused"] is None, j
    for value, se, sim in ((j["coulomb"], j["se_coulomb"], CJ_SIM),
                           (j["viscous"], j["se_viscous"], BJ_SIM)):
        assert abs(value - sim) < SE_BAND * se, j
        assert 0 < se < SE_MAX * sim, j


def test_the_joint_aware_motor_values(fits: Dict[str, Dict]) -> None:
    motors = fits["joint"]["joint_friction"]["motors"]
    assert [m["motor"] for m in motors] == [1, 2]
    for m in motors:
        assert m["refused"] is None, m
        assert m["coulomb"] == pytest.approx(C_SIM, rel=C_TOL), m
        assert abs(m["viscous"] - B_SIM) < SE_BAND * m["se_viscous"], m
        assert m["se_coulomb"] < 0.02 * C_SIM and m["se_viscous"] < 0.1 * B_SIM, m


def test_fit_finds_no_joint_friction_without(fits: Dict[str, Dict]) -> None:
    j = fits["none"]["joint_friction"]
    assert j["refused"] is None, j
    assert abs(j["coulomb"]) < SE_BAND * j["se_coulomb"], j
    assert abs(j["viscous"]) < SE_BAND * j["se_viscous"], j
    assert j["se_coulomb"] < SE_MAX * CJ_SIM and j["se_viscous"] < SE_MAX * BJ_SIM, j


def test_a_circle_alone_is_refused(fits: Dict[str, Dict]) -> None:
    """On a circle alpha settles while the speeds hardly change: the joint's columns are
    nearly the motors' (fit_joint.MIN_SEPARATION), and the refusal names the run to log."""
    j = fits["circle"]["joint_friction"]
    assert j["coulomb"] is None and j["refused"] is not None, j
    assert "cannot be told from the motors'" in j["refused"] and "parking" in j["refused"]
    assert all(f["refused"] is None for f in fits["circle"]["friction"])   # the motors' own


def _stored_from_fit(elf: Path, fit: Path, eeprom: Path, motors_only: bool = False) -> None:
    """`dwt friction --from-fit` into a simulated robot's EEPROM file (motors_only: the
    motor-only fit's values, the joint none: what the robot would get without the joint
    fit)."""
    with simrobot.SimRobot(elf, ["--realtime", "--eeprom", str(eeprom)], duration=40) as sim:
        sim.release()
        if motors_only:
            f = {m["motor"]: m for m in json.loads(fit.read_text())["friction"]}
            values = [f"{max(0.0, f[m][k]):.6g}" for m in (1, 2) for k in ("coulomb", "viscous")]
            args = ["--set", *values, "--joint", "0", "0"]
        else:
            args = ["--from-fit", str(fit)]
        r = _dwt(["friction", "--port", sim.pty, *args])
        assert r.returncode == 0, r.stderr
        print(r.stdout)
        # The robot writes the record to its EEPROM a byte per ~3.4 ms after taking it (32
        # bytes: ~0.11 s, settings.h); a power-off before that keeps the old one.
        time.sleep(0.5)
        sim.reopen()
        sim.stop()
    raw = eeprom.read_bytes()
    assert raw[:2] == b"F\x03" and struct.unpack("<H", raw[30:32])[0] == link.crc16(raw[:30])


def test_the_fitted_joint_friction_compensated_gives_the_frictionless_path_back(
        elf: Path, fit_files: Dict[str, Path], tmp_path: Path) -> None:
    """The workflow of a new robot with both frictions: logs, `dwt fit --json`, `dwt friction
    --from-fit` (the joint fit's motor values and the joint's), then parking under computed
    torque (where alpha swings most and the robot follows the desired rates closely, so the
    joint's compensation can act: docs/design.md). The oracle is the robot without
    friction: within 15 % (+ 2 mm, as for the motors' workflow) of its path error. And the
    joint's part counts: compensating only the motors, with the motor-only fit's values
    (which took some of the joint's friction as the motors'), stays at least twice as far
    from it."""
    rms: Dict[str, float] = {}
    for name, extra in (("frictionless", []), ("uncompensated", FRICTION + JOINT)):
        rms[name] = _hil(elf, "parking", tmp_path / f"{name}.csv", extra, "computed-torque")
    for name, motors_only in (("joint fit", False), ("motor-only fit", True)):
        eeprom = tmp_path / f"{name}.bin"
        _stored_from_fit(elf, fit_files["joint"], eeprom, motors_only)
        rms[name] = _hil(elf, "parking", tmp_path / f"{name}.csv",
                         FRICTION + JOINT + ["--eeprom", str(eeprom)], "computed-torque")
    print("parking, computed torque, 10 ms, path error RMS [mm]:", rms)
    assert rms["joint fit"] <= 1.15 * rms["frictionless"] + 2.0
    assert (abs(rms["motor-only fit"] - rms["frictionless"]) >=
            2 * abs(rms["joint fit"] - rms["frictionless"]))
