"""`dwt fit`'s friction fit on the simulated robot: the simulator's rotor friction
(--motor-coulomb C --motor-viscous B: rotor torque K_tau i - B phid - C tanh(phid / 1 rad/s),
sim/motor.cpp) is what the fit has to find from the firmware's logs, and none where there
is none. Three runs at 10 ms, shared by the tests (module fixture)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List

import pytest

import simrobot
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


def _fit(logs: List[Path], tmp: Path) -> List[Dict[str, float]]:
    out = tmp / "fit.json"
    r = _dwt(["fit", *map(str, logs), "--json", str(out)])
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    return json.loads(out.read_text())["friction"]


@pytest.fixture(scope="module")
def fits(elf: Path, tmp_path_factory: pytest.TempPathFactory) -> Dict[str, List[Dict]]:
    runs = {"circle-friction": ("circle", FRICTION), "parking-friction": ("parking", FRICTION),
            "circle-none": ("circle", [])}
    logs: Dict[str, Path] = {}
    for name, (kind, extra) in runs.items():
        logs[name] = tmp_path_factory.mktemp(name) / f"{kind}.csv"
        r = _dwt(["hil", "--trajectory", kind, "--period-ms", "10", "--out", str(logs[name]),
                  "--elf", str(elf), "--simulator", str(simrobot.SIM),
                  *[f"--sim-arg={a}" for a in extra]])
        assert r.returncode == 0, r.stderr[-2000:]
    tmp = tmp_path_factory.mktemp("fits")
    return {"friction": _fit([logs["circle-friction"], logs["parking-friction"]], tmp),
            "circle": _fit([logs["circle-friction"]], tmp),
            "none": _fit([logs["circle-none"]], tmp)}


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
