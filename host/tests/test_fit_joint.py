"""`dwt fit`'s joint fit (host/dwt/fit_joint.py): the friction at the carrier-chassis joint,
tau_J = -(b_J alphadot + c_J sign(alphadot)), with both motors' rotor friction.

The synthetic logs are made as test_fit_friction.py makes its own: the library's plant
(model.plant_step) driven by two DC motors with known R, K and rotor friction, the
voltages held over each period, the wheel rates logged as period means, the current's
magnitude read at t_j under the period's voltage. On top, the joint's torque
tau_J J(alpha) on the wheels (as dynamics.cpp's joint_friction_torques: J from
model.alpha_rate, the simulator's tanh(alphadot / 0.01 rad/s)) held over each plant step
like the motors', and Gaussian noise on the current readings. None of fit.py's or
fit_joint.py's code makes them. The simulated robot's HIL test: host/tests_hil/
test_joint_friction_fit.py."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, Optional, Tuple

import numpy as np
import pytest

from conftest import run_dwt
from dwt import csvlog, fit, fit_joint, model
from test_fit_friction import B_TRUE, BATTERY, C_TRUE, K_TRUE, PERIOD, R_TRUE, SUBSTEPS

CJ_TRUE, BJ_TRUE = 0.005, 0.02     # [N m], [N m s/rad]: the HIL test's simulator settings
JOINT_SMOOTHING = 0.01             # [rad/s] dynamics.h kJointSmoothing
NOISE_A = 0.002                    # [A] std of the current readings' noise (~ the ADC's
#                                    4.9 mA step's 1.4 mA, plus some)
PERIODS = 1500
CPU_HZ = 16e6                      # the Uno's: step_cycles counts its cycles
VoltsFn = Callable[[float], np.ndarray]
Motor = Tuple[float, float, float, float]             # R, K, c, b
Motors = Tuple[Motor, Motor]
MOTORS: Motors = ((R_TRUE[0], K_TRUE[0], C_TRUE[0], B_TRUE[0]),
                  (R_TRUE[1], K_TRUE[1], C_TRUE[1], B_TRUE[1]))
ALIKE: Motors = (MOTORS[0], MOTORS[0])   # for a run that is straight or in place exactly


def _rotor_torques(volts: np.ndarray, w: np.ndarray, motors: Motors
                   ) -> Tuple[np.ndarray, np.ndarray]:
    """(currents, rotor torques): i = (V - K w) / R, K i - c tanh(w) - b w (the simulator's
    smoothing of sign over 1 rad/s), as test_fit_friction's, for given motors."""
    r, k, c, b = (np.array(x) for x in zip(*motors))
    amps = (volts - k * w) / r
    return amps, k * amps - c * np.tanh(w) - b * w


def _jacobian(alpha: float) -> np.ndarray:
    """J(alpha): alphadot = J . thd (eq. 103, through the binding)."""
    return np.array([model.alpha_rate(alpha, (1.0, 0.0)), model.alpha_rate(alpha, (0.0, 1.0))])


def _joint_torque(alpha: float, thd: np.ndarray, joint: Tuple[float, float]) -> np.ndarray:
    """The joint's friction on the wheels, tau_J J (the simulator's, dynamics.cpp)."""
    jac = _jacobian(alpha)
    rate = float(jac @ thd)
    return -(joint[1] * rate + joint[0] * np.tanh(rate / JOINT_SMOOTHING)) * jac


@dataclass
class Truth:
    """What the simulated robot did at the row instants t_j (for the expected errors)."""
    alpha: np.ndarray      # (n,)
    thd: np.ndarray        # (n, 2) wheel rates at t_j
    amps: np.ndarray       # (n, 2) signed current at t_j, noiseless


def robot_log(path: Path, joint: Tuple[float, float], volts_fn: Optional[VoltsFn] = None,
              n: int = PERIODS, motors: Motors = MOTORS, seed: int = 1, drive: int = 0,
              late2: int = 0, early1: bool = False) -> Truth:
    """Simulates n periods of the motors (MOTORS: R_TRUE, K_TRUE, C_TRUE, B_TRUE) with joint
    friction (c_J, b_J),
    writes a firmware-log CSV, returns the truth at the rows. drive: row j's pwm takes
    effect that many plant steps after t_j (the firmware's step length, logged as the next
    row's step_cycles); late2: motor 2's current is read that many plant steps after t_j
    (before the pwm changes: late2 < drive), motor 1's at t_j, or with early1 (the
    firmware's ADC, fit.firmware_timings) at the instant the previous row's pwm took
    effect, t_{j-1} + drive plant steps, still under the pwm before it."""
    assert drive == 0 or late2 < drive
    g = model.params().gearhead
    rng = np.random.default_rng(seed)
    t = np.arange(n) * PERIOD
    if volts_fn is None:
        def volts_fn(tt: float) -> np.ndarray:   # test_fit_friction's: alpha swings
            return np.array([9 * np.sin(2 * np.pi * tt / 3.3) + 3 * np.sin(2 * np.pi * tt / 0.9),
                             7 * np.cos(2 * np.pi * tt / 2.1) + 2.5])
    pwm = np.array([np.round(volts_fn(tt) / BATTERY * 255) for tt in t])
    state = model.initial_state()
    truth = Truth(np.zeros(n), np.zeros((n, 2)), np.zeros((n, 2)))
    thd = np.zeros((n, 2))
    read = np.zeros((n, 2))                      # signed current at each reading
    for j in range(1, n):
        v = pwm[j - 1] / 255 * BATTERY           # row j-1's pwm drives period j
        v_old = pwm[max(j - 2, 0)] / 255 * BATTERY   # ... from `drive` plant steps in
        th0 = state[0:2].copy()
        for q in range(SUBSTEPS):
            w = g * model.motor_speeds(state[7], state[2:4])
            amps_q, tau_rotor = _rotor_torques(v if q >= drive else v_old, w, motors)
            if early1 and q == drive:            # row j's reading of motor 1
                read[j, 0] = _rotor_torques(v_old, w, motors)[0][0]
            if late2 and q == late2:             # row j-1's reading of motor 2
                read[j - 1, 1] = amps_q[1]
            tau = model.wheel_torques(g * tau_rotor) + _joint_torque(state[7], state[2:4], joint)
            state = model.plant_step(state, tau, PERIOD / SUBSTEPS)
        thd[j] = (state[0:2] - th0) / PERIOD     # what the encoders counted
        truth.alpha[j], truth.thd[j] = state[7], state[2:4]
        w = g * model.motor_speeds(state[7], state[2:4])
        truth.amps[j] = _rotor_torques(v, w, motors)[0]   # at t_j, before the new pwm
        if not early1:
            read[j, 0] = truth.amps[j, 0]
        if not late2:
            read[j, 1] = truth.amps[j, 1]
    read[n - 1, 1] = truth.amps[n - 1, 1]        # no later period to read motor 2 in
    if not early1:
        read[n - 1, 0] = truth.amps[n - 1, 0]
    amps = np.maximum(np.abs(read) + rng.normal(0.0, NOISE_A, (n, 2)), 0.0)
    cols: Dict[str, np.ndarray] = {k: np.zeros(n) for k in
                                   (*csvlog.COLUMNS, *csvlog.FIRMWARE_COLUMNS)}
    cols.update(t_s=t, thd1_radps=thd[:, 0], thd2_radps=thd[:, 1], alpha_rad=truth.alpha,
                seq=np.arange(n), step=np.arange(n) + 3, state=np.ones(n), pwm1=pwm[:, 0],
                pwm2=pwm[:, 1], i1_A=amps[:, 0], i2_A=amps[:, 1],
                step_cycles=np.full(n, drive * PERIOD / SUBSTEPS * CPU_HZ))
    names = list(cols)
    csvlog.write_array(path, np.column_stack([cols[k] for k in names]), names)
    return truth


def expected_errors(truth: Truth) -> np.ndarray:
    """Standard errors of (c1, b1, c2, b2, c_J, b_J) that the current noise alone gives:
    K NOISE_A per equation, white, over the design of the true motion at the rows the fit
    can use (rotor above 10 rad/s, |alphadot| above 0.05 rad/s, the current clearly off
    zero: above 3x the electrical residual R NOISE_A / sqrt(2) over R)."""
    g = model.params().gearhead
    rows = []
    for a, thd, amps in zip(truth.alpha, truth.thd, truth.amps):
        jac = _jacobian(a)
        rate = float(jac @ thd)
        phid = g * model.motor_speeds(a, thd)
        gain = model.motor_torques(jac) / g
        for m in (0, 1):
            if abs(phid[m]) > 10 and abs(rate) > 0.05 and abs(amps[m]) > 3 * NOISE_A / 2 ** 0.5:
                row = np.zeros(6)
                row[2 * m:2 * m + 2] = np.sign(phid[m]), phid[m]
                row[4:] = gain[m] * np.sign(rate), gain[m] * rate
                rows.append(row / (K_TRUE[m] * NOISE_A))   # unit variance per equation
    a = np.array(rows)
    return np.sqrt(np.diag(np.linalg.inv(a.T @ a)))


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Tuple[Path, Truth]]:
    d = tmp_path_factory.mktemp("joint")
    out = {name: (d / f"{name}.csv", joint) for name, joint in
           (("joint", (CJ_TRUE, BJ_TRUE)), ("none", (0.0, 0.0)))}
    truths = {name: robot_log(path, joint) for name, (path, joint) in out.items()}
    # Alike motors, so that the runs are what they say. Equal voltages: the carrier turns
    # in place (M(0) maps thd = (-1, 1) to equal rotor speeds), alphadot = w5 in step with
    # both rotors, alpha within ~0.3 rad. Opposite ones: straight on, alpha stays 0.
    volts = {"rotation": lambda tt: np.full(2, 4 * np.sin(2 * np.pi * tt / 0.4)),
             "straight": lambda tt: np.array([-1.0, 1.0]) * (6 + 3 * np.sin(2 * np.pi * tt / 2.3))}
    for name, fn in volts.items():
        out[name] = (d / f"{name}.csv", (CJ_TRUE, BJ_TRUE))
        truths[name] = robot_log(out[name][0], (CJ_TRUE, BJ_TRUE), fn, n=600, motors=ALIKE)
    return {name: (path, truths[name]) for name, (path, _) in out.items()}




# Tolerances. The noise on the readings (NOISE_A, white) gives each equation K NOISE_A of
# error: expected_errors() is what that gives the six unknowns over the true motion's
# design, computed here from the simulated state, not by the fit. The fit's own
# approximations (period means for the rates, the central difference; test_fit_friction:
# ~1e-3 of the motion torques, up to ~1e-5 N m per row) are below the noise's 3.6e-5 N m
# per row and of either sign over the run; the joint's unknowns within 4 expected standard
# errors, the motors' within test_fit_friction's C_TOL, B_TOL (its noiseless bounds of
# those approximations) plus 3 expected standard errors. The fit's standard errors must
# match the expected ones within a factor 1.5 (its sandwich estimate of the same noise,
# over the rows it selects, which differ a little from the ones counted here).
SE_BAND, SE_FACTOR = 4.0, 1.5
C_TOL, B_TOL = 0.01, 0.02


def _joint(path: Path) -> fit_joint.JointFrictionFit:
    res = fit.fit_runs([path], battery=BATTERY, current_offset=0.0)
    assert res.joint is not None
    return res.joint


def _values(f: fit_joint.JointFrictionFit) -> Tuple[np.ndarray, np.ndarray]:
    """(c1, b1, c2, b2, c_J, b_J) and their standard errors."""
    m1, m2 = f.motors
    return (np.array([m1.coulomb, m1.viscous, m2.coulomb, m2.viscous, f.coulomb, f.viscous]),
            np.array([m1.se_coulomb, m1.se_viscous, m2.se_coulomb, m2.se_viscous,
                      f.se_coulomb, f.se_viscous]))


def test_recovers_the_joint_and_motor_friction(logs: Dict[str, Tuple[Path, Truth]]) -> None:
    path, truth = logs["joint"]
    f = _joint(path)
    assert f.refused is None, f
    x, se = _values(f)
    expected = expected_errors(truth)
    true = np.array([C_TRUE[0], B_TRUE[0], C_TRUE[1], B_TRUE[1], CJ_TRUE, BJ_TRUE])
    tol = np.array([C_TOL * C_TRUE[0], B_TOL * B_TRUE[0], C_TOL * C_TRUE[1],
                    B_TOL * B_TRUE[1], 0, 0]) + np.where(np.arange(6) < 4, 3.0, SE_BAND) * expected
    for name, xi, ti, tl in zip(fit_joint.UNKNOWNS, x, true, tol):
        assert abs(xi - ti) < tl, (name, xi, ti, tl, f)
    assert np.all(se < SE_FACTOR * expected) and np.all(se > expected / SE_FACTOR), (se, expected)
    assert f.motors[0].rows > 500 and f.motors[1].rows > 500
    assert f.separation is not None and f.separation >= fit_joint.MIN_SEPARATION


def test_no_joint_friction_gives_zero(logs: Dict[str, Tuple[Path, Truth]]) -> None:
    f = _joint(logs["none"][0])
    assert f.refused is None, f
    assert abs(f.coulomb) < 3 * f.se_coulomb and abs(f.viscous) < 3 * f.se_viscous, f
    # 0 with errors small enough to mean it: a tenth of the HIL test's joint friction
    assert f.se_coulomb < 0.1 * CJ_TRUE and f.se_viscous < 0.1 * BJ_TRUE, f


def test_the_motor_only_fit_takes_the_joint_for_the_motors(
        logs: Dict[str, Tuple[Path, Truth]]) -> None:
    """Why the joint fit: with the joint's friction in the log, each motor's own fit puts it
    into c and b (g c_J ~ 0.01 x 5e-3 N m on each rotor, in step with its speed)."""
    res = fit.fit_runs([logs["joint"][0]], battery=BATTERY, current_offset=0.0)
    off = [abs(fr.coulomb - C_TRUE[m]) / C_TRUE[m] for m, fr in enumerate(res.friction)]
    assert max(off) > 3 * C_TOL, res.friction


@pytest.mark.parametrize("run,why", [("rotation", "cannot be told from the motors'"),
                                     ("straight", "rows where alpha moves")])
def test_refuses_a_rotation_or_a_straight_run(logs: Dict[str, Tuple[Path, Truth]], run: str,
                                              why: str) -> None:
    res = fit.fit_runs([logs[run][0]], battery=BATTERY, current_offset=0.0)
    assert all(fr.refused is None for fr in res.friction), res.friction   # the motors' own
    f = res.joint
    assert f is not None and f.coulomb is None and f.viscous is None
    assert f.refused is not None and why in f.refused, f.refused
    assert "--trajectory parking" in f.refused
    assert all(m.coulomb is None and m.refused == f.refused for m in f.motors)


def test_refuses_rows_without_alpha() -> None:
    """Rows made without the joint's columns (test_fit_friction's by hand): no alpha rate."""
    n = 400
    w = np.linspace(50.0, 300.0, n)
    rows = [fit.MotorRows(volts=np.full(n, 10.0), w_mean=w, amps=np.full(n, 0.2), rows=n,
                          tau_need=np.zeros(n)) for _ in range(2)]
    f = fit_joint.fit_joint_friction(rows)
    assert f.refused is not None and f.refused.startswith("0 rows where alpha moves"), f


def test_cli_prints_the_joint_and_json(logs: Dict[str, Tuple[Path, Truth]],
                                       tmp_path: Path) -> None:
    out = tmp_path / "fit.json"
    r = run_dwt(["fit", str(logs["joint"][0]), "--current-offset", "0", "--json", str(out)])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    data = json.loads(out.read_text())
    j = data["joint_friction"]
    assert set(j) == {"coulomb", "viscous", "se_coulomb", "se_viscous", "motors", "rows",
                      "rms_residual", "refused"}
    assert j["refused"] is None and [m["motor"] for m in j["motors"]] == [1, 2]
    assert {"motor", "coulomb", "viscous", "se_coulomb", "se_viscous"} <= set(j["motors"][0])
    row = next(ln for ln in lines if ln.startswith("joint "))
    assert float(row.split()[1]) == pytest.approx(j["coulomb"], rel=1e-3)
    assert float(row.split()[4]) == pytest.approx(j["viscous"], rel=1e-3)
    assert lines[-1].startswith("friction: the robot compensates each motor's own and the "
                                "joint's with `dwt friction --port PORT --from-fit FIT.json`")
    assert f"--joint-coulomb {j['coulomb']:.3g}" in lines[-1]
    # the motors' own fit is still there, unchanged in form
    assert [f["motor"] for f in data["friction"]] == [1, 2]
    r = run_dwt(["fit", str(logs["joint"][0]), "--current-offset", "0", "--no-joint"])
    assert r.returncode == 0 and "joint" not in r.stdout, r.stdout


def test_cli_shows_the_refusal(logs: Dict[str, Tuple[Path, Truth]]) -> None:
    r = run_dwt(["fit", str(logs["rotation"][0]), "--current-offset", "0"])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    row = next(ln for ln in lines if ln.startswith("joint "))
    assert "joint friction refused:" in row and "parking" in row
    assert lines[-1].startswith("friction: the robot compensates each motor's own with")
