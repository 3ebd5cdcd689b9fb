"""Gear backlash in the simulated robot (--backlash DEG, sim/backlash.h): the free play at
each gearhead output between the encoder (on the rotor) and the wheels. Checked here
against the physics, not against the simulator's own numbers: the encoder-implied wheel
angle error against the play turned into wheel angle through the DWT kinematics (eqs. 41,
72, 103, written out below), the free flight across the play against the DC motor's own
equation, and the firmware's feedback monitor against false trips.

Realistic play: maxon's GP 22 A catalogue data give about 1 degree of average no-load
backlash for a two-stage head (recalled from the catalogue, not found in the sources
searched); the report's DWT adds its own 1:1 gears, so 1 degree per motor is the low end
of what the robot has and 3 degrees a generous one."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pytest

from dwt import link, model
from dwt.csvlog import read_run

import simrobot
from test_feedback import REVERSED, SILENT, STALLED
from test_reference_inputs import KINDS, _dwt, estimate_error

REALISTIC_DEG = 1.0
# maxon RE-max 21 rotor inertia, the figure sim/backlash.h assumes (not found in the
# sources searched; the order of maxon's 21-22 mm ironless rotors) [kg m^2].
ROTOR_INERTIA = 0.88e-7
TRACE_DIGIT = 1e-7  # the trace prints the gaps to 7 decimals [rad]
MONITOR_BITS = SILENT[1] | SILENT[2] | REVERSED[1] | REVERSED[2] | STALLED  # bits 11-15


def hil_run(elf: Path, tmp: Path, kind: str, backlash: Optional[float],
            trace_hz: Optional[float] = None, extra: Sequence[str] = (),
            controller: Optional[str] = None) -> Tuple[object, Dict, Dict, Optional[Dict]]:
    """`dwt hil --trajectory kind` (--controller, if given) with --backlash (None: the
    option left out) and other simulator options `extra`; returns the process, the
    simulator's summary, the CSV columns and the trace columns."""
    csv, summ, trace = tmp / f"{kind}.csv", tmp / f"{kind}.json", tmp / f"{kind}-tr.csv"
    sim = ["--summary", str(summ), *extra]
    if backlash is not None:
        sim += ["--backlash", f"{backlash:g}"]
    if trace_hz is not None:
        sim += ["--trace-csv", str(trace), "--trace-hz", f"{trace_hz:g}"]
    law = ["--controller", controller] if controller else []
    r = _dwt(["hil", "--trajectory", kind, *law, "--out", str(csv), "--elf", str(elf),
              "--simulator", str(simrobot.SIM), *[f"--sim-arg={a}" for a in sim]])
    assert r.returncode == 0, r.stderr[-2000:]
    tr = np.genfromtxt(trace, delimiter=",", names=True) if trace_hz is not None else None
    return r, json.loads(summ.read_text()), read_run(csv), tr


def path_rms_mm(stdout: str) -> float:
    m = re.search(r"path error RMS ([0-9.]+) mm", stdout)
    assert m, stdout[-500:]
    return float(m.group(1))


def motor_matrix(s: float) -> np.ndarray:
    """M(alpha), w_motor = M thd (gearhead output speeds from the wheel rates), from the
    report: w_m1 = -thd1/N1 - alpha_dot, w_m2 = thd2/N2 - alpha_dot (eqs. 41, 72, the 1:1
    DWT), alpha_dot = (r/l5)(thd2 - thd1) - (r/(2 l0))(thd1 + thd2) sin(alpha) (eq. 103)."""
    p = model.params()
    assert p.n1 == 1 and p.n2 == 1, "written for the report's 1:1 DWT"
    a, q = p.r / p.l5, p.r / (2 * p.l0)
    return np.array([[a - 1 + q * s, q * s - a], [a + q * s, 1 - a + q * s]])


def wheel_error_bound(half_play: float, alpha: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Per wheel, the most the encoder-implied wheel angle can differ from the true one
    when each gap g stays within +-half_play of where it started (the middle): the error
    is e = integral of M^-1(alpha) dg = M^-1(alpha) g - integral of g dM^-1(alpha), so
    |e_i| <= half_play (max row sum of |M^-1| + the row's total variation of M^-1 along
    the run's alpha). Returns both parts: (static, drift)."""
    inv = np.array([np.linalg.inv(motor_matrix(math.sin(a))) for a in alpha])
    static = np.abs(inv).sum(axis=2).max(axis=0)
    drift = np.abs(np.diff(inv, axis=0)).sum(axis=(0, 2))
    return half_play * static, half_play * drift


def test_zero_backlash_is_the_rigid_robot(elf: Path) -> None:
    """--backlash 0: the robot ends exactly where it ends without the option, and the new
    figures are all 0. Driven by the simulated joystick (forward_button1.txt): that run
    is deterministic, all in simulated time, while a host's commands arrive at simulated
    times that depend on the wall clock (a `dwt hil` run is not repeatable to the bit)."""
    data = Path(__file__).resolve().parents[2] / "test" / "data" / "joystick"
    joy = ["--joystick-descriptor", str(data / "freedom24-synthetic.hex"),
           "--joystick-script", str(data / "forward_button1.txt")]
    summaries = []
    for extra in (["--backlash", "0"], []):
        with simrobot.SimRobot(elf, [*joy, *extra], duration=3.2) as robot:
            frames = list(robot.frames())
            summaries.append(robot.summary())
        assert any(f.state == link.STATE_MANUAL and (f.pwm1 or f.pwm2) for f in frames)
    s0, s_none = summaries
    assert s0["plant"] == s_none["plant"]  # every figure of the robot's end state, exactly
    for s in (s0, s_none):
        b = s["backlash"]
        assert b["play_deg"] == 0
        for m in ("motor1", "motor2"):
            assert b[m] == {"free_s": 0, "impacts": 0, "gap_max_rad": 0}
        for w in ("wheel1", "wheel2"):
            assert b[w] == {"error_max_rad": 0, "error_span_rad": 0}


@pytest.mark.parametrize("deg", [1.0, 3.0])
@pytest.mark.parametrize("kind", ["step", "parking", "rotation"])
def test_encoder_error_stays_within_the_play(elf: Path, tmp_path: Path, kind: str,
                                             deg: float) -> None:
    """The step (full torque, then the loop brakes the overshoot), parking (forward and
    back) and the rotation (alpha sweeping, so the bound's drift term counts) reverse the
    motor torque: the gaps cross to the other face, and the encoder error reaches a good
    part of the play's wheel-angle equivalent, never more."""
    _, s, run, tr = hil_run(elf, tmp_path, kind, deg, trace_hz=1000)
    half = math.radians(deg) / 2
    b = s["backlash"]
    static, drift = wheel_error_bound(half, tr["alpha_rad"])
    bound = static + drift
    err = [b["wheel1"]["error_max_rad"], b["wheel2"]["error_max_rad"]]
    print(f"{kind} {deg:g} deg: wheel error max {err[0]:.5f}, {err[1]:.5f} rad "
          f"(bound {bound[0]:.5f}, {bound[1]:.5f}, of which alpha's drift {drift[0]:.5f}, "
          f"{drift[1]:.5f}); free {b['motor1']['free_s']:.3f}, "
          f"{b['motor2']['free_s']:.3f} s; impacts {b['motor1']['impacts']}, "
          f"{b['motor2']['impacts']}")
    for k in range(2):
        m = b[f"motor{k + 1}"]
        assert m["impacts"] >= 2, "the gap never went from one face to the other"
        assert m["gap_max_rad"] == pytest.approx(half, rel=1e-9)  # met a face, not beyond
        assert 0 < m["free_s"] < run["t_s"][-1]
        assert err[k] <= bound[k] * (1 + 1e-9)
        # A good part of the play's reach at a fixed alpha (the drift term is slack for
        # the alpha the run goes through, not something the play must fill).
        assert err[k] >= 0.5 * static[k], "the error never reached half the play's reach"
        # The span (independent of the centred start) is at most twice the bound.
        assert b[f"wheel{k + 1}"]["error_span_rad"] <= 2 * bound[k] * (1 + 1e-9)
    # The trace's gaps stay within the play too.
    assert np.abs(tr["gap1_rad"]).max() <= half + TRACE_DIGIT
    assert np.abs(tr["gap2_rad"]).max() <= half + TRACE_DIGIT


@pytest.mark.parametrize("kind", KINDS)
def test_reference_inputs_run_to_their_end_with_backlash(elf: Path, tmp_path: Path,
                                                         kind: str) -> None:
    """Each reference input with a realistic play (1 degree) under the default controller:
    it runs to its end with no feedback-monitor bit (a motor free in its play moves its
    encoder and not the robot, which the monitor must not take for a fault), and the
    planet-carrier path error RMS (firmware estimate against the reference, as `dwt hil`
    prints it) stays within 10 % + 10 mm of the rigid robot's: the requirement that this
    much play cost little tracking (its encoder error, at most ~0.015 rad of wheel, is
    0.6 mm at r = 40 mm)."""
    (tmp_path / "rigid").mkdir()
    r0, _, run0, tr0 = hil_run(elf, tmp_path / "rigid", kind, None, trace_hz=1000)
    r1, s1, run1, tr1 = hil_run(elf, tmp_path, kind, REALISTIC_DEG, trace_hz=1000)
    T = model.trajectory_duration(kind)
    rms0, rms1 = path_rms_mm(r0.stdout + r0.stderr), path_rms_mm(r1.stdout + r1.stderr)
    est0, est1 = estimate_error(run0, tr0, T).max(), estimate_error(run1, tr1, T).max()
    b = s1["backlash"]
    print(f"{kind}: path error RMS {rms0:.2f} mm rigid, {rms1:.2f} mm with {REALISTIC_DEG:g} "
          f"deg; estimate off the true path {est0 * 1e3:.1f} / {est1 * 1e3:.1f} mm; free "
          f"{b['motor1']['free_s']:.3f}, {b['motor2']['free_s']:.3f} s; wheel error max "
          f"{b['wheel1']['error_max_rad']:.5f}, {b['wheel2']['error_max_rad']:.5f} rad")
    assert run1["t_s"][-1] >= T - 0.05, f"stopped at {run1['t_s'][-1]:.2f} s of {T:.2f}"
    tripped = [int(f) & MONITOR_BITS for f in run1["faults"] if int(f) & MONITOR_BITS]
    assert not tripped, f"the feedback monitor tripped: faults {tripped[0]:#x}"
    assert b["motor1"]["free_s"] > 0 and b["motor2"]["free_s"] > 0  # the play was there
    assert abs(rms1 - rms0) <= 0.10 * rms0 + 10.0
    # The firmware's dead reckoning: the encoders overstate each wheel's angle by at most
    # the play's reach (test above, ~0.015 rad at 1 degree), r x that = 0.6 mm per wheel
    # at a time, but the error is integrated into the pose through the heading; 5 mm more
    # than the rigid robot's estimate error is the requirement.
    assert est1 <= est0 + 0.005, f"estimate off the true path by {est1 * 1e3:.1f} mm"


def first_index(mask: np.ndarray) -> int:
    hits = np.flatnonzero(mask)
    assert hits.size, "never"
    return int(hits[0])


def crossing_time(gap_at_rotor: float, volts: float) -> float:
    """From rest, a constant voltage V: J w' = K (V - K w) / R (no friction, the default),
    so w = (V/K)(1 - e^(-t/tau)), tau = J R / K^2, and the angle (V/K)(t - tau(1 -
    e^(-t/tau))); solved for the gap by bisection."""
    m = model.motor_params()
    k, r = m["k_tau"], m["resistance"]
    assert m["k_emf"] == k
    tau, w_inf = ROTOR_INERTIA * r / k ** 2, abs(volts) / k

    def angle(t: float) -> float:
        return w_inf * (t - tau * (1 - math.exp(-t / tau)))

    lo, hi = 0.0, 1.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if angle(mid) < gap_at_rotor else (lo, mid)
    return 0.5 * (lo + hi)


def test_free_flight_across_the_play_matches_the_motor_equation(elf: Path,
                                                                tmp_path: Path) -> None:
    """The run starts at rest with each gap in the middle of its play: the first control
    step's voltage (held for 50 ms) turns the rotors alone, no torque reaches the robot,
    until a rotor meets its face after half the play (x G at the rotor). That time from
    the first non-zero voltage, read in a 10 kHz trace (one row per plant step), must match
    the DC motor's equation from rest within 2 plant steps."""
    deg = 3.0
    _, s, _, tr = hil_run(elf, tmp_path, "step", deg, trace_hz=10000)
    half = math.radians(deg) / 2
    G = model.params().gearhead
    dt = float(np.median(np.diff(tr["t_s"])))
    assert dt == pytest.approx(1e-4, rel=1e-3)
    results: List[Tuple[float, float, int]] = []
    for k in (1, 2):
        v, gap = tr[f"v{k}_V"], tr[f"gap{k}_rad"]
        on = first_index(np.abs(v) > 0)
        hit = first_index(np.abs(gap) >= half - TRACE_DIGIT)
        # Premises: one voltage from the start to the impact, in the gap's direction,
        # and the robot not moving until the first impact.
        assert np.all(v[on:hit + 1] == v[on]), "the voltage changed during the flight"
        assert np.sign(gap[hit]) == np.sign(v[on])
        results.append(((hit - on) * dt, crossing_time(half * G, v[on]), hit))
    first = min(results, key=lambda x: x[2])[2]
    assert np.all(tr["thd1_radps"][:first] == 0) and np.all(tr["thd2_radps"][:first] == 0)
    for k, (measured, predicted, _) in enumerate(results, 1):
        print(f"motor {k}: crossing {measured * 1e3:.2f} ms in the simulator, "
              f"{predicted * 1e3:.2f} ms from the motor equation ({measured / dt:.0f} steps)")
    # The motor that met its face first crossed with the robot still: the formula holds.
    measured, predicted, _ = min(results, key=lambda x: x[2])
    assert abs(measured - predicted) <= 2 * dt
