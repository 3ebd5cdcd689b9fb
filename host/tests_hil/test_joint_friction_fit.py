"""`dwt fit`'s joint fit on the simulated robot: the simulator's friction at the carrier-
chassis joint (--joint-viscous B_J --joint-coulomb C_J: tau_J = -(B_J alphadot + C_J
tanh(alphadot / 0.01 rad/s)), dynamics.cpp) with the rotors' (--motor-coulomb C
--motor-viscous B) is what the fit has to find from the firmware's logs, and no joint
friction where there is none. Three runs at 10 ms, shared by the tests (module fixture):
circle and parking with both frictions, parking with the rotors' alone."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List

import pytest

from test_friction_fit import B_SIM, C_SIM, C_TOL, FRICTION, SE_BAND, _hil
from test_reference_inputs import _dwt

CJ_SIM, BJ_SIM = 0.005, 0.02      # [N m], [N m s/rad] at the joint
JOINT = ["--joint-viscous", f"{BJ_SIM:g}", "--joint-coulomb", f"{CJ_SIM:g}"]

# Tolerances. The simulated robot runs the model the fit uses, so what is left are the
# log's limits, as in test_friction_fit: the encoder's steps differenced into
# accelerations (~3e-4 N m per row), the current's ADC steps, motor 2's late reading. They
# reach the joint's unknowns through its small share of each rotor's torque (g ~ 0.01: the
# joint's 5e-3 N m Coulomb is 5e-5 N m on a rotor, a sixth of a row's residual), so that
# the standard errors are ~10 % of the simulator's values, not test_friction_fit's 1 %:
# c_J and b_J within SE_BAND (3) standard errors of the simulator's; and those errors below
# a quarter of the values (a fit that found none would then be 4 of them off: the test
# means something). The motors' joint-aware values as test_friction_fit demands of the
# motors' own. Without the joint's friction both within SE_BAND standard errors of 0, the
# errors again below a quarter of the simulator's values. Known: b_J comes high by 6-17 %
# (1-2.2 standard errors; fit.py's docstring), so that the band is what holds it, with
# a run-to-run spread of ~0.2 standard errors (the circle's timing varies a little).
SE_MAX = 0.25


def _fit(logs: List[Path], out: Path) -> Dict:
    r = _dwt(["fit", *map(str, logs), "--json", str(out)])
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def fits(elf: Path, tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Dict]:
    """`dwt fit --json` of: both runs with joint friction ("joint"), the circle alone
    ("circle"), the parking run without ("none")."""
    tmp = tmp_path_factory.mktemp("joint-fit")
    runs = {"circle": ("circle", FRICTION + JOINT), "parking": ("parking", FRICTION + JOINT),
            "parking-none": ("parking", FRICTION)}
    logs: Dict[str, Path] = {}
    for name, (kind, extra) in runs.items():
        logs[name] = tmp / f"{name}.csv"
        _hil(elf, kind, logs[name], extra)
    which = {"joint": ["circle", "parking"], "circle": ["circle"], "none": ["parking-none"]}
    return {name: _fit([logs[w] for w in ws], tmp / f"{name}.json") for name, ws in which.items()}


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
