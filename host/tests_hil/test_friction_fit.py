"""`dwt fit`'s friction fit on the simulated robot: the simulator's rotor friction
(--motor-coulomb C --motor-viscous B: rotor torque K_tau i - B phid - C tanh(phid / 1 rad/s),
sim/motor.cpp) is what the fit has to find from the firmware's logs, and none where there
is none. Three runs at 10 ms, shared by the tests (module fixture)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import pytest

import simrobot
from dwt import friction
from test_backlash import path_rms_mm
from test_friction_comp import Port
from test_reference_inputs import _dwt

C_SIM, B_SIM = 0.002, 2e-6        # [N m], [N m s/rad] at the rotor
FRICTION = ["--motor-coulomb", f"{C_SIM:g}", "--motor-viscous", f"{B_SIM:g}"]

# Tolerances. The simulated robot runs the model the fit uses (I(alpha), C, eqs. 91-92, an
# ideal gearhead), so what is left are the log's limits: the encoder's 1.2 rad/s steps per
# period differenced into accelerations (the residual, ~3e-4 N m per row, averages down to
# the standard errors: ~1e-5 N m for c, ~5e-8 for b over ~900 rows), the current read in
# whole mA after a 4.9 mA ADC step (+-2.4 mA x K = 5e-5 N m per row, zero mean once the
# truncation is added back), motor 2's reading ~0.2 period after t_j (an acceleration error
# of the order of the change over 2 ms) and K_tau from the electrical fit (~0.1 %). Each
# is well below 1 % of c, and the tanh smoothing costs nothing above 10 rad/s: c within 5 %
# (the brief's 20 % would also pass a fit that missed the half voltage step across t_j).
# b within 3 standard errors. Without friction both within 3 standard errors of 0.
C_TOL, SE_BAND = 0.05, 3.0


def _fit(logs: List[Path], out: Path) -> List[Dict[str, float]]:
    r = _dwt(["fit", *map(str, logs), "--json", str(out)])
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    return json.loads(out.read_text())["friction"]


def _hil(elf: Path, kind: str, out: Path, extra: List[str],
         controller: Optional[str] = None) -> float:
    """`dwt hil` at 10 ms (under `controller`, default the paper law); returns its path
    error RMS [mm]."""
    law = ["--controller", controller] if controller else []
    r = _dwt(["hil", "--trajectory", kind, *law, "--period-ms", "10", "--out", str(out),
              "--elf", str(elf), "--simulator", str(simrobot.SIM),
              *[f"--sim-arg={a}" for a in extra]])
    assert r.returncode == 0, r.stderr[-2000:]
    return path_rms_mm(r.stdout + r.stderr)


@pytest.fixture(scope="module")
def runs(elf: Path, tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Tuple[Path, float]]:
    """The logs, and their path error RMS [mm]."""
    kinds = {"circle-friction": ("circle", FRICTION), "parking-friction": ("parking", FRICTION),
             "circle-none": ("circle", [])}
    out: Dict[str, Tuple[Path, float]] = {}
    for name, (kind, extra) in kinds.items():
        log = tmp_path_factory.mktemp(name) / f"{kind}.csv"
        out[name] = (log, _hil(elf, kind, log, extra))
    return out


@pytest.fixture(scope="module")
def fit_files(runs: Dict[str, Tuple[Path, float]],
              tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Path]:
    tmp = tmp_path_factory.mktemp("fits")
    logs = {"friction": ["circle-friction", "parking-friction"], "circle": ["circle-friction"],
            "none": ["circle-none"]}
    files = {}
    for name, which in logs.items():
        files[name] = tmp / f"{name}.json"
        _fit([runs[w][0] for w in which], files[name])
    return files


@pytest.fixture(scope="module")
def fits(fit_files: Dict[str, Path]) -> Dict[str, List[Dict]]:
    return {name: json.loads(f.read_text())["friction"] for name, f in fit_files.items()}


@pytest.mark.parametrize("which", ["friction", "circle"])
def test_fit_finds_the_simulated_friction(fits: Dict[str, List[Dict]], which: str) -> None:
    for f in fits[which]:
        assert f["refused"] is None, f
        assert f["coulomb"] == pytest.approx(C_SIM, rel=C_TOL), f
        assert abs(f["viscous"] - B_SIM) < SE_BAND * f["se_viscous"], f
        assert f["se_coulomb"] < 0.02 * C_SIM and f["se_viscous"] < 0.1 * B_SIM, f


def test_fit_finds_none_without_friction(fits: Dict[str, List[Dict]]) -> None:
    for f in fits["none"]:
        assert f["refused"] is None, f
        assert abs(f["coulomb"]) < SE_BAND * f["se_coulomb"], f
        assert abs(f["viscous"]) < SE_BAND * f["se_viscous"], f
        assert f["se_coulomb"] < 0.02 * C_SIM, f       # 0 with errors small enough to mean it


def test_the_fitted_friction_compensated_gives_the_frictionless_path_back(
        elf: Path, runs: Dict[str, Tuple[Path, float]], fit_files: Dict[str, Path],
        tmp_path: Path) -> None:
    """The whole workflow of a new robot: logs of the uncompensated robot, `dwt fit --json`,
    `dwt friction --from-fit` (into the simulated robot's EEPROM), then the circle again.
    With what the fit found, the path error comes within 15 % (+ 2 mm) of the frictionless
    robot's; uncompensated it is several times that."""
    eeprom = tmp_path / "eeprom.bin"
    with simrobot.SimRobot(elf, ["--realtime", "--eeprom", str(eeprom)], duration=30) as sim:
        sim.release()
        r = _dwt(["friction", "--port", sim.pty, "--from-fit", str(fit_files["friction"])])
        assert r.returncode == 0, r.stderr
        print(r.stdout)
        sim.reopen()
        p = Port(sim)
        try:
            held = friction.read(p.reader)
        finally:
            p.close()
        sim.stop()
    assert held == friction.as_float32(friction.from_fit_json(fit_files["friction"]))
    assert held.coulomb1 == pytest.approx(C_SIM, rel=C_TOL)
    compensated = _hil(elf, "circle", tmp_path / "circle.csv", FRICTION + ["--eeprom", str(eeprom)])
    frictionless, uncompensated = runs["circle-none"][1], runs["circle-friction"][1]
    print(f"circle at 10 ms, path error RMS: frictionless {frictionless:.2f} mm, "
          f"uncompensated {uncompensated:.2f} mm, fitted compensation {compensated:.2f} mm")
    assert compensated <= 1.15 * frictionless + 2.0
    assert uncompensated >= 3 * compensated


def test_the_fit_by_virtual_work_finds_the_friction_of_a_virtual_work_robot(
        elf: Path, tmp_path: Path) -> None:
    """A robot whose motors act by virtual work (--plant-torque-map virtual-work): `dwt fit
    --torque-map virtual-work` puts the motion's torques on its motors as it does, and
    finds the simulated c and b within the tolerances above (docs/design.md, "The report's
    torque map", has both maps' fits side by side)."""
    logs = []
    for kind in ("circle", "parking"):
        logs.append(tmp_path / f"{kind}.csv")
        _hil(elf, kind, logs[-1], FRICTION + ["--plant-torque-map", "virtual-work"])
    out = tmp_path / "fit.json"
    r = _dwt(["fit", *map(str, logs), "--torque-map", "virtual-work", "--json", str(out)])
    assert r.returncode == 0, r.stderr
    assert "by virtual work (--torque-map), not eqs. 91-92" in r.stdout
    data = json.loads(out.read_text())
    assert data["torque_map"] == "virtual-work"
    for f in data["friction"]:
        assert f["refused"] is None, f
        assert f["coulomb"] == pytest.approx(C_SIM, rel=C_TOL), f
        assert abs(f["viscous"] - B_SIM) < SE_BAND * f["se_viscous"], f
    # The robot's own map fits closer than eqs. 91-92 do on the same logs: the turns'
    # torques put on the wrong motors by 91-92 end up in c and b.
    report = _fit(logs, tmp_path / "report.json")
    for own, other in zip(data["friction"], report):
        assert abs(own["coulomb"] - C_SIM) < abs(other["coulomb"] - C_SIM), (own, other)
        assert abs(own["viscous"] - B_SIM) < abs(other["viscous"] - B_SIM), (own, other)
