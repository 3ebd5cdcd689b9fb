"""The binding against the report: eqs. 108, 109, 114, 103 recomputed here from the printed
coefficients, and physical identities (energy, inverses)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dwt import model

R, L5, L0 = 0.040, 0.200, 0.172   # §3.6 and model-facts.md


def inertia_eq108(a: float) -> np.ndarray:
    i11 = (0.751213 + 0.170970 * math.cos(2 * a) - 0.021247 * math.sin(a)) * 1e-3
    i12 = (0.576631 + 0.170970 * math.cos(2 * a)) * 1e-3
    i22 = (0.751894 + 0.170970 * math.cos(2 * a) + 0.021246 * math.sin(a)) * 1e-3
    return np.array([[i11, i12], [i12, i22]])


def coriolis_eq109(a: float, t1: float, t2: float) -> np.ndarray:
    s2, c1, c3 = math.sin(2 * a), math.cos(a), math.cos(3 * a)
    c11 = ((3.48117 * s2 + 1.20648 * c1 - 0.99401 * c3) * t1
           + (0.78154 * c1 - 0.99401 * c3 - 3.35764 * s2) * t2) * 1e-5
    c22 = ((3.35764 * s2 + 0.78154 * c1 - 0.99401 * c3) * t1
           + (1.20648 * c1 - 0.99401 * c3 - 3.48117 * s2) * t2) * 1e-5
    return np.array([[c11, c11], [c22, c22]])


ALPHAS = [0.0, 0.3, -1.1, math.pi / 2, 2.5, -3.0]


@pytest.mark.parametrize("a", ALPHAS)
def test_inertia_is_eq108(a: float) -> None:
    got = model.inertia(a)
    assert got.shape == (2, 2)
    np.testing.assert_allclose(got, inertia_eq108(a), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("a", ALPHAS)
@pytest.mark.parametrize("thd", [(1.0, 0.0), (0.0, 1.0), (12.5, -7.0), (25.0, 25.0)])
def test_coriolis_is_eq109(a: float, thd: tuple) -> None:
    got = model.coriolis(a, thd)
    assert got.shape == (2, 2)
    np.testing.assert_allclose(got, coriolis_eq109(a, *thd), rtol=1e-9, atol=1e-14)


def test_inertia_values_at_zero_from_the_report() -> None:
    # I11(0) = (0.751213 + 0.170970) e-3, I12(0) = (0.576631 + 0.170970) e-3
    i = model.inertia(0.0)
    assert i[0, 0] == pytest.approx(0.922183e-3, rel=1e-9)
    assert i[0, 1] == pytest.approx(0.747601e-3, rel=1e-9)
    assert i[1, 0] == pytest.approx(i[0, 1])


def test_output_matrix_is_eq114() -> None:
    h = model.output_matrix()
    np.testing.assert_allclose(h, [[R / 2, R / 2], [-R / L5, R / L5]], rtol=1e-12)
    np.testing.assert_allclose(model.output_matrix_inverse() @ h, np.eye(2), atol=1e-12)
    # 25 rad/s on both wheels is the 1.0 m/s design top speed (§3.6)
    np.testing.assert_allclose(model.outputs([25.0, 25.0]), [1.0, 0.0], atol=1e-12)
    y = model.outputs(np.array([[25.0, 25.0], [-5.0, 5.0]]))
    np.testing.assert_allclose(y, [[1.0, 0.0], [0.0, 2.0]], atol=1e-12)


def test_alpha_rate_is_eq103() -> None:
    for a, t1, t2 in [(0.0, 3.0, 5.0), (0.7, -2.0, 9.0), (-2.0, 10.0, 10.0)]:
        want = R / L5 * (t2 - t1) - R / (2 * L0) * (t1 + t2) * math.sin(a)
        assert model.alpha_rate(a, [t1, t2]) == pytest.approx(want, rel=1e-12, abs=1e-15)


def test_params_are_the_reports() -> None:
    p = model.params()
    assert (p.r, p.l5, p.l0) == pytest.approx((R, L5, L0))
    assert p.wheel_rate_limit == pytest.approx(1.0 / 0.040)
    assert p.wheel_torque_limit == pytest.approx(0.1165)
    assert p.gearhead == pytest.approx(3249 / 169)


def test_chassis_pose_heading_and_distance() -> None:
    # eq. 3: th6 = th5 - alpha; the chassis reference point is l0 behind the carrier
    x6, y6, th6 = model.chassis_pose([0.0, 1.0], [0.0, -2.0], [math.pi / 2, 0.3], [0.0, 0.5])
    np.testing.assert_allclose(th6, [math.pi / 2, -0.2])
    np.testing.assert_allclose(np.hypot(x6 - [0.0, 1.0], y6 - [0.0, -2.0]), [L0, L0])
    assert y6[0] == pytest.approx(-L0)   # Fig. 22: behind the carrier, which faces +y


def test_motor_speeds_and_wheel_rates_are_inverse() -> None:
    for a in ALPHAS:
        thd = np.array([7.0, -3.0])
        wm = model.motor_speeds(a, thd)
        np.testing.assert_allclose(model.wheel_rates(a, wm), thd, rtol=1e-10)
        # eqs. 41/72 with the 1:1 DWT: w_m1 = -thd1 - alpha_dot, w_m2 = thd2 - alpha_dot
        ad = model.alpha_rate(a, thd)
        np.testing.assert_allclose(wm, [-thd[0] - ad, thd[1] - ad], rtol=1e-10)


def test_energy_is_conserved_without_torque() -> None:
    # model-facts.md: with tau = 0 and the full model, 1/2 thd^T I thd is constant
    s = model.initial_state()
    s[2:4] = [20.0, 5.0]
    e0 = 0.5 * s[2:4] @ inertia_eq108(s[7]) @ s[2:4]
    assert model.kinetic_energy(s) == pytest.approx(e0, rel=1e-9)
    for _ in range(2000):
        s = model.plant_step(s, [0.0, 0.0], 1e-3)
    assert abs(s[7]) > 0.1   # alpha did move, so C mattered
    e1 = 0.5 * s[2:4] @ inertia_eq108(s[7]) @ s[2:4]
    # the report's 6-digit coefficients leave a ~1e-5 relative drift; C = 0 gives ~36 %
    assert e1 == pytest.approx(e0, rel=1e-4)


def test_paper_gain_for_the_step() -> None:
    # §3.6: rho = 2.78 keeps the step within the torque limit; tau(0) = rho I(0) [25, 25]
    xd, tau = model.wheel_torque("paper", 2.78, 0.0, [0.0, 0.0], [1.0, 0.0])
    np.testing.assert_allclose(xd, [25.0, 25.0])
    np.testing.assert_allclose(tau, 2.78 * inertia_eq108(0.0) @ [25.0, 25.0], rtol=1e-9)
    assert max(abs(tau)) <= 0.1165
    _, tau = model.wheel_torque("paper", 3.0, 0.0, [0.0, 0.0], [1.0, 0.0])
    assert max(abs(tau)) == pytest.approx(0.1165)  # saturated


def test_trajectory_durations_from_the_appendix_b_limits() -> None:
    smax, sddmax = 35 / 16, 84 * math.sqrt(5) / 25
    def t_min(a: float, v: float, acc: float) -> float:
        return max(smax * a / v, math.sqrt(sddmax * a / acc))
    assert model.trajectory_duration("step") == pytest.approx(2.0)
    assert model.trajectory_duration("straight") == pytest.approx(t_min(2.0, 1.0, 3.0))
    assert model.trajectory_duration("rotation") == pytest.approx(t_min(2 * math.pi, 5.0, 10.0))
    assert model.trajectory_duration("parking") == pytest.approx(4.0)
    # the circle's limits are on v5 = R s' and R s'' (R 0.5 m, 0.8 m/s, 3.0 m/s^2)
    assert model.trajectory_duration("circle") == pytest.approx(
        t_min(2 * math.pi, 0.8 / 0.5, 3.0 / 0.5))
    ref = model.trajectory_reference("straight", [0.0, model.trajectory_duration("straight") / 2])
    assert ref.shape == (2, 4)
    assert ref[1, 0] == pytest.approx(1.0, rel=1e-6)  # peak velocity at u = 1/2


def test_the_virtual_work_torque_map_through_the_binding() -> None:
    """M(alpha)^T from eqs. 41 and 72 with the 1:1 DWT (r/l5 = 0.2, model-facts): at
    alpha = 0, w_m1 = -0.8 thd1 - 0.2 thd2 and w_m2 = 0.2 thd1 + 0.8 thd2, so motor
    torques (1, 1) act on the wheels as (-0.6, 0.6) and (-1, 1) as (1, 1), eqs. 91-92's
    straight-ahead value; motor_torques_virtual_work undoes it at any alpha, and
    motor_torques_by picks a map by name."""
    assert model.wheel_torques_virtual_work(0.0, (1.0, 1.0)) == pytest.approx([-0.6, 0.6])
    assert model.wheel_torques_virtual_work(0.0, (-1.0, 1.0)) == pytest.approx([1.0, 1.0])
    for a in (0.0, 0.7, -2.0):
        tau = np.array([0.02, -0.05])
        back = model.wheel_torques_virtual_work(a, model.motor_torques_virtual_work(a, tau))
        assert back == pytest.approx(tau, abs=1e-15)
        assert model.motor_torques_by("virtual-work", a, tau) == pytest.approx(
            model.motor_torques_virtual_work(a, tau))
    assert model.motor_torques_by("report", 0.3, (1.0, 2.0)) == pytest.approx(
        model.motor_torques((1.0, 2.0)))
    with pytest.raises(ValueError, match="unknown torque map"):
        model.motor_torques_by("energy", 0.0, (1.0, 1.0))
