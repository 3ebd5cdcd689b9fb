"""The §3.6 simulation: CSV schema, end poses from the Appendix B parameters, limits."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from dwt import csvlog, sim

TAU_LIMIT = 0.1165   # §3.6
RATE_LIMIT = 25.0    # §3.6: 1.0 m/s / 0.040 m
R = 0.040            # §3.6: wheel radius [m]
PERIOD = 0.05        # the default control period [s] (SimOptions.period_ms)
KINDS = ["step", "straight", "rotation", "circle", "parking"]


def paper_law_distance(v5_ref: Callable[[float], float], rho: float, end: float) -> float:
    """y5 - y5(0) at `end` of the discrete paper law on a straight run, written out by hand.
    Both wheels turn alike, so alpha stays 0 (eq. 103) and C thd = 0 (eq. 109 at alpha = 0):
    tau = rho I(0) (x_d - thd_k) held over each period and I(0) thdd = tau give a constant
    thdd = rho (x_d - thd_k) within it, x_d = v5_d(k T) / r; y5 is r times the integral of
    thd (eq. 114), exact for a rate linear within each period."""
    thd = y = 0.0
    k = 0
    while k * PERIOD < end - 1e-12:
        h = min(PERIOD, end - k * PERIOD)
        acc = rho * (v5_ref(k * PERIOD) / R - thd)
        y += R * (thd * h + acc * h * h / 2)
        thd += acc * h
        k += 1
    return y


@pytest.fixture(scope="module")
def runs() -> dict:
    return {k: sim.simulate(sim.SimOptions(k)) for k in KINDS}


def end(res: sim.SimResult, name: str) -> float:
    return float(res.column(name)[-1])


@pytest.mark.parametrize("kind", KINDS)
def test_limits_and_columns(runs: dict, kind: str, tmp_path: Path) -> None:
    res = runs[kind]
    assert res.data.shape[1] == 20
    out = tmp_path / "run.csv"
    csvlog.write_array(out, res.data)
    assert csvlog.header_of(out) == list(csvlog.COLUMNS)
    run = csvlog.read_run(out)
    assert run.data.shape == res.data.shape
    assert np.all(np.abs(run["tau1_Nm"]) <= TAU_LIMIT + 1e-12)
    assert np.all(np.abs(run["tau2_Nm"]) <= TAU_LIMIT + 1e-12)
    assert np.all(np.abs(run["thd1_ref_radps"]) <= RATE_LIMIT + 1e-9)
    assert res.summary.peak_tau1 <= TAU_LIMIT + 1e-12
    # duration = trajectory duration + 1 s, rows every 10 ms from t = 0
    t = run["t_s"]
    assert t[0] == 0.0
    from dwt import model
    assert t[-1] == pytest.approx(model.trajectory_duration(kind) + 1.0, abs=1e-3)
    assert np.allclose(np.diff(t)[:-1], 0.01) and 0 < np.diff(t)[-1] <= 0.01 + 1e-12
    # initial pose, Fig. 22
    assert (run["x5_m"][0], run["y5_m"][0], run["th5_rad"][0], run["alpha_rad"][0]) == \
        pytest.approx((0.0, 0.0, math.pi / 2, 0.0))


def test_step_ends_two_metres_along_y(runs: dict) -> None:
    r = runs["step"]
    assert end(r, "y5_ref_m") == pytest.approx(2.0, abs=1e-6)   # 1.0 m/s for 2 s
    # B.1: v5_d = 1.0 m/s while t < 2 s, then 0; the run ends 1 s later. The torque stays
    # within the limit (the peak is checked below): the loop is paper_law_distance's.
    distance = paper_law_distance(lambda t: 1.0 if t < 2.0 else 0.0, 2.78, end(r, "t_s"))
    assert end(r, "y5_m") == pytest.approx(distance, rel=1e-9)
    assert 1.9 < distance < 2.0   # the lag the 1 s of rest has not made up yet
    assert abs(end(r, "x5_m")) < 1e-3
    # rho = 2.78 uses the torque budget: tau(0) = rho (I11 + I12)(0) x 25 rad/s (eq. 108)
    want = 2.78 * (0.751213 + 0.170970 + 0.576631 + 0.170970) * 1e-3 * 25.0
    assert r.summary.peak_tau1 == pytest.approx(want, rel=1e-3)
    assert r.summary.peak_tau1 <= TAU_LIMIT


def test_straight_ends_two_metres_along_y(runs: dict) -> None:
    r = runs["straight"]
    # B.2: 2.0 m on the 4-5-6-7 polynomial s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7, its
    # duration set by the 1.0 m/s and 3.0 m/s^2 limits (max s' = 35/16, max s'' = 84 sqrt 5
    # / 25); rho = 10
    span = max(35 / 16 * 2.0 / 1.0, math.sqrt(84 * math.sqrt(5) / 25 * 2.0 / 3.0))

    def v5_ref(t: float) -> float:
        u = t / span
        return 2.0 * 140 * (u * (1 - u)) ** 3 / span if 0 <= t <= span else 0.0
    want = paper_law_distance(v5_ref, 10.0, end(r, "t_s"))
    assert end(r, "y5_m") == pytest.approx(want, rel=1e-9)
    assert want == pytest.approx(2.0, abs=1e-6)   # a DC gain of 1: the whole 2 m
    assert abs(end(r, "x5_m")) < 1e-3
    assert end(r, "th5_rad") == pytest.approx(math.pi / 2, abs=1e-3)
    assert np.max(r.column("v5_ref_mps")) == pytest.approx(1.0, rel=1e-3)


def test_rotation_turns_once_on_the_spot(runs: dict) -> None:
    r = runs["rotation"]
    assert end(r, "th5_rad") == pytest.approx(math.pi / 2 + 2 * math.pi, abs=0.01)
    assert math.hypot(end(r, "x5_m"), end(r, "y5_m")) < 1e-3
    # §3.6: rotating the carrier needs much less torque than the straight path
    assert r.summary.peak_tau1 < 0.3 * sim.simulate(sim.SimOptions("straight")).summary.peak_tau1


def test_circle_returns_near_start(runs: dict) -> None:
    r = runs["circle"]
    assert math.hypot(end(r, "x5_ref_m"), end(r, "y5_ref_m")) < 1e-6
    assert math.hypot(end(r, "x5_m"), end(r, "y5_m")) < 0.02
    # a left circle of radius 0.5 m from (0, 0) heading +y: centre (-0.5, 0)
    d = np.hypot(r.column("x5_ref_m") + 0.5, r.column("y5_ref_m"))
    np.testing.assert_allclose(d, 0.5, atol=1e-6)
    assert end(r, "th5_rad") == pytest.approx(math.pi / 2 + 2 * math.pi, abs=0.02)


def test_parking_moves_one_metre_each_way(runs: dict) -> None:
    r = runs["parking"]
    assert end(r, "x5_ref_m") == pytest.approx(1.0, abs=1e-3)  # B.5: dx = +1 m
    assert end(r, "y5_ref_m") == pytest.approx(1.0, abs=1e-3)
    assert math.hypot(end(r, "x5_m") - end(r, "x5_ref_m"),
                      end(r, "y5_m") - end(r, "y5_ref_m")) < 0.1


def test_computed_torque_beats_the_paper_law_on_the_circle() -> None:
    # §3.6: the feedback law underestimates the torque for alpha_dot (C); adding C x and
    # the feed-forward must shrink the path error
    paper = sim.simulate(sim.SimOptions("circle", controller="paper")).summary
    ct = sim.simulate(sim.SimOptions("circle", controller="computed-torque")).summary
    assert ct.max_path_error < 0.5 * paper.max_path_error


def test_continuous_and_finer_steps_agree_with_discrete_trend() -> None:
    cont = sim.simulate(sim.SimOptions("straight", period_ms=None))
    fine = sim.simulate(sim.SimOptions("straight", period_ms=None, dt_ms=0.5))
    assert cont.summary.max_path_error == pytest.approx(fine.summary.max_path_error, rel=1e-2)
    # first-order lag of the continuous loop: e -> v/rho at most; 1.0 m/s / 10 = 0.1 m
    assert cont.summary.max_path_error < 0.1
    # the 50 ms zero-order hold lags on top of that
    discrete = sim.simulate(sim.SimOptions("straight"))
    assert discrete.summary.max_path_error > cont.summary.max_path_error
    # §3.6: part of the circle's deviation comes from C (the law does not compensate it);
    # without C in the plant it is smaller
    lin = sim.simulate(sim.SimOptions("circle", dynamics="linearized"))
    full = sim.simulate(sim.SimOptions("circle"))
    assert lin.summary.max_path_error < full.summary.max_path_error


def test_a_ten_second_continuous_run_is_sampled_to_its_end() -> None:
    # (How fast it runs is for a benchmark, not a test.) 10 s every 10 ms from t = 0: 1001
    # rows; the circle (8.59 s by B.4's limits) is over and the continuous loop's pole at
    # -rho = -10/s has had 1.4 s: the wheels stand still, the carrier back at the start
    # having turned once.
    res = sim.simulate(sim.SimOptions("circle", duration=10.0, period_ms=None))
    assert res.duration == 10.0
    np.testing.assert_allclose(res.column("t_s"), np.arange(1001) * 0.01, atol=1e-9)
    assert np.abs([end(res, "thd1_radps"), end(res, "thd2_radps")]).max() < 1e-3
    assert math.hypot(end(res, "x5_m"), end(res, "y5_m")) < 0.02
    assert end(res, "th5_rad") == pytest.approx(math.pi / 2 + 2 * math.pi, abs=0.02)


def test_refused_options() -> None:
    with pytest.raises(sim.SimError):
        sim.simulate(sim.SimOptions("straight", rho=30.0, period_ms=50.0))  # rho T >= 1
    with pytest.raises(sim.SimError):
        sim.simulate(sim.SimOptions("straight", period_ms=12.5, dt_ms=1.0))
    with pytest.raises(sim.SimError):
        sim.simulate(sim.SimOptions("nowhere"))


@pytest.mark.parametrize("kw", [
    dict(duration=4294972.296),   # 2**32 + 5000 steps of 1 ms: was 5000 steps (5 s)
    dict(sample_ms=4294967306.0),  # 2**32 + 10 steps: was 10 (10 ms)
    dict(period_ms=None, sample_ms=4294967306.0),
    dict(duration=1e9),
    dict(dt_ms=1e-300),
    dict(dt_ms=1e-320, period_ms=None),
    dict(sample_ms=1e300),
    dict(period_ms=2.0, dt_ms=1e-9),   # 2e9 steps per control period
    dict(duration=math.inf), dict(sample_ms=math.inf),
])
def test_counts_beyond_int32_and_non_finite_values_are_refused(kw: dict) -> None:
    with pytest.raises(sim.SimError):
        sim.simulate(sim.SimOptions("step", **kw))


def test_too_many_rows_are_refused_with_the_way_out() -> None:
    # 20000 s every 10 ms: 2,000,000 samples and more, above the 1,000,000-row maximum
    with pytest.raises(sim.SimError, match=r"more than 1000000.*--sample-ms"):
        sim.simulate(sim.SimOptions("step", duration=20000.0))
    # just within int32 (2**31 - 1 = 2147483647 steps of 1 ms) but far too many rows
    with pytest.raises(sim.SimError, match="rows"):
        sim.simulate(sim.SimOptions("step", duration=2147483.0))


def test_the_cli_refuses_them_as_usage_errors(tmp_path: Path) -> None:
    from conftest import run_dwt
    out = tmp_path / "w.csv"
    for extra in (["--duration", "4294972.296"], ["--sample-ms", "4294967306"],
                  ["--duration", "1e9"], ["--dt-ms", "1e-300"], ["--sample-ms", "1e300"],
                  ["--duration", "20000"]):
        r = run_dwt(["sim", "--trajectory", "step", "--out", str(out), *extra])
        assert r.returncode == 2 and "Traceback" not in r.stderr, (extra, r.stderr)
        assert r.stderr.startswith("dwt sim: error:") and not out.exists()



@pytest.mark.parametrize("kw", [
    dict(joint_viscous=100.0),                          # within --joint-viscous' [0, 100]
    dict(loop="firmware", joint_viscous=10.0),
    dict(loop="firmware", motor_viscous=1.0),           # within --motor-viscous' [0, 100]
])
def test_a_run_that_diverges_is_refused_not_summarized(kw: dict, tmp_path: Path) -> None:
    # Friction this stiff makes the 1 ms RK4 step unstable: the rows went NaN, and the
    # summary line said "path error RMS nan mm, max 0.00 mm" with exit 0.
    with pytest.raises(sim.SimError, match=r"diverged at t = .*\(--dt-ms\)"):
        sim.simulate(sim.SimOptions("straight", **kw))
    from conftest import run_dwt
    out = tmp_path / "d.csv"
    out.write_text("an earlier run\n")
    args = ["sim", "--trajectory", "straight", "--out", str(out)]
    for k, v in kw.items():
        args += [f"--{k.replace('_', '-')}", str(v)]
    r = run_dwt(args)
    assert r.returncode == 2 and "diverged" in r.stderr and "nan" not in r.stdout, r.stderr
    assert out.read_text() == "an earlier run\n"
