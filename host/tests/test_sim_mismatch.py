"""`dwt sim` with a plant the controller is not tuned for (report §5: "modifying the inertia
matrix to see if the configuration dependent control is suitable for small changes in the
geometrical or inertial parameters"). The expected figures follow from the closed loop
written out by hand, not from the simulator."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from dwt import sim

R_NOMINAL = 0.040     # params.h, report §3.6
RATE_LIMIT = 25.0     # 1.0 m/s / r: the step input's desired wheel rate
PERIOD = 0.05


@pytest.mark.parametrize("scale", [0.5, 1.0, 2.0])
def test_the_paper_law_on_a_scaled_inertia_has_its_pole_at_rho_over_s(scale: float) -> None:
    """Step input, linearized plant, paper law: tau = rho I (x_d - x) held for a period
    and s I thdd = tau give, in a straight run (alpha stays 0, so I is constant),
    thdd = (rho / s)(x_d - x) over each period: at the period ends
    x_n = x_d (1 - (1 - rho T / s)^n), the discrete loop's pole 1 - rho T / s."""
    rho = 2.0   # keeps the first torque, rho x 25 x (I11 + I12) = 0.084 N m, below the limit
    res = sim.simulate(sim.SimOptions("step", rho=rho, dynamics="linearized", duration=1.5,
                                      plant_inertia_scale=scale))
    t, thd1, thd2 = res.column("t_s"), res.column("thd1_radps"), res.column("thd2_radps")
    n = np.arange(0, 30)
    rows = [int(np.argmin(np.abs(t - k * PERIOD))) for k in n]
    want = RATE_LIMIT * (1 - (1 - rho * PERIOD / scale) ** n)
    assert thd1[rows] == pytest.approx(want, rel=1e-9, abs=1e-9)
    assert thd2[rows] == pytest.approx(want, rel=1e-9, abs=1e-9)
    assert np.abs(res.column("alpha_rad")).max() < 1e-12


def test_a_larger_wheel_covers_more_ground_at_the_same_wheel_rates() -> None:
    """The controller feeds back the wheel rates, which the wheel radius does not enter (the
    dynamics act on the wheel angles), so a plant with r' = 42 mm turns its wheels exactly
    as the nominal one, and goes r'/r as far: y5 scales by 1.05 at every instant of the
    straight input (x5 stays 0, alpha 0)."""
    nominal = sim.simulate(sim.SimOptions("straight"))
    bigger = sim.simulate(sim.SimOptions("straight", plant_wheel_radius=0.042))
    for col in ("thd1_radps", "thd2_radps", "tau1_Nm", "tau2_Nm"):
        assert np.array_equal(bigger.column(col), nominal.column(col)), col
    y0, y1 = nominal.column("y5_m"), bigger.column("y5_m")
    moving = y0 > 1e-3
    assert moving.sum() > 100
    assert y1[moving] / y0[moving] == pytest.approx(0.042 / R_NOMINAL, rel=1e-9)
    assert np.abs(bigger.column("x5_m")).max() < 1e-9
    # The reference is the nominal robot's: the end error is the 5 % of 2.0 m.
    assert y1[-1] - bigger.column("y5_ref_m")[-1] == pytest.approx(0.1, abs=0.005)


@pytest.mark.parametrize("kind", ["circle", "parking"])
def test_the_loop_stays_stable_with_half_again_the_inertia(kind: str) -> None:
    """A payload that adds half the inertia slows the loop to rho / 1.5 (above) but keeps
    it stable: the run ends at rest and its path error stays within twice the tuned
    robot's (the loop lags more, but it is the same lag growing with the pole)."""
    tuned = sim.simulate(sim.SimOptions(kind))
    heavy = sim.simulate(sim.SimOptions(kind, plant_inertia_scale=1.5))
    assert heavy.summary.rms_path_error <= 2 * tuned.summary.rms_path_error
    assert heavy.summary.rms_path_error > tuned.summary.rms_path_error  # it did lag more
    assert abs(heavy.column("thd1_radps")[-1]) < 0.2
    assert abs(heavy.column("thd2_radps")[-1]) < 0.2


@pytest.mark.parametrize("opts,words", [
    ({"plant_inertia_scale": 0.2}, "inertia scale must be within 0.25..4"),
    ({"plant_inertia_scale": float("nan")}, "inertia scale"),
    ({"plant_wheel_radius": 0.029}, "wheel radius must be within 30..50 mm"),
    ({"plant_wheel_radius": 0.051}, "wheel radius"),
    ({"plant_torque_map": "virtual-work"}, "torque map needs the firmware loop"),
    ({"plant_torque_map": "energy", "loop": "firmware", "period_ms": 50},
     "unknown torque map 'energy'"),
])
def test_a_mismatch_out_of_range_is_refused(opts: dict, words: str) -> None:
    with pytest.raises(sim.SimError, match=words):
        sim.simulate(sim.SimOptions("step", **opts))


def test_the_cli_takes_the_mismatch_and_names_it(tmp_path) -> None:
    out = tmp_path / "s.csv"
    r = subprocess.run([sys.executable, "-m", "dwt", "sim", "--trajectory", "step",
                        "--out", str(out), "--plant-inertia-scale", "1.5",
                        "--plant-wheel-radius", "0.041"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "plant-inertia x1.5 plant-r=41 mm" in r.stdout
    r = subprocess.run([sys.executable, "-m", "dwt", "sim", "--trajectory", "step",
                        "--out", str(out), "--plant-inertia-scale", "9"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "inertia scale must be within" in r.stderr, r.stderr


def test_a_turn_on_the_virtual_work_robot_gets_less_torque_than_the_loop_asks() -> None:
    """--plant-torque-map virtual-work reaches the MotorRig: turning in place, its wheels
    get M(alpha)^T of the motors' torques, 1 - 2 r/l5 = 0.6 of what eqs. 91-92 (the
    loop's map) promise, so the rotation's w5 lags its reference more than on the robot the
    loop assumes; driving straight at alpha = 0 nothing changes (alpha_dot = 0)."""
    def run(kind: str, torque_map: str) -> float:
        res = sim.simulate(sim.SimOptions(kind, period_ms=50, loop="firmware",
                                          plant_torque_map=torque_map))
        if kind != "rotation":
            return res.summary.rms_path_error
        return float(abs(res.column("w5_radps") - res.column("w5_ref_radps")).max())
    # More, not 1 / 0.6 times more: V_emf, taken from the desired rotor speeds, drives most
    # of the turn whatever the torque map (0.53 against 0.70 rad/s when this was written).
    assert run("rotation", "virtual-work") > 1.1 * run("rotation", "report")
    assert run("straight", "virtual-work") == pytest.approx(run("straight", "report"), rel=0.02)
