"""The five reference inputs of Appendix B on the firmware ELF in the simulated robot
(`dwt hil`), each compared with `dwt sim` at the same settings (paper controller, the
trajectory's default rho, period 50 ms, full dynamics), over the trajectory's duration.

Three comparisons per run:
 1. the firmware's own estimate of the planet-carrier path (telemetry x5, y5, what `dwt
    hil` logs) against where the simulated robot really is (--trace-csv, 1 kHz). Tight:
    10 mm + 2 % of the path length. Only encoder quantization (one count is 2 pi / (512 x
    19.2) rad of motor shaft) and the firmware's 50 ms float32 pose update separate them;
    measured <= 4.4 mm on all five runs (parking) on 2026-12-13.
 2. the simulated robot's true motion against the same reference input in `dwt sim`.
    `dwt sim` applies the controller's wheel torques exactly; the firmware turns them into
    motor voltages (eqs. 133-136) with V_emf from the rotor speed measured over the last
    period, and the motor current follows V - K_emf phid. The bounds are the requirement
    that this voltage layer cost no tracking: the true path may leave the reference path
    by at most what `dwt sim` does plus 10 mm (the encoder and the pose estimate), the
    heading by what `dwt sim` does plus the drift one PWM count can cause before V_f
    trims it (see pwm_heading_drift), and each wheel rate may differ from `dwt sim`'s by
    at most 10 % of the 25 rad/s limit. (V_f's integral action lets the firmware track
    better than `dwt sim`'s torques: 272 against 334 mm on the step, 55 against 91 on the
    circle when this was set. The bounds had 10 % of the path length and of the heading
    swing more before: a V_tau halved in the firmware then passed on four inputs, path
    errors doubled; now the step, straight and parking inputs fail on it.)

 3. the simulated robot's true motion against `dwt sim --loop firmware`, the same lib
    ControlLoop run natively (in double, on a 1 ms RK4 plant, with the DC motors of
    dynamics.h's dc_motor) instead of as the ELF in simavr (float, 10 kHz plant). Tight:
    the path within 2 mm + 0.3 % of its length, the heading within 0.02 rad, each wheel
    rate within 1 rad/s (4 % of the limit); measured <= 3.3 mm (circle), 0.0062 rad and
    0.24 rad/s (parking) when this was set.

Time alignment: the trace's fw_steps column counts the firmware's control steps (GPIOR0
markers); the telemetry frame of step k was computed in marker k + 1, so the run's t = 0
maps to a known simulated time."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Sequence, Tuple

import numpy as np
import pytest

from dwt import model
from dwt.csvlog import read_run

import simrobot

KINDS = ("step", "straight", "rotation", "circle", "parking")
PWM_TOP = 255  # Timer0 8-bit PWM (firmware/pins.h kPwmTop)
RATE_TOL = 0.10 * 25.0  # [rad/s] 10 % of the wheel-rate limit (report §3.6)


def pwm_heading_drift() -> float:
    """[rad/s] The turn rate one 8-bit PWM count (battery / 255) on one motor gives at
    steady state: rotor speed step / K_emf, over the gearhead to the wheel, times r / l5
    (eq. 8). The torque law's correction of such an error is below one count; the firmware
    carries each step's rounding into the next (motor_driver.cpp), so the mean error is
    smaller, but one count held for a while is the most the quantization can do."""
    p, m = model.params(), model.motor_params()
    wheel = m["battery"] / PWM_TOP / m["k_emf"] / p.gearhead
    return p.r / p.l5 * wheel


def _dwt(args, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dwt", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=simrobot.REPO)


def trace_offset(hil: dict, tr: np.ndarray, T: float) -> float:
    """Simulated time of the run's t = 0, from the control-step count (module docstring)."""
    offs = [tr["t_s"][j] - t for st, t in zip(hil["step"], hil["t_s"]) if 0 < t <= T
            for j in [np.searchsorted(tr["fw_steps"], st + 1)] if j < len(tr)]
    assert offs, "no telemetry frame of the run matched the trace"
    return float(np.median(offs))


def estimate_error(hil: dict, tr: np.ndarray, T: float) -> np.ndarray:
    """[m] The firmware's planet-carrier estimate (telemetry x5, y5) off the true one (the
    trace) at each frame of the run up to T."""
    off = trace_offset(hil, tr, T)
    th = hil["t_s"]
    m = th <= T
    return np.hypot(hil["x5_m"][m] - np.interp(th[m] + off, tr["t_s"], tr["x5_m"]),
                    hil["y5_m"][m] - np.interp(th[m] + off, tr["t_s"], tr["y5_m"]))


@pytest.mark.parametrize("kind", KINDS)
def test_reference_input_matches_dwt_sim(elf: Path, kind: str, tmp_path: Path) -> None:
    hil_csv, sim_csv, trace_csv = tmp_path / "hil.csv", tmp_path / "sim.csv", tmp_path / "tr.csv"
    r = _dwt(["hil", "--trajectory", kind, "--period-ms", "50", "--out", str(hil_csv),
              "--elf", str(elf), "--simulator", str(simrobot.SIM),
              "--sim-arg=--trace-csv", f"--sim-arg={trace_csv}",
              "--sim-arg=--trace-hz", "--sim-arg=1000"])
    assert r.returncode == 0, r.stderr[-2000:]
    r = _dwt(["sim", "--trajectory", kind, "--period-ms", "50", "--out", str(sim_csv)])
    assert r.returncode == 0, r.stderr[-2000:]
    hil, ref = read_run(hil_csv), read_run(sim_csv)
    tr = np.genfromtxt(trace_csv, delimiter=",", names=True)
    T = model.trajectory_duration(kind)

    off = trace_offset(hil, tr, T)

    def true_at(col: str, t: np.ndarray) -> np.ndarray:
        return np.interp(t + off, tr["t_s"], tr[col])

    length = float(np.sum(np.hypot(np.diff(ref["x5_m"]), np.diff(ref["y5_m"]))))

    # 1. the firmware's estimate against the truth
    est = estimate_error(hil, tr, T)
    tol_est = 0.010 + 0.02 * length
    assert est.max() <= tol_est, f"estimate off the true path by {est.max()*1e3:.1f} mm"

    # 2. the truth against the reference, compared with how well `dwt sim` tracks it
    ts = ref["t_s"]
    n = ts <= T
    xr, yr, thr = ref["x5_ref_m"][n], ref["y5_ref_m"][n], ref["th5_rad"][n]
    sim_path = np.hypot(ref["x5_m"][n] - xr, ref["y5_m"][n] - yr).max()
    hil_path = np.hypot(true_at("x5_m", ts[n]) - xr, true_at("y5_m", ts[n]) - yr).max()
    # Reference heading: integrated w5_ref (the reference input), like x5_ref, y5_ref.
    th_ref = ref["th5_rad"][0] + np.concatenate(
        ([0.0], np.cumsum(0.5 * (ref["w5_ref_radps"][n][1:] + ref["w5_ref_radps"][n][:-1])
                          * np.diff(ts[n]))))
    sim_head = np.abs(thr - th_ref).max()
    hil_head = np.abs(true_at("th5_rad", ts[n]) - th_ref).max()
    rate = max(np.abs(true_at(c, ts[n]) - ref[c][n]).max() for c in ("thd1_radps", "thd2_radps"))
    tol_path = sim_path + 0.010
    tol_head = sim_head + pwm_heading_drift() * T
    print(f"{kind}: L {length:.2f} m; estimate {est.max()*1e3:.1f} mm; tracking: path "
          f"{hil_path*1e3:.0f} mm (dwt sim {sim_path*1e3:.0f}, bound {tol_path*1e3:.0f}), "
          f"heading {hil_head:.3f} rad (dwt sim {sim_head:.3f}, bound {tol_head:.3f}); "
          f"wheel rate vs dwt sim {rate:.2f} rad/s")
    assert hil_path <= tol_path, f"true path {hil_path*1e3:.0f} mm off the reference"
    assert hil_head <= tol_head, f"true heading {hil_head:.3f} rad off the reference"
    assert rate <= RATE_TOL, f"wheel rate off dwt sim by {rate:.2f} rad/s"

    # 3. the truth against the firmware's loop simulated natively
    loop_path, loop_head, loop_rate = loop_deviation(kind, tmp_path, tr, off, T)
    print(f"{kind}: against dwt sim --loop firmware: path {loop_path*1e3:.1f} mm, heading "
          f"{loop_head:.4f} rad, wheel rate {loop_rate:.3f} rad/s")
    assert loop_path <= 0.002 + 0.003 * length
    assert loop_head <= 0.02
    assert loop_rate <= 1.0


def loop_deviation(kind: str, tmp_path: Path, tr: np.ndarray, off: float, T: float,
                   extra: Sequence[str] = ()) -> Tuple[float, float, float]:
    """Comparison 3: the simulated robot's true motion (trace `tr`, the run's t = 0 at
    `off`) against `dwt sim --loop firmware` with the same `extra` options, up to T: the
    largest path [m], heading [rad] and wheel-rate [rad/s] differences."""
    loop_csv = tmp_path / "loop.csv"
    r = _dwt(["sim", "--trajectory", kind, "--period-ms", "50", "--loop", "firmware",
              "--out", str(loop_csv), *extra])
    assert r.returncode == 0, r.stderr[-2000:]
    lp = read_run(loop_csv)
    tl = lp["t_s"]
    m = tl <= T

    def true_at(col: str) -> np.ndarray:
        return np.interp(tl[m] + off, tr["t_s"], tr[col])

    path = np.hypot(true_at("x5_m") - lp["x5_m"][m], true_at("y5_m") - lp["y5_m"][m]).max()
    head = np.abs(true_at("th5_rad") - lp["th5_rad"][m]).max()
    rate = max(np.abs(true_at(c) - lp[c][m]).max() for c in ("thd1_radps", "thd2_radps"))
    return float(path), float(head), float(rate)
