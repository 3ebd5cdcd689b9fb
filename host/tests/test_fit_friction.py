"""`dwt fit`'s friction fit (host/dwt/fit.py, fit_friction): each motor's rotor friction
c sign(phid) + b phid from firmware logs.

The synthetic logs here are a robot simulated in the test: the library's plant
(model.plant_step, eq. 116) driven by two DC motors with known R, K and friction, the
voltages held over each control period, the wheel rates logged as the period means
(angle differences over the period, as the encoders count), the current's magnitude read
at the end of each period under the voltage of that period. None of fit.py's code paths
makes them. The simulated robot's HIL test is host/tests_hil/test_friction_fit.py."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, Tuple

import numpy as np
import pytest

from conftest import run_dwt
from dwt import csvlog, fit, model

BATTERY = 22.2
PERIOD = 0.01
SUBSTEPS = 20            # plant steps per period: 0.5 ms, 1/700 of the rotor's
#                          mechanical time constant J R / K^2 ~ 0.35 s (torque held per step)
R_TRUE, K_TRUE = (14.0, 11.0), (0.0205, 0.0178)
C_TRUE, B_TRUE = (0.0021, 0.0015), (2.5e-6, 1.2e-6)   # [N m], [N m s/rad] at the rotor


def _rotor_torques(volts: np.ndarray, w: np.ndarray, c: Tuple[float, float],
                   b: Tuple[float, float]) -> Tuple[np.ndarray, np.ndarray]:
    """(currents, rotor torques) of the two motors: i = (V - K w) / R, K i - c tanh(w) -
    b w (the simulator's smoothing of sign over 1 rad/s)."""
    amps = (volts - np.array(K_TRUE) * w) / np.array(R_TRUE)
    return amps, np.array(K_TRUE) * amps - np.array(c) * np.tanh(w) - np.array(b) * w


def robot_log(path: Path, c: Tuple[float, float], b: Tuple[float, float], n: int = 700,
              volts_fn=None) -> None:
    """Simulates n periods and writes a firmware-log CSV (columns fit.py reads)."""
    g = model.params().gearhead
    t = np.arange(n) * PERIOD
    if volts_fn is None:
        def volts_fn(tt: float) -> np.ndarray:
            return np.array([9 * np.sin(2 * np.pi * tt / 3.3) + 3 * np.sin(2 * np.pi * tt / 0.9),
                             7 * np.cos(2 * np.pi * tt / 2.1) + 2.5])
    pwm = np.array([np.round(volts_fn(tt) / BATTERY * 255) for tt in t])
    state = model.initial_state()
    thd = np.zeros((n, 2))
    alpha = np.zeros(n)
    amps = np.zeros((n, 2))
    alpha[0] = state[7]
    for j in range(1, n):
        v = pwm[j - 1] / 255 * BATTERY           # row j-1's pwm drives period j
        th0 = state[0:2].copy()
        for _ in range(SUBSTEPS):
            w = g * model.motor_speeds(state[7], state[2:4])
            _, tau_rotor = _rotor_torques(v, w, c, b)
            state = model.plant_step(state, model.wheel_torques(g * tau_rotor),
                                     PERIOD / SUBSTEPS)
        thd[j] = (state[0:2] - th0) / PERIOD     # what the encoders counted
        alpha[j] = state[7]
        w = g * model.motor_speeds(state[7], state[2:4])
        amps[j] = np.abs(_rotor_torques(v, w, c, b)[0])   # at t_j, before the new pwm
    cols: Dict[str, np.ndarray] = {k: np.zeros(n) for k in
                                   (*csvlog.COLUMNS, *csvlog.FIRMWARE_COLUMNS)}
    cols.update(t_s=t, thd1_radps=thd[:, 0], thd2_radps=thd[:, 1], alpha_rad=alpha,
                seq=np.arange(n), step=np.arange(n) + 3, state=np.ones(n), pwm1=pwm[:, 0],
                pwm2=pwm[:, 1], i1_A=amps[:, 0], i2_A=amps[:, 1])
    names = list(cols)
    csvlog.write_array(path, np.column_stack([cols[k] for k in names]), names)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Path]:
    d = tmp_path_factory.mktemp("friction")
    out = {"friction": d / "friction.csv", "none": d / "none.csv"}
    robot_log(out["friction"], C_TRUE, B_TRUE)
    robot_log(out["none"], (0.0, 0.0), (0.0, 0.0))
    return out


# Tolerances. The log is exact but for the CSV's rounding; what the fit approximates:
# (a) the wheel rates are period means, the acceleration at t_j the central difference of
# two of them and the rate their mean: exact for a speed linear within each period, off by
# O(T^2) of its curvature otherwise (motion time scales ~0.35 s and 0.9 s against T = 10 ms:
# ~1e-3 of the motion torques); (b) the rotor speed at t_j from period means, for the
# friction and the current's sign: the same order; (c) R and K from the electrical fit, to
# ~1e-3 (period means mapped at the alpha the period started with). With motion torques of
# the order of c, that is ~1e-3 of c: 1 % for c; b, a smaller part of the torque at these
# speeds (b w ~ 0.2-0.5 c), 2 %. Leaving out the half voltage step of the current (the two
# sides of t_j) breaks both.
C_TOL, B_TOL = 0.01, 0.02


def test_recovers_known_friction(logs: Dict[str, Path]) -> None:
    res = fit.fit_runs([logs["friction"]], battery=BATTERY, current_offset=0.0)
    for m, fr in enumerate(res.friction):
        assert fr.refused is None, fr
        assert fr.coulomb == pytest.approx(C_TRUE[m], rel=C_TOL), fr
        assert fr.viscous == pytest.approx(B_TRUE[m], rel=B_TOL), fr
        assert fr.constants == "fit" and fr.k_tau == pytest.approx(K_TRUE[m], rel=1e-2)
        assert 0 < fr.se_coulomb < 0.1 * C_TRUE[m] and 0 < fr.se_viscous < 0.2 * B_TRUE[m]
        assert fr.rows > 300


def test_no_friction_gives_zero(logs: Dict[str, Path]) -> None:
    res = fit.fit_runs([logs["none"]], battery=BATTERY, current_offset=0.0)
    for m, fr in enumerate(res.friction):
        # the same approximations as above, now relative to the motion torques alone
        assert abs(fr.coulomb) < C_TOL * C_TRUE[m], fr
        assert abs(fr.viscous) < B_TOL * B_TRUE[m], fr


def test_cli_prints_friction_and_json(logs: Dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "fit.json"
    r = run_dwt(["fit", str(logs["friction"]), "--current-offset", "0", "--json", str(out)])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[4].split()[:3] == ["motor", "Coulomb", "c"]
    assert [ln.split()[0] for ln in lines[5:8]] == ["1", "2", "params"]
    data = json.loads(out.read_text())
    fr = data["friction"]
    assert [f["motor"] for f in fr] == [1, 2]
    assert float(lines[5].split()[1]) == pytest.approx(fr[0]["coulomb"], rel=1e-3)
    assert data["defaults"]["coulomb"] == 0.0 and data["defaults"]["viscous"] == 0.0
    mean_c = (fr[0]["coulomb"] + fr[1]["coulomb"]) / 2
    assert lines[-1].startswith("friction: the robot compensates each motor's own")
    assert "dwt friction --port PORT --from-fit FIT.json" in lines[-1]
    assert f"--motor-coulomb {mean_c:.3g}" in lines[-1] and "--motor-viscous " in lines[-1]


# ---- refusals (params.h's constants: no electrical fit given) ------------------------------

def _rows(w: np.ndarray, volts: float = 10.0) -> fit.MotorRows:
    """Rows of one motor at rotor speeds w (period means), a steady current, no motion
    torque: enough for the friction fit's checks."""
    n = w.size
    return fit.MotorRows(volts=np.full(n, volts), w_mean=w, amps=np.full(n, 0.2), rows=n,
                         tau_need=np.zeros(n))


def test_refuses_too_few_fast_rows() -> None:
    w = np.full(400, 0.5 * fit.MIN_ROTOR_SPEED)       # all below the threshold
    fr = fit.fit_friction(_rows(w), 1)
    assert fr.coulomb is None and fr.constants == "params.h"
    assert fr.refused is not None and "need" in fr.refused and "rad/s" in fr.refused


def test_refuses_a_single_speed() -> None:
    w = np.full(400, 300.0)                            # sign(w) and w collinear
    fr = fit.fit_friction(_rows(w), 2)
    assert fr.viscous is None and fr.refused is not None and "span too little" in fr.refused


def test_cli_shows_a_refusal(tmp_path: Path) -> None:
    """A slow log: 0.15 V at most, rotor speeds below 0.15 V / K ~ 8.5 rad/s, under the
    10 rad/s threshold: R and K are fitted, the friction is refused with the reason, and
    the params.h line leaves it out."""
    log, out = tmp_path / "slow.csv", tmp_path / "fit.json"
    robot_log(log, (0.0, 0.0), (0.0, 0.0), n=300, volts_fn=lambda tt: np.array(
        [0.15 * np.sin(2 * np.pi * tt / 0.7), 0.15 * np.cos(2 * np.pi * tt / 0.5)]))
    r = run_dwt(["fit", str(log), "--current-offset", "0", "--json", str(out)])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    for m in (1, 2):
        assert lines[4 + m].split()[:3] == [str(m), "friction", "refused:"], r.stdout
        assert "10 rad/s" in lines[4 + m]
    for f in json.loads(out.read_text())["friction"]:
        assert f["coulomb"] is None and f["viscous"] is None and "need 50" in f["refused"]
    assert "resistance = real(" in lines[-1] and "coulomb" not in lines[-1]
