"""`dwt sim --loop firmware`: the firmware's control loop (lib ControlLoop) driving the robot
through its DC motors, natively. Expected figures from the reference inputs of Appendix B
(where each one ends), from the frictionless robot (what exact compensation must give
back), and from the option rules; tests_hil/test_sim_loop.py compares it with the ELF."""
from __future__ import annotations

import math
import re
from typing import List

import numpy as np
import pytest

from conftest import run_dwt
from dwt import sim

START = (0.0, 0.0, math.pi / 2)   # Fig. 22: x5, y5, th5


def run(kind: str, controller: str = "paper", **kw: object) -> sim.SimResult:
    return sim.simulate(sim.SimOptions(kind, controller=controller, loop="firmware",
                                       **kw))  # type: ignore[arg-type]


def end_pose(r: sim.SimResult) -> np.ndarray:
    return np.array([r.column(c)[-1] for c in ("x5_m", "y5_m", "th5_rad")])


# B.2: 2 m straight ahead; B.3: a whole turn on the spot; B.4: a whole circle back to the
# start. Tolerances: computed torque tracks within millimetres, the paper law (no feed-
# forward) lags and overshoots by centimetres.
@pytest.mark.parametrize("kind, moved", [
    ("straight", (0.0, 2.0, 0.0)), ("rotation", (0.0, 0.0, 2 * math.pi)),
    ("circle", (0.0, 0.0, 2 * math.pi))])
@pytest.mark.parametrize("controller, tol_m, tol_rad", [
    ("computed-torque", 0.005, 0.01), ("paper", 0.05, 0.1)])
def test_each_input_ends_where_appendix_b_puts_it_and_at_rest(
        kind: str, moved: tuple, controller: str, tol_m: float, tol_rad: float) -> None:
    r = run(kind, controller)
    want = np.array(START) + np.array(moved)
    got = end_pose(r)
    assert np.hypot(*(got[:2] - want[:2])) < tol_m, got
    assert abs(got[2] - want[2]) < tol_rad, got
    assert r.final_energy < 1e-8   # the Hold phase ran until the wheels stood still


@pytest.mark.parametrize("kind", ["circle", "parking"])
def test_compensating_the_rotors_friction_gives_the_frictionless_run_back(kind: str) -> None:
    lossy = dict(motor_coulomb=0.002, motor_viscous=2e-6)
    none = run(kind).summary.rms_path_error
    uncompensated = run(kind, **lossy).summary.rms_path_error
    compensated = run(kind, compensation=(0.002, 2e-6), **lossy).summary.rms_path_error
    assert compensated <= 1.1 * none + 0.001
    assert uncompensated >= 3 * compensated


@pytest.mark.parametrize("kind", ["circle", "parking"])
def test_compensating_the_joints_friction_gives_the_frictionless_run_back(kind: str) -> None:
    """The joint's friction (a study value, dynamics.h) compensated at the desired rates
    under computed torque, which keeps the robot's alphadot near the desired one: the run
    comes within 10 % (+ 2 mm: tanh and the ramp differ where alphadot turns) of the
    frictionless one, and the friction's own cost shrinks at least five-fold."""
    lossy = dict(joint_viscous=0.02, joint_coulomb=0.005)
    def rms(**kw: object) -> float:
        return run(kind, "computed-torque", **kw).summary.rms_path_error  # type: ignore[arg-type]
    none, uncompensated = rms(), rms(**lossy)
    compensated = rms(joint_compensation=(0.005, 0.02), **lossy)
    assert compensated <= 1.1 * none + 0.002
    assert abs(compensated - none) <= (uncompensated - none) / 5


def test_it_is_deterministic_and_honours_the_period() -> None:
    a, b = run("parking", "computed-torque"), run("parking", "computed-torque")
    assert np.array_equal(a.data, b.data)
    fast = run("parking", "computed-torque", period_ms=5.0)
    # The commanded torque changes at control steps only: at 50 ms it is held over 5 rows
    # of 10 ms, at 5 ms it changes from row to row.
    tau50, tau5 = a.column("tau1_Nm"), fast.column("tau1_Nm")
    assert np.mean(np.diff(tau50[:300]) != 0) < 0.25
    assert np.mean(np.diff(tau5[:300]) != 0) > 0.9


@pytest.mark.parametrize("loop", ["torque", "firmware"])
def test_joint_friction_costs_tracking_and_none_changes_nothing(loop: str) -> None:
    """Friction at the alpha joint (dynamics.h; its energy balance is in test/test_model)
    brakes the chassis' swing against the planet-carrier, which neither law knows of."""
    def circle(**kw: float) -> sim.SimResult:
        return sim.simulate(sim.SimOptions("circle", controller="computed-torque", loop=loop,
                                           **kw))  # type: ignore[arg-type]
    plain = circle()
    assert np.array_equal(circle(joint_viscous=0.0, joint_coulomb=0.0).data, plain.data)
    rms = [circle(joint_viscous=b).summary.rms_path_error for b in (0.001, 0.005, 0.02)]
    assert plain.summary.rms_path_error < rms[1] < rms[2]
    assert rms[2] > 3 * plain.summary.rms_path_error


@pytest.mark.parametrize("loop", ["torque", "firmware"])
def test_axle_friction_costs_tracking_and_none_changes_nothing(loop: str) -> None:
    """Friction at the wheel axles (dynamics.h AxleFriction; its energy balance is in
    test/test_model), which neither law knows of, the front's and the rear's alike."""
    def circle(**kw: float) -> sim.SimResult:
        return sim.simulate(sim.SimOptions("circle", controller="computed-torque", loop=loop,
                                           **kw))  # type: ignore[arg-type]
    plain = circle()
    zero = circle(front_axle_viscous=0.0, front_axle_coulomb=0.0, rear_axle_viscous=0.0,
                  rear_axle_coulomb=0.0, rear_track=0.3, rear_wheel_radius=0.03)
    assert np.array_equal(zero.data, plain.data)   # l6, r6 act only through the rear's friction
    for axle in ("front", "rear"):
        rms = [circle(**{f"{axle}_axle_viscous": b}).summary.rms_path_error
               for b in (2e-4, 1e-3)]
        assert plain.summary.rms_path_error < rms[0] < rms[1], axle


def straight(**kw: float) -> sim.SimResult:
    """2 m straight ahead (+y) under the torque law's feed-forward alone (no feedback):
    the torques a frictionless robot needs, so any friction leaves the robot short."""
    return sim.simulate(sim.SimOptions("straight", controller="feedforward",
                                       **kw))  # type: ignore[arg-type]


def test_rear_axle_friction_leaves_a_straight_run_behind_and_a_smaller_wheel_more_so() -> None:
    """Only the rear wheels' viscous friction: the run ends behind the frictionless one
    (which ends at the 2 m of B.2), more so with more of it; and a rear wheel of half the
    radius turns twice as fast, so the same b costs 4 times the torque at the wheels (J_k
    doubles, J_k^T b J_k fourfold): it ends further behind still."""
    y = lambda r: float(r.column("y5_m")[-1])   # noqa: E731
    none = y(straight())
    assert none == pytest.approx(2.0, abs=1e-3)
    some, more = y(straight(rear_axle_viscous=2e-4)), y(straight(rear_axle_viscous=1e-3))
    small_wheel = y(straight(rear_axle_viscous=2e-4, rear_wheel_radius=0.020))
    assert more < some < none - 0.05
    assert small_wheel < some - 0.05


def test_a_wider_rear_track_costs_more_where_alpha_is_held_off_zero() -> None:
    """Rear wheel rates K (cos a -/+ (l6 / (2 l0)) sin a) (thd1 + thd2): their viscous power
    2 b K^2 (cos^2 a + (l6 / (2 l0))^2 sin^2 a) (thd1 + thd2)^2 grows with l6 wherever
    alpha is off 0, as on the circle; neither law knows of it, so the path error grows."""
    def circle(track: float) -> float:
        return sim.simulate(sim.SimOptions(
            "circle", controller="computed-torque", loop="firmware", rear_axle_viscous=2e-4,
            rear_track=track)).summary.rms_path_error
    narrow, wide = circle(0.1), circle(0.4)
    assert wide > narrow + 0.001


@pytest.mark.parametrize("kw, why", [
    (dict(front_axle_viscous=-1.0), "front axle viscous friction must be in [0, 100]"),
    (dict(rear_axle_coulomb=math.nan), "rear axle Coulomb friction must be in [0, 100]"),
    (dict(rear_track=0.5), "the rear track must be in [0.1, 0.4]"),
    (dict(rear_wheel_radius=0.0), "the rear wheel radius must be in [0.02, 0.08]"),
])
def test_the_library_call_refuses_axle_options_out_of_range(kw: dict, why: str) -> None:
    with pytest.raises(sim.SimError, match=re.escape(why)):
        sim.simulate(sim.SimOptions("circle", **kw))


def test_the_summary_line_names_the_axle_friction(tmp_path) -> None:  # type: ignore
    r = run_dwt(["sim", "--trajectory", "circle", "--out", str(tmp_path / "c.csv"),
                 "--front-axle-viscous", "0.001", "--rear-axle-coulomb", "0.002",
                 "--rear-track", "0.25"])
    assert r.returncode == 0, r.stderr
    assert "front-axle-friction c=0 b=0.001" in r.stdout, r.stdout
    assert "rear-axle-friction c=0.002 b=0 l6=250 mm r6=40 mm" in r.stdout, r.stdout


COUNT = 2 * math.pi / 16384   # one count of the alpha sensor (AS5047P: 14 bits a turn)


@pytest.mark.parametrize("kind", ["step", "straight", "rotation", "circle", "parking"])
def test_with_the_alpha_sensor_the_loops_alpha_is_the_true_one_within_a_count(kind: str) -> None:
    """The sensor reads the whole counts below alpha mod 2 pi, which the firmware's
    AlphaCounter puts on the branch nearest its last reading: the loop's alpha is then the
    true one less at most one count at every control step. In the rotation alpha runs
    through a whole turn (the chassis trails the carrier round), so the readings wrap at
    16384 on the way."""
    r = run(kind, "computed-torque", alpha_sensor=True)
    assert r.max_alpha_error < COUNT * (1 + 1e-9)
    if kind == "rotation":
        assert r.column("alpha_rad").max() > 2 * math.pi - 0.1
    assert "alpha-sensor" in r.label()


@pytest.mark.parametrize("controller", ["paper", "computed-torque"])
def test_dead_reckoned_the_alpha_of_parking_drifts_beyond_a_count(controller: str) -> None:
    """Parking swings alpha both ways (by 0.4 rad and more): eq. 103 integrated from the
    encoder counts errs by more than the sensor's one count, which the sensor removes."""
    dead = run("parking", controller)
    sensed = run("parking", controller, alpha_sensor=True)
    alpha = dead.column("alpha_rad")
    assert alpha.min() < -0.3 and alpha.max() > 0.3
    assert dead.max_alpha_error > COUNT > sensed.max_alpha_error


def test_the_alpha_sensor_from_the_command_line(tmp_path) -> None:  # type: ignore
    r = run_dwt(["sim", "--trajectory", "parking", "--loop", "firmware", "--alpha-sensor",
                 "-v", "--out", str(tmp_path / "p.csv")])
    assert r.returncode == 0, r.stderr
    assert "alpha-sensor" in r.stdout and "(from the alpha sensor)" in r.stderr, r.stderr
    line = next(ln for ln in r.stderr.splitlines() if "of the true alpha" in ln)
    assert float(line.split("within ")[1].split()[0]) < COUNT


@pytest.mark.parametrize("args, why", [
    (["--alpha-sensor"], "the alpha sensor needs the firmware loop"),
    (["--motor-coulomb", "0.001"], "need the firmware loop"),
    (["--compensate-friction", "0.001", "0"], "need the firmware loop"),
    (["--loop", "firmware", "--continuous"], "not --continuous"),
    (["--loop", "firmware", "--compensate-friction", "0.005", "0"], "outside what the loop"),
    (["--loop", "firmware", "--period-ms", "200", "--rho", "2"], "1..100 ms"),
    (["--joint-viscous", "101"], "--joint-viscous: must be in [0, 100]"),
    (["--front-axle-viscous", "-1"], "--front-axle-viscous: must be in [0, 100]"),
    (["--front-axle-coulomb", "nan"], "--front-axle-coulomb: must be finite"),
    (["--rear-axle-viscous", "101"], "--rear-axle-viscous: must be in [0, 100]"),
    (["--rear-axle-coulomb", "-0.1"], "--rear-axle-coulomb: must be in [0, 100]"),
    (["--rear-track", "0.05"], "--rear-track: must be in [0.1, 0.4]"),
    (["--rear-wheel-radius", "0.1"], "--rear-wheel-radius: must be in [0.02, 0.08]"),
    (["--compensate-joint", "0.001", "0"], "need the firmware loop"),
    (["--loop", "firmware", "--compensate-joint", "0.1", "0"], "joint's compensation"),
])
def test_refused_options(tmp_path, args: List[str], why: str) -> None:  # type: ignore
    out = tmp_path / "o.csv"
    r = run_dwt(["sim", "--trajectory", "circle", "--out", str(out), *args])
    assert r.returncode == 2 and why in r.stderr, r.stderr
    assert not out.exists()
