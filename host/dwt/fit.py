"""`dwt fit`: the motor constants R [ohm] and K_emf [V s/rad] (= K_tau [N m/A]) of both
motors from firmware logs, by least squares on the DC motor equation (report §4, eqs.
133-136 without the feedback term): V = R i + K_emf phid, i.e. |V - K_emf phid| = R |i|.

What a firmware log row j holds (docs/design.md, firmware/control_task.cpp, control_loop):

- pwm1/pwm2: the signed compare value step j wrote, in effect from step j on (from t_j
  plus the step's work, ~2.2 ms in the simulator, when the firmware writes it: row j+1's
  step_cycles, drive_delays; the electrical fit needs only the side); the terminal
  voltage is V = pwm/255 x battery (the DRV8801 averages the PWM; pwm 0 while running is
  the brake, V = 0; a saturated pwm is still a known voltage). While the loop is Idle the
  bridge sleeps (coasting: zero current whatever the speed): no voltage is known then.
- thd1/thd2_radps: the wheel rates the firmware computed from the encoder counts of the
  period [t_{j-1}, t_j] at the alpha the period started with (alpha of row j-1). The
  period's mean rotor speed is therefore m_j = gearhead x model.motor_speeds(alpha_{j-1},
  thd_j): what the encoders counted, with the kinematics of the library.
- i1/i2_A: the current MAGNITUDE (VPROPI, no sign), sampled by the ADC near t_j: its
  Timing, the instant and the side of the nearest voltage step it was sampled on, is by
  default the firmware's (firmware_timings; "When the currents are read" below), and a
  sample that misses clearly on its motor's side but fits better on the other takes the
  other (the simulator's motor 1 falls on the other side in ~12 % of the steps). The
  firmware truncates twice (10-bit ADC, ~4.88 mA per LSB, then
  whole mA), so a reading is on average half an LSB plus half a mA low: `current_offset`
  adds that back. A reading at ADC full scale (clipped) is left out.

The equations. Each current sample j is an instant equation V_j - K w(t_j) = s_j R |i_j|
with an unknown sign s_j = +-1. The speed at an instant is not measured, the mean over a
period is; the speed is smooth within a period (its slope jumps at each step with the
voltage, so interpolating period means across t_j would be biased by a fraction of a
period's speed change), and the trapezoid rule w(t_{j-1}) + w(t_j) = 2 m_j turns two
consecutive samples into one equation, linear in (K, R) once the signs are known:

    (V_{j-1} + V_j) / 2 = K m_j + R (s_{j-1} |i_{j-1}| + s_j |i_j|) / 2.

(With a reading offset f of the Timing the instants move by f periods and m_j becomes the
matching blend of two period means, see `samples`.) The signs and sides come from the
instant equations with w(t_j) ~ (m_j + m_{j+1}) / 2 under the current estimate (they
matter only where |i| is well above zero, where |V - K w| is large): a coarse log grid
over (R, K) for the start, then alternating least squares (assign, solve, repeat), with
the equations beyond TRIM_SIGMAS x 1.4826 MAD of the residuals left out, until the
assignment and the kept set stop changing. The reported standard errors come from the
residual, with the correlation of neighbouring equations (they share a sample) included.

When the currents are read (firmware_timings). The reading offset is not fitted:
shifting the sampling instant changes the speed by about acceleration x shift, the
acceleration follows the current, so a shift trades off against R and the residual cannot
tell them apart; it has to come from what the firmware and the ADC do. One ADC serves
both channels: each sense_poll (motor_driver.cpp) stores the finished conversion and
starts the other channel's, polled at the start of step j (t_j) and again right after
motor::drive wrote the step's compare value (t_j + d_j T, d_j from the next row's
step_cycles, drive_delays; ~0.22 at 10 ms, ~0.044 at 50 ms). An ATmega328P samples and
holds the input 1.5 ADC clocks (12 us at the firmware's 125 kHz) after a conversion
starts (datasheet, ADC chapter; the simulator models it, sim/adc_hold.h), so the value
read at a poll is that of the poll before: motor 2's of t_j, under row j-1's compare
value (Timing 0, before), motor 1's of t_{j-1} + d_{j-1} T, the instant step j-1 wrote
its compare value (Timing "-1+d", per row, before). Before, not after: OCR0A/B are
double-buffered (phase-correct PWM takes them at the next TOP, every 32 us) and the
winding current then follows with L/R, so ~15-20 us after the write the current is
still mostly that of row j-2's value; the simulator, without the buffering and the
inductance, takes the new one up at its next 100 us plant step, before the sample in
~18 % of the steps (those samples fit the other side). A log without step_cycles gives no
d: offset 0 with the side fitted, as before. --timing overrides either motor's. d comes
from the step's whole length, ~0.1 ms beyond the write (the telemetry frame): the sample
is placed ~1 % of a 10 ms period late. With the old default (offset 0 for both) on the
simulator's logs (10 ms, circle and parking), motor 1's RMS residual doubled (0.0380 V
against 0.0194 V) and R came 16.0737 +- 0.0266 ohm against 15.9624 +- 0.0102 (16).

Friction (fit_friction; the report's §5, "modeling friction and dissipative forces"). With
K_tau, R, the timing and the sense of the electrical fit (params.h's, offset 0, before,
when that is refused), each current sample j gives the mechanical balance at the rotor

    K_tau i(t_j) - tau_need(t_j) = c sign(phid) + b phid,    phid = w(t_j),

tau_need the rotor torque the motion needs: the wheel torques I(alpha) thdd + C(alpha,
thd) thd (eqs. 105-109, through the binding) mapped to the motors by eqs. 91-92
(model.motor_torques) and divided by the gearhead, as the simulator and the firmware map
them the other way. The wheel rates of rows j and j+1 are the means of the periods either
side of t_j: thd(t_j) ~ their mean, thdd(t_j) ~ their difference over t_{j+1} - t_j (a
central difference: exact for a speed linear within each period, and it is the mean of
the accelerations just before and just after t_j, where the voltage steps; a one-sided
difference would lag or lead by half a period, and fitting a smoother through the rates
would spread each step's jump over several rows). Exactly, the difference of two period
means is the acceleration weighted by the triangle 1 - |t - t_j| / T over t_j +- T, and
the current is weighted so too (_current_at_rows): the sample moved to t_j- (its side's
voltage step undone; a reading at t_j + f T, the Timing's offset, moved back by the
back-EMF K (w(t_j + f T) - w(t_j)) / R), plus the voltage steps of rows j and j-1 at the
instants the firmware wrote them (d T after the row), weighted (1 - d)^2 / 2 and d^2 / 2:
half of row j's step at t_j when d = 0 (logs without step_cycles). The friction's speed
is w(t_j), the mean of the two period means. alpha(t_j) is the row's alpha. The current's sign is
that of V - K_emf w on the sample's side; rows where |V - K_emf w| < SIGN_SIGMAS x the
electrical RMS residual (at least SIGN_FLOOR_V) are left out: there the sign is
unknown, and so is the current to a few mA. Only rows with |phid| > MIN_ROTOR_SPEED are
used: below it the simulator smooths sign() with tanh(phid / 1 rad/s) and a real motor
sticks. c and b by least squares with the outlier trimming of the electrical fit; their
standard errors from the residuals, with the lag-1 correlation of neighbouring rows
(they share a period's mean rate, the differenced encoder steps correlate negatively) at
Newey-West's weight 1/2. Refused (FrictionFit.refused says why) with fewer than
MIN_FRICTION_ROWS rows, or when |phid| hardly varies (std/mean < MIN_SPEED_SPREAD): at one
speed c sign(phid) and b phid are the same column.

What it assumes, and where it is biased:
- the model is the robot: I(alpha) and C as in params.h, an ideal gearhead. Whatever
  else dissipates or drives (gear efficiency, rolling resistance, a slope, the wheels'
  slip; the model has no dissipation, the simulator none besides its motor friction)
  lands in c and b, as a rotor torque of that motor;
- the current is sampled at an instant, the speed averaged over a period: the rate and
  acceleration at t_j are off by O(T^2) of the speed's curvature, the motor friction
  torque is taken at one speed per row;
- the reading's instant is the Timing's (default the firmware's, above): a reading f
  periods off the instant the fit assumes is off by K^2 / R x the rotor's acceleration x
  f T, a torque in step with the acceleration, which the joint fit takes partly as b_J
  (below). Motor 1's reading, 1 - d periods before t_j, is moved to t_j by the back-EMF
  of the interpolated speeds. The voltage step's instant comes from step_cycles, ~1 % of
  a 10 ms period late (the frame the firmware sends after the write);
- the friction is c sign(phid) + b phid exactly: the simulator's tanh differs from
  sign by < 4e-9 above 10 rad/s; a real motor's friction curve (Stribeck, the brushes)
  is fitted by the line that is nearest above the threshold;
- K_tau = K_emf (SI) from the electrical fit: a K off by x % scales c and b by x %, and
  adds x % of the motion torque's share along sign(phid) and phid.
On the simulator's logs (10 ms, step, circle and parking, c = 0.002 N m, b = 2e-6 N m
s/rad) c came within 0.8 % and b within 1.1 standard errors; at 50 ms c within 0.7 %, b within 4 %
(2.2 standard errors: the central difference's curvature error grows as T^2).

Friction at the joint (fit_joint.py, fit_joint_friction). The carrier-chassis joint may
lose torque too: tau_J = -(b_J alphadot + c_J sign(alphadot)) (the simulator's, dynamics.cpp
joint_friction_torques, with tanh(alphadot / 0.01 rad/s) for sign), on the wheels as
tau_J J(alpha), J = the alpha rates of unit wheel rates (eq. 103), so that I thdd + C thd =
the motors' wheel torques + tau_J J. Mapped to the rotors like tau_need, each motor's
balance gains a term, g(alpha) = model.motor_torques(J) / gearhead (both > 0: a joint
torque against alphadot loads both rotors):

    K_tau i_m - tau_need_m = c_m sign(phid_m) + b_m phid_m
                             + g_m (b_J alphadot + c_J sign(alphadot)),

alphadot = J(alpha_j) . (thd_j + thd_{j+1}) / 2 (the central mean rate of tau_need). One
least squares gives (c1, b1, c2, b2, c_J, b_J) from both motors' equations, each motor's
rows selected as fit_friction selects them, and of those the rows where |alphadot| >
ALPHA_RATE_MIN (0.05 rad/s: beyond the encoders' error of alphadot, ~0.02 rad/s at 10 ms,
and the simulator's smoothing). Below it sign(alphadot), and so the joint's Coulomb torque
on each rotor (g c_J, ~5e-5 N m at the simulator's 0.005 N m), is unknown; those rows are
left out, not kept with a zero Coulomb column: kept, that torque lands unmodelled in the
rows where alpha starts or stops moving, and on the simulator's logs (10 ms, circle and
parking) it took c_J to 2.3e-3 of 5e-3 N m (5 standard errors); left out, 4.9e-3. The
motor values then come from fewer rows (about 60 % of fit_friction's there). Outliers
are trimmed per motor as in fit_friction; the standard errors are the sandwich with the
lag-1 terms at Newey-West's 1/2, on the scores summed per log row: both motors' equations
of a row share the wheel rates, and their errors largely cancel in the joint's columns at
10 ms (left out, the joint's standard errors came 2.5x larger). Refused
(JointFrictionFit.refused, saying which run to log) with fewer than MIN_JOINT_ROWS rows
where alpha moves (a straight run: alphadot = -v5 sin(alpha) / l0 ~ 0), speeds too alike,
or when the joint's columns cannot be told from the motors' (fit_joint.separation below
MIN_SEPARATION = 0.15): in a rotation in place alphadot = w5 moves in step with both rotor
speeds, g(alpha) hardly changes, and b_J alphadot and c_J sign(alphadot) are the motors'
columns over again; a circle alone is near it (0.08 on the simulator's logs, where c_J
came 2-3x off). A parking run moves alpha while the carrier drives: 0.27-0.30 alone,
0.32-0.36 with a circle.

What the joint fit assumes, and where it is biased (besides fit_friction's):
- the joint's friction is c_J sign(alphadot) + b_J alphadot; anything else that follows
  alphadot (the chassis' own wheels or caster scrubbing, a cable) is taken as the joint's,
  and a real joint's stiction below ALPHA_RATE_MIN is not seen;
- alpha is the logged one (the firmware's estimate from the encoders, exact in the
  simulator) and J, g the model's; an error of x % in g scales c_J and b_J by x %;
- the motors' model errors that lie along their own columns (a K_tau off by x % puts x %
  of the motion torque there) reach c_J and b_J amplified by up to 1 / separation;
- the motor-only fit (fit_friction, "friction") takes the joint's friction for the
  motors': on the simulator's logs with joint friction alone (b_J = 0.02 N m s/rad, c_J =
  0.005 N m) it found b of -2e-7 and +1.4e-7 N m s/rad, 4 standard errors from 0.
On the simulator's logs (circle and parking, b_J = 0.02, c_J = 0.005, motors c = 0.002,
b = 2e-6; the simulator with the ADC's sample-and-hold, the default Timing), c_J came
5.159e-3 +- 6.20e-4 at 10 ms, 5.168e-3 +- 4.67e-4 at 50 ms; b_J 2.019e-2 +- 2.17e-3 and
2.086e-2 +- 1.16e-3; the joint-aware motors' c within 0.7 %, b within 3.6 % (50 ms;
0.8 % at 10 ms). (With the simulator that converted at the ADCL read and motor 2's
timing given, --timing 0,before --timing 0.22,before: b_J 2.268e-2 +- 2.01e-3 at 10 ms,
1.971e-2 +- 1.2e-3 at 50 ms; with the trace's currents and rates through the same ADC
chain and encoder counts from random phases twelve draws gave 2.019e-2 +- 0.035e-2, the
trace's own balance at t_j 2.003e-2.
Taking motor 2's reading as t_j's, b_J came 6-25 % high in every run: motor 2's
back-EMF drift over 0.22 T, in step with the acceleration.) Without the joint's
friction c_J and b_J within 1 standard error of 0.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from . import csvlog, model

if TYPE_CHECKING:  # fit_joint imports this module's helpers; fit_runs imports it when run
    from .fit_joint import JointFrictionFit

Array = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

PWM_TOP = 255                        # Timer0 phase-correct TOP (firmware/pins.h kPwmTop)
ADC_LSB_A = 5.0 / 1024.0             # [A] 5 V AVcc reference / 1024 counts at 1 V/A (pins.h)
DEFAULT_CURRENT_OFFSET = ADC_LSB_A / 2 + 0.0005   # mean truncation of a reading [A]
DEFAULT_CURRENT_MAX = 1022 * ADC_LSB_A             # readings at/above: clipped ADC [A]
MIN_SAMPLES = 10
# The firmware's step_cycles (the previous step's CPU cycles, saturating at 0xFFFF): how long
# after t_j a step wrote its compare value (drive_delays).
CPU_HZ = 16e6                        # the Uno's clock
STEP_CYCLES_SATURATED = 0xFFFF
# Current sense models (VPROPI, sim/plant.h): the winding current |i| at the reading
# instant ("instant"), or duty x |i| ("filtered": the SENSE resistor carries the current in
# the PWM on-time only and an RC filter averages it; |i| = reading / duty then, from
# readings at MIN_DUTY or more, as a smaller duty magnifies the ADC's steps beyond use).
SENSE_MODELS = ("instant", "filtered")
MIN_DUTY = 0.1
# Faults after which the row's speed or voltage is not what the row says (link.FAULTS).
BAD_FAULTS = (1 << 2) | (1 << 3) | (1 << 4)   # watchdog-reset, overrun, encoder
STATE_IDLE = 0

REQUIRED_COLUMNS: Tuple[str, ...] = (
    "t_s", "step", "state", "faults", "thd1_radps", "thd2_radps", "alpha_rad", "pwm1", "pwm2",
    "i1_A", "i2_A")
TRIM_SIGMAS = 4.0
SWITCH_SIGMAS = 2.5
TRIM_FLOOR_V = 1e-6                  # [V] never trim below (CSV rounding of exact data)
SEPARATOR_ROWS = 3                   # NaN rows between files: never paired across files
SIDES = ("before", "after")


class FitError(RuntimeError):
    """Input that cannot be fitted (missing columns, too few usable samples, ...)."""


def _empty() -> Array:
    return np.empty(0)


@dataclass
class MotorRows:
    """One motor's log rows, files one after the other with NaN rows in between."""
    volts: Array = field(default_factory=_empty)    # [V] of the row's pwm; NaN: bridge off
    w_mean: Array = field(default_factory=_empty)   # rotor speed, mean of the period
    #                                                 ending at the row [rad/s]; NaN: unknown
    amps: Array = field(default_factory=_empty)     # |i| [A], offset applied; NaN: unusable
    rows: int = 0                                   # log rows (without the separators)
    tau_need: Array = field(default_factory=_empty)  # rotor torque the motion needs at the
    #                                                  row's instant [N m]; NaN: unknown
    alpha_rate: Array = field(default_factory=_empty)  # alphadot at the row's instant
    #                                                    [rad/s] (joint_rates); NaN: unknown
    joint_gain: Array = field(default_factory=_empty)  # this motor's rotor torque per unit
    #                                                    joint torque at the row's alpha [1]
    drive_delay: Array = field(default_factory=_empty)  # when the row's pwm took effect:
    #                                   t_j + this x period (drive_delays); NaN: unknown, 0

    def extend(self, other: "MotorRows") -> "MotorRows":
        gap = np.full(SEPARATOR_ROWS, np.nan)

        def cat(a: Array, b: Array) -> Array:
            return np.concatenate([a, gap, b])

        return MotorRows(cat(self.volts, other.volts), cat(self.w_mean, other.w_mean),
                         cat(self.amps, other.amps), self.rows + other.rows,
                         cat(self.tau_need, other.tau_need),
                         cat(self.column("alpha_rate"), other.column("alpha_rate")),
                         cat(self.column("joint_gain"), other.column("joint_gain")),
                         cat(self.column("drive_delay"), other.column("drive_delay")))

    def column(self, name: str) -> Array:
        """An optional column (alpha_rate, joint_gain, drive_delay), NaN where rows were
        made without it (rows built by hand in tests carry only the motor's own columns)."""
        x: Array = getattr(self, name)
        return x if x.size == self.volts.size else np.full(self.volts.size, np.nan)


@dataclass(frozen=True)
class Timing:
    """When row j's current reading was taken: at t_j + offset x period (offset in
    [-1, 1)), and whether the compare value written by the step that started the period
    holding that instant was already in effect ("after") or not yet ("before", the one
    of the step before it). Timing(0, "before"): at t_j, under row j-1's. steps: the
    offset is -1 + d_{j-1} per row instead (spelt "-1+d"), d_{j-1} the previous row's
    drive delay (drive_delays): at the instant step j-1 wrote its compare value, which is
    when the firmware starts motor 1's conversion (firmware_timings)."""
    offset: float
    side: str
    steps: bool = False

    def __str__(self) -> str:
        return f"-1+d,{self.side}" if self.steps else f"{self.offset:+.2f},{self.side}"

    @staticmethod
    def parse(spec: str) -> "Timing":
        try:
            off, side = spec.split(",")
            steps = off.strip() == STEPS_OFFSET
            t = Timing(-1.0 if steps else float(off), side.strip(), steps)
        except ValueError:
            raise ValueError(f"timing {spec!r}: expected OFFSET,before|after") from None
        if not -1 <= t.offset < 1 or t.side not in ("before", "after"):
            raise ValueError(f"timing {spec!r}: offset in [-1, 1) or {STEPS_OFFSET}, side "
                             "before or after")
        return t


STEPS_OFFSET = "-1+d"   # Timing.steps spelt in --timing and MotorFit.timing


def firmware_timings(rows: MotorRows) -> Optional[Tuple[Timing, Timing]]:
    """Both motors' Timing from what the firmware does (module docstring, "When the
    currents are read"), None when the log has no step_cycles to place motor 1's reading
    by: one ADC alternates between the channels, each poll storing the finished conversion
    and starting the other (motor_driver.cpp sense_poll), polled at a step's start (t_j)
    and after motor::drive (t_j + d_j T); the input is held 1.5 ADC clocks (12 us) after a
    start. So motor 2 is sampled at t_j under row j-1's compare value, motor 1 at t_{j-1} +
    d_{j-1} T, just after step j-1 wrote its compare value and before that took effect
    (Timer0's next TOP, then the winding's L/R): under row j-2's."""
    if not np.isfinite(rows.column("drive_delay")).any():
        return None
    return Timing(-1.0, "before", steps=True), Timing(0.0, "before")


@dataclass
class MotorSamples:
    """Current samples of one motor for one Timing (NaN where not usable), and the pairs
    of consecutive samples that make the fitted equations."""
    v_primary: Array     # [V] in effect at the sample, by the timing's side
    v_alt: Array         # [V] the other side (the reading may fall either side)
    w_point: Array       # rotor speed at the sample, approx. (signs only) [rad/s]
    w_pair: Array        # mean rotor speed of samples j and j+1 (trapezoid rule) [rad/s]
    amps: Array          # |i| [A] on the timing's side
    pairs: IndexArray    # j: samples j and j+1 both usable, w_pair[j] known
    amps_alt: Array      # |i| [A] on the other side (differs for a filtered sense only)


@dataclass(frozen=True)
class MotorFit:
    """Fitted constants of one motor."""
    motor: int
    resistance: float         # R [ohm]
    k_emf: float              # K_emf [V s/rad] = K_tau [N m/A]
    samples: int              # equations used (pairs of consecutive current samples)
    rows: int                 # log rows seen
    rms_residual: float       # [V]
    se_resistance: float      # standard error of R from the residuals [ohm]
    se_k_emf: float           # standard error of K_emf [V s/rad]
    timing: str               # Timing of the current readings, found or given
    other_side_fraction: float  # share of the samples used fitted with the other side
    iterations: int
    sense: str = "instant"    # current sense model assumed (SENSE_MODELS)


@dataclass(frozen=True)
class FitResult:
    motors: List[MotorFit]
    files: List[str]
    battery: float
    defaults: Dict[str, float]   # resistance, k_tau, k_emf, battery, viscous, coulomb
    friction: List["FrictionFit"] = field(default_factory=list)   # per motor; [] not asked
    joint: Optional["JointFrictionFit"] = None   # the joint's and the motors'; None not asked
    torque_map: str = "report"   # how the motion's wheel torques were put on the motors

    def as_json(self) -> Dict[str, object]:
        return {"files": self.files, "battery_V": self.battery, "defaults": self.defaults,
                "torque_map": self.torque_map,
                "motors": [asdict(m) for m in self.motors],
                "friction": [asdict(f) for f in self.friction],
                "joint_friction": self.joint.as_json() if self.joint else None}


# ---- defaults ------------------------------------------------------------------------------

def motor_defaults() -> Dict[str, float]:
    """The Motor defaults of dwt::Params (resistance, k_tau, k_emf, battery, viscous,
    coulomb), through the binding, for comparison with the fit."""
    return dict(model.motor_params())


# ---- samples -------------------------------------------------------------------------------

def period_rotor_speeds(alpha: Array, thd1: Array, thd2: Array) -> Array:
    """Mean rotor speeds [rad/s] of the periods ending at rows 1..N-1, shape (N, 2), row 0
    NaN: gearhead x model.motor_speeds at the alpha the period started with (row j-1), as
    the firmware turned the counts into wheel rates (ControlLoop::step)."""
    g = model.params().gearhead
    out = np.full((alpha.size, 2), np.nan)
    for j in range(1, alpha.size):
        out[j] = model.motor_speeds(float(alpha[j - 1]), (float(thd1[j]), float(thd2[j])))
    return g * out


def rotor_torques_needed(t: Array, alpha: Array, thd: Array, w_ok: BoolArray,
                         torque_map: str = "report") -> Array:
    """The rotor torques [N m] the robot's motion needs at the row instants t_j, shape (N, 2),
    NaN where a neighbouring period is unusable: the wheel torques I(alpha) thdd +
    C(alpha, thd) thd (eqs. 105-109) with thd(t_j) ~ (thd_j + thd_{j+1}) / 2 and thdd(t_j)
    ~ (thd_{j+1} - thd_j) / (t_{j+1} - t_j), the central difference of the two period means
    around t_j (module docstring), mapped to the motors by eqs. 91-92 (or `torque_map`,
    model.TORQUE_MAPS) and the gearhead."""
    g = model.params().gearhead
    out = np.full((t.size, 2), np.nan)
    for j in np.flatnonzero(w_ok[:-1] & w_ok[1:]):
        dt = float(t[j + 1] - t[j])
        if not dt > 0:
            continue
        rate = 0.5 * (thd[j] + thd[j + 1])
        tau_wheel = (model.inertia(float(alpha[j])) @ ((thd[j + 1] - thd[j]) / dt) +
                     model.coriolis(float(alpha[j]), rate) @ rate)
        out[j] = model.motor_torques_by(torque_map, float(alpha[j]), tau_wheel) / g
    return out


def joint_rates(t: Array, alpha: Array, thd: Array, w_ok: BoolArray,
                torque_map: str = "report") -> Tuple[Array, Array]:
    """alphadot [rad/s] at the row instants t_j, shape (N,), and each motor's rotor torque
    per unit torque at the alpha joint, shape (N, 2); NaN where a neighbouring period is
    unusable (as rotor_torques_needed). alphadot = J(alpha_j) . (thd_j + thd_{j+1}) / 2
    (eq. 103, the central mean rate of tau_need), J = the alpha rates of unit wheel rates.
    The joint torque tau_J acts on the wheels as tau_J J (dynamics.cpp,
    joint_friction_torques), so the rotors carry motor_torques(J) / gearhead x tau_J."""
    g = model.params().gearhead
    rate = np.full(t.size, np.nan)
    gain = np.full((t.size, 2), np.nan)
    for j in np.flatnonzero(w_ok[:-1] & w_ok[1:] & np.isfinite(alpha[:-1])):
        a = float(alpha[j])
        jac = np.array([model.alpha_rate(a, (1.0, 0.0)), model.alpha_rate(a, (0.0, 1.0))])
        rate[j] = float(jac @ (0.5 * (thd[j] + thd[j + 1])))
        gain[j] = model.motor_torques_by(torque_map, a, jac) / g
    return rate, gain


def drive_delays(t: Array, step: Array, cycles: Array) -> Array:
    """When each row's compare value took effect, as a fraction of the period after t_j:
    the firmware writes it at the end of its step (control_task.cpp: motor::drive, then
    only the telemetry frame), and the step's length in cycles is the next row's
    step_cycles. A few % of the period late in the simulator (~0.1 ms of frame after the
    write): the voltage steps about 0.1 ms before the end. Where the next row does not
    follow or its count saturated, the log's median (0 when there is none: the compare
    value in effect from t_j, what logs without step_cycles assume)."""
    out = np.full(t.size, np.nan)
    if t.size > 1:
        with np.errstate(invalid="ignore"):
            ok = ((np.diff(step) == 1) & (cycles[1:] > 0) &
                  (cycles[1:] < STEP_CYCLES_SATURATED) & (np.diff(t) > 0))
        out[:-1] = np.where(ok, cycles[1:] / CPU_HZ / np.where(ok, np.diff(t), 1.0), np.nan)
    fill = float(np.nanmedian(out)) if np.isfinite(out).any() else 0.0
    return np.clip(np.where(np.isfinite(out), out, fill), 0.0, 1.0)


def rows_from_run(run: csvlog.Run, battery: float,
                  current_offset: float = DEFAULT_CURRENT_OFFSET,
                  current_max: float = DEFAULT_CURRENT_MAX,
                  torque_map: str = "report") -> List[MotorRows]:
    """Both motors' rows of one firmware log, NaN where a value is not usable: the
    voltage of Idle rows (bridge asleep) or a bad pwm, the speed of a period after a
    fault (encoder, overrun, watchdog reset) or a step gap, a clipped current."""
    missing = [c for c in REQUIRED_COLUMNS if c not in run]
    if missing:
        raise FitError(f"{run.path}: not a firmware log (missing columns {', '.join(missing)})")
    n = run.data.shape[0]
    step = run["step"]
    faults = run["faults"]
    good = np.isfinite(faults) & ((np.nan_to_num(faults).astype(np.int64) & BAD_FAULTS) == 0)
    running = run["state"] != STATE_IDLE
    w = period_rotor_speeds(np.nan_to_num(run["alpha_rad"]), np.nan_to_num(run["thd1_radps"]),
                            np.nan_to_num(run["thd2_radps"]))
    w_ok = np.zeros(n, dtype=bool)
    w_ok[1:] = (good[1:] & (np.diff(step) == 1) & np.isfinite(run["alpha_rad"][:-1]) &
                np.isfinite(run["thd1_radps"][1:]) & np.isfinite(run["thd2_radps"][1:]))
    thd = np.column_stack([run["thd1_radps"], run["thd2_radps"]])
    tau = rotor_torques_needed(run["t_s"], run["alpha_rad"], thd, w_ok, torque_map)
    alpha_rate, joint_gain = joint_rates(run["t_s"], run["alpha_rad"], thd, w_ok, torque_map)
    # NaN throughout: no step_cycles, the compare value's instant (and so motor 1's
    # reading's, firmware_timings) unknown; 0 where it is used.
    delay = np.full(n, np.nan)
    if "step_cycles" in run:
        cycles = run["step_cycles"]
        with np.errstate(invalid="ignore"):
            if np.any((cycles > 0) & (cycles < STEP_CYCLES_SATURATED)):
                delay = drive_delays(run["t_s"], step, cycles)
    out = []
    for m in (1, 2):
        pwm = run[f"pwm{m}"]
        amps = run[f"i{m}_A"]
        v_ok = running & np.isfinite(pwm) & (np.abs(pwm) <= PWM_TOP)
        i_ok = good & np.isfinite(amps) & (amps >= 0) & (amps < current_max)
        out.append(MotorRows(volts=np.where(v_ok, pwm / PWM_TOP * battery, np.nan),
                             w_mean=np.where(w_ok, w[:, m - 1], np.nan),
                             amps=np.where(i_ok, amps + current_offset, np.nan), rows=n,
                             tau_need=tau[:, m - 1], alpha_rate=alpha_rate,
                             joint_gain=joint_gain[:, m - 1], drive_delay=delay))
    return out


def load_rows(paths: Sequence[Union[str, Path]], battery: float,
              current_offset: float = DEFAULT_CURRENT_OFFSET,
              current_max: float = DEFAULT_CURRENT_MAX,
              torque_map: str = "report") -> List[MotorRows]:
    """Rows of both motors from all logs (rows of different files are never paired)."""
    acc = [MotorRows(), MotorRows()]
    for p in paths:
        try:
            run = csvlog.read_run(p)
        except csvlog.CsvFormatError as e:
            raise FitError(str(e)) from None
        if run.truncated:  # as dwt plot says it: the rows fitted are not all the file's
            print(f"dwt fit: note: {p}: its last line was cut off and is left out",
                  file=sys.stderr)
        for m, r in enumerate(rows_from_run(run, battery, current_offset, current_max,
                                            torque_map)):
            acc[m] = acc[m].extend(r)
    return acc


def _shift(x: Array, s: int) -> Array:
    """y[j] = x[j + s], NaN outside."""
    y = np.full(x.size, np.nan)
    if s >= 0:
        y[:x.size - s] = x[s:]
    else:
        y[-s:] = x[:x.size + s]
    return y


def samples(rows: MotorRows, timing: Timing, filtered_battery: Optional[float] = None
            ) -> MotorSamples:
    """The samples and pairs of one motor for a Timing (module docstring). With the
    reading of row j at t_j + f T, b = floor(f), g = f - b, the instant lies in the period
    ending at row j+b+1, where the compare value of row j+b-1 ("before") or j+b ("after")
    drove the bridge; with the speed linear within a period, the mean speed of the
    instants of samples j and j+1 is (1-g) m_{j+b+1} + g m_{j+b+2} exactly.
    filtered_battery: a filtered sense (SENSE_MODELS), |i| = reading / duty on each side,
    duty = |V| / battery."""
    b = int(math.floor(timing.offset))
    g: Union[float, Array] = timing.offset - b
    if timing.steps:   # b = -1, g = d_{j-1} per row (0 where no step_cycles told it)
        d = _shift(rows.column("drive_delay"), -1)
        g = np.clip(np.where(np.isfinite(d), d, 0.0), 0.0, 1.0)
    before, after = _shift(rows.volts, b - 1), _shift(rows.volts, b)
    primary, alt = (before, after) if timing.side == "before" else (after, before)
    m1, m2 = _shift(rows.w_mean, b + 1), _shift(rows.w_mean, b + 2)
    w_pair = m1 if np.isscalar(g) and g == 0 else (1 - g) * m1 + g * m2
    w_hat = 0.5 * (rows.w_mean + _shift(rows.w_mean, 1))          # w(t_r), approx.
    w_point = (1 - g) * _shift(w_hat, b) + g * _shift(w_hat, b + 1)
    w_point = np.where(np.isfinite(w_point), w_point, m1)
    amps, amps_alt = rows.amps, rows.amps
    if filtered_battery is not None:
        amps, amps_alt = (_undo_duty(rows.amps, v, filtered_battery) for v in (primary, alt))
    usable = np.isfinite(amps) & np.isfinite(primary) & np.isfinite(w_point)
    pairs = np.flatnonzero(usable & _shift(usable.astype(float), 1).astype(bool) &
                           np.isfinite(w_pair))
    return MotorSamples(primary, alt, w_point, w_pair, amps, pairs, amps_alt)


def _undo_duty(reading: Array, volts: Array, battery: float) -> Array:
    """|i| of a filtered sense's reading under `volts`; NaN below MIN_DUTY."""
    duty = np.abs(volts) / battery
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(duty >= MIN_DUTY, reading / duty, np.nan)


# ---- the fit -------------------------------------------------------------------------------

def _signed(v: Array, w: Array, amps: Array, r: float, k: float) -> Tuple[Array, Array]:
    """Sign of least |residual| of the instant equation, and that residual."""
    base = v - k * w
    sign = np.where(base >= 0, 1.0, -1.0)
    return sign, base - sign * r * amps


def _mad_sigma(x: Array) -> float:
    x = x[np.isfinite(x)]
    return 1.4826 * float(np.median(np.abs(x - np.median(x)))) if x.size else 0.0


def _grid_start(v: Array, w: Array, amps: Array) -> Tuple[float, float]:
    """Best (R, K) of the instant equations on a log grid: R 0.1..1000 ohm, K 1e-4..1."""
    rs = np.logspace(-1, 3, 81)
    best = (math.inf, 1.0, 0.01)
    for kv in np.logspace(-4, 0, 81):
        d = np.abs(np.abs(v - kv * w)[None, :] - rs[:, None] * amps[None, :])
        cost = (d ** 2).sum(axis=1)
        i = int(np.argmin(cost))
        if cost[i] < best[0]:
            best = (float(cost[i]), float(rs[i]), float(kv))
    return best[1], best[2]


@dataclass
class _State:
    r: float
    k: float
    v: Array            # voltage per sample
    sign: Array         # sign of the current per sample
    keep: BoolArray     # per pair
    amps: Array         # |i| per sample, on the side its voltage is from
    rms: float = math.inf
    iterations: int = 0


def _pair_system(s: MotorSamples, v: Array, sign: Array, amps: Array
                 ) -> Tuple[Array, Array]:
    """Rows of (V_j + V_{j+1})/2 = K w_pair_j + R (s_j|i_j| + s_{j+1}|i_{j+1}|)/2."""
    j = s.pairs
    y = 0.5 * (v[j] + v[j + 1])
    a = np.column_stack([s.w_pair[j], 0.5 * (sign[j] * amps[j] + sign[j + 1] * amps[j + 1])])
    return a, y


def _sides(s: MotorSamples, r: float, k: float, sigma: float
           ) -> Tuple[Array, Array, Array, BoolArray]:
    """Per sample the side its reading is taken from, under (r, k): the timing's, or the
    other where the timing's misses clearly (beyond SWITCH_SIGMAS x sigma) and the other
    fits better. Returns the voltage, the current's sign, |i| and where the other was
    taken."""
    sign0, res0 = _signed(s.v_primary, s.w_point, s.amps, r, k)
    sign1, res1 = _signed(s.v_alt, s.w_point, s.amps_alt, r, k)
    alt = (np.abs(res0) > max(SWITCH_SIGMAS * sigma, TRIM_FLOOR_V)) & \
        (np.abs(res1) < np.abs(res0))                              # NaN compares False
    return (np.where(alt, s.v_alt, s.v_primary), np.where(alt, sign1, sign0),
            np.where(alt, s.amps_alt, s.amps), alt)


def _fit_samples(s: MotorSamples, r: float, k: float, max_iterations: int) -> _State:
    """Alternating, trimmed least squares from (r, k) (module docstring)."""
    n = s.pairs.size
    st = _State(r, k, s.v_primary, np.ones(s.amps.size), np.ones(n, dtype=bool), s.amps)
    both = np.zeros(s.amps.size, dtype=bool)
    both[s.pairs] = both[s.pairs + 1] = True
    for it in range(1, max_iterations + 1):
        sigma = _mad_sigma(_signed(st.v, s.w_point, st.amps, st.r, st.k)[1][both])
        v, sign, amps, _ = _sides(s, st.r, st.k, sigma)
        a, y = _pair_system(s, v, sign, amps)
        keep = st.keep if st.keep.sum() >= 3 else np.ones(n, dtype=bool)
        x, *_ = np.linalg.lstsq(a[keep], y[keep], rcond=None)
        res = y - a @ x
        keep_new = np.abs(res) <= max(TRIM_SIGMAS * _mad_sigma(res[keep]), TRIM_FLOOR_V)
        done = (it > 1 and np.array_equal(keep_new, st.keep) and
                np.array_equal(v[both], st.v[both]) and np.array_equal(sign[both], st.sign[both]))
        rms = float(np.sqrt(np.mean(res[keep_new] ** 2))) if keep_new.any() else math.inf
        st = _State(float(x[1]), float(x[0]), v, sign, keep_new, amps, rms, it)
        if done:
            break
    return st


def _covariance(a: Array, res: Array, j: IndexArray, lag_weight: float = 1.0) -> Array:
    """Covariance of the two unknowns of the equations `a` (K and R, or c and b): sandwich
    with the lag-1 terms of neighbouring equations j (the electrical pairs j and j+1 share
    sample j+1, the friction rows j and j+1 the period mean between them: their errors
    correlate), scaled n/(n-p) for p unknowns. lag_weight < 1 (Newey-West's 1/2) keeps it
    positive definite where the lag-1 terms are large and negative (differenced speeds)."""
    n = res.size
    meat = (a * (res ** 2)[:, None]).T @ a
    adj = np.flatnonzero(np.diff(j) == 1)
    if adj.size:
        c = (a[adj] * (res[adj] * res[adj + 1])[:, None]).T @ a[adj + 1]
        meat += lag_weight * (c + c.T)
    bread = np.linalg.inv(a.T @ a)
    return bread @ meat @ bread * (n / max(n - a.shape[1], 1))


def fit_motor(rows: MotorRows, motor: int = 1, timing: Optional[Timing] = None,
              min_samples: int = MIN_SAMPLES, max_iterations: int = 100,
              sense: str = "instant", battery: Optional[float] = None
              ) -> MotorFit:
    """R and K_emf of one motor from its rows. timing None: offset 0 with both sides
    tried, the one of least RMS residual kept (a side whose trimming leaves out more than
    a quarter of the pairs does not count). The offset is not searched: a shift of the
    sampling instant moves the speed by about (acceleration x shift), and the acceleration
    follows the current, so a shift trades off against R and the residual cannot tell
    them apart; it has to come from what the firmware does (--timing). sense: one of
    SENSE_MODELS (a filtered sense needs `battery`). It is not fitted: the residual does
    not tell the models apart reliably. On the simulator's filtered logs at 10 ms the
    instant model's RMS residual was only ~12 % larger, with R 3.4x off (test_fit)."""
    if sense not in SENSE_MODELS:
        raise ValueError(f"sense {sense!r}: one of {', '.join(SENSE_MODELS)}")
    if sense == "filtered" and not (battery and battery > 0):
        raise ValueError("a filtered sense needs the battery voltage")
    filtered_battery = battery if sense == "filtered" else None

    def run(t: Timing) -> Tuple[_State, MotorSamples]:
        s = samples(rows, t, filtered_battery)
        if s.pairs.size < min_samples:
            return _State(math.nan, math.nan, s.v_primary, np.ones(s.amps.size),
                          np.zeros(0, dtype=bool), s.amps), s
        both = np.zeros(s.amps.size, dtype=bool)
        both[s.pairs] = both[s.pairs + 1] = True
        r0, k0 = _grid_start(s.v_primary[both], s.w_point[both], s.amps[both])
        return _fit_samples(s, r0, k0, max_iterations), s

    def score(st: _State, s: MotorSamples) -> float:
        ok = st.keep.size >= min_samples and st.keep.sum() >= 0.75 * st.keep.size
        return st.rms if ok else math.inf

    sides = [timing] if timing is not None else [Timing(0.0, side) for side in SIDES]
    results = {t: run(t) for t in sides}
    if all(r[1].pairs.size < min_samples for r in results.values()):
        n = max(r[1].pairs.size for r in results.values())
        raise FitError(f"motor {motor}: {n} usable samples of {rows.rows} "
                       f"rows, need at least {min_samples} (pairs of consecutive rows, "
                       "running, no encoder/overrun fault, current not clipped"
                       + (f", duty >= {MIN_DUTY:g}" if filtered_battery else "") + ")")
    best_t = min(results, key=lambda t: score(*results[t]))
    st, s = results[best_t]
    a, y = _pair_system(s, st.v, st.sign, st.amps)
    a, y = a[st.keep], y[st.keep]
    used = int(st.keep.sum())
    if used < min_samples:
        raise FitError(f"motor {motor}: {used} samples left after outlier trimming, need at "
                       f"least {min_samples}")
    norms = np.linalg.norm(a, axis=0)
    sv = np.linalg.svd(a / np.where(norms > 0, norms, 1.0), compute_uv=False)
    if not np.all(norms > 0) or sv[-1] < 1e-3 * sv[0]:
        raise FitError(f"motor {motor}: not enough excitation to separate R from K_emf "
                       f"({used} samples: speed or current hardly varies)")
    if not (st.r > 0 and st.k > 0):
        raise FitError(f"motor {motor}: the fit gave R = {st.r:.4g} ohm, K_emf = {st.k:.4g} "
                       "V s/rad (not positive): the log has too little excitation")
    res = y - a @ np.array([st.k, st.r])
    cov = _covariance(a, res, s.pairs[st.keep])
    in_use = np.zeros(s.amps.size, dtype=bool)
    kept = s.pairs[st.keep]
    in_use[kept] = in_use[kept + 1] = True
    return MotorFit(motor=motor, resistance=st.r, k_emf=st.k, samples=used, rows=rows.rows,
                    rms_residual=float(np.sqrt(np.mean(res ** 2))),
                    se_resistance=float(np.sqrt(cov[1, 1])), se_k_emf=float(np.sqrt(cov[0, 0])),
                    timing=str(best_t),
                    other_side_fraction=float(np.mean(st.v[in_use] != s.v_primary[in_use])),
                    iterations=st.iterations, sense=sense)


# ---- friction --------------------------------------------------------------------------------

MIN_ROTOR_SPEED = 10.0     # [rad/s] friction rows only above: tanh(10) = 1 - 4e-9 (the
#                            simulator's smoothing), and a real motor's stiction is below
MIN_FRICTION_ROWS = 50
MIN_SPEED_SPREAD = 0.1     # std/mean of |phid| below: sign(phid) and phid nearly collinear
SIGN_SIGMAS = 3.0          # |V - K_emf phid| below this x the electrical RMS residual: the
SIGN_FLOOR_V = 0.05        # current's sign is ambiguous (and never below this [V])
FRICTION_ITERATIONS = 20


@dataclass(frozen=True)
class FrictionFit:
    """Rotor friction of one motor, c sign(phid) + b phid, or why it was refused."""
    motor: int
    coulomb: Optional[float]        # c [N m]
    se_coulomb: Optional[float]
    viscous: Optional[float]        # b [N m s/rad]
    se_viscous: Optional[float]
    rows: int                       # equations used
    rms_residual: Optional[float]   # [N m]
    k_tau: float                    # K_tau used [N m/A]
    constants: str                  # where K_tau and R came from: "fit" or "params.h"
    refused: Optional[str] = None   # why there is no fit (None: fitted)


def _friction_equations(rows: MotorRows, s: MotorSamples, r: float, k: float,
                        sigma: float) -> Tuple[IndexArray, Array, Array]:
    """Rows j, their rotor speeds w(t_j) and y_j = K_tau i_j - tau_need_j [N m], i_j the
    current averaged as tau_need's central difference averages the acceleration (module
    docstring, "Friction"): the reading's sign from V - K_emf w on its side, rows where
    that is small left out, as are those below MIN_ROTOR_SPEED."""
    v, sign, amps, alt = _sides(s, r, k, sigma)
    clear = np.abs(v - k * s.w_point) > max(SIGN_SIGMAS * sigma, SIGN_FLOOR_V)
    w_t = 0.5 * (rows.w_mean + _shift(rows.w_mean, 1))      # w(t_j): the periods either side
    current = _current_at_rows(rows, sign * amps, v, s.w_point - w_t, r, k)
    with np.errstate(invalid="ignore"):
        ok = (clear & (np.abs(w_t) > MIN_ROTOR_SPEED) & np.isfinite(current) &
              np.isfinite(rows.tau_need))
    j = np.flatnonzero(ok)
    return j, w_t[j], k * current[j] - rows.tau_need[j]


def _current_at_rows(rows: MotorRows, reading: Array, v: Array, dw: Array, r: float,
                     k: float) -> Array:
    """The current that tau_need_j pairs with: tau_need's central difference of the period
    means is the acceleration weighted by the triangle 1 - |t - t_j| / T over t_j +- T, and
    the torque K i follows the same weights. With the voltage stepping from V_{j-1} to V_j
    at t_j + d_j T (drive_delays: when the firmware wrote the compare value) and from
    V_{j-2} at t_j - T + d_{j-1} T, the weighted current is, to the back-EMF's curvature,

        i(t_j-) + (V_j - V_{j-1}) (1 - d_j)^2 / (2R) - (V_{j-1} - V_{j-2}) d_{j-1}^2 / (2R)

    (d = 0: the half step at t_j). i(t_j-), under V_{j-1}: the reading (signed, under v at
    t_j + offset T, dw = w there - w(t_j)) plus (V_{j-1} - v) / R for its side and K dw / R
    for the back-EMF it saw: a reading late by 0.2 T (the simulator's motor 2) is off by
    K^2 / R x the rotor's acceleration x 0.2 T otherwise."""
    v_prev, v_prev2 = _shift(rows.volts, -1), _shift(rows.volts, -2)
    delay = rows.column("drive_delay")
    d = np.where(np.isfinite(delay), delay, 0.0)
    d_prev = _shift(d, -1)
    d_prev = np.where(np.isfinite(d_prev), d_prev, 0.0)
    before = reading + (v_prev - v) / r + k * dw / r
    step = (rows.volts - v_prev) * (1 - d) ** 2 / (2 * r)
    with np.errstate(invalid="ignore"):   # no previous step's share where it is 0
        earlier = np.where(d_prev > 0, (v_prev - v_prev2) * d_prev ** 2 / (2 * r), 0.0)
    return before + step - earlier


def trimmed(a: Array, y: Array, groups: Optional[IndexArray] = None) -> BoolArray:
    """The equations within TRIM_SIGMAS x 1.4826 MAD of the least-squares residual, refitted
    until the set stops changing (never fewer than MIN_FRICTION_ROWS). groups: each
    equation's group (the joint fit's motor), each trimmed against its own MAD (their noise
    may differ) and none left with fewer; None: one group."""
    g = np.zeros(y.size, dtype=np.intp) if groups is None else groups
    keep = np.ones(y.size, dtype=bool)
    for _ in range(FRICTION_ITERATIONS):
        x, *_ = np.linalg.lstsq(a[keep], y[keep], rcond=None)
        res = y - a @ x
        new = np.zeros(y.size, dtype=bool)
        for k in np.unique(g):
            mine = g == k
            new[mine] = np.abs(res[mine]) <= TRIM_SIGMAS * _mad_sigma(res[mine & keep])
        if np.array_equal(new, keep) or min(np.sum(new & (g == k)) for k in np.unique(g)) \
                < MIN_FRICTION_ROWS:
            break
        keep = new
    return keep


def _refused(motor: int, k: float, constants: str, why: str, rows: int = 0) -> FrictionFit:
    return FrictionFit(motor, None, None, None, None, rows, None, k, constants, why)


@dataclass(frozen=True)
class FrictionSystem:
    """One motor's friction equations y = K_tau i - tau_need at rows j, rotor speeds w."""
    j: IndexArray
    w: Array
    y: Array
    k_tau: float
    constants: str     # where K_tau and R came from: "fit" or "params.h"


def friction_system(rows: MotorRows, electrical: Optional[MotorFit] = None,
                    battery: Optional[float] = None) -> FrictionSystem:
    """The friction equations of one motor (fit_friction; the joint fit stacks both
    motors'), with K_tau, R, the timing and the sense of `electrical`, or params.h's."""
    d = motor_defaults()
    constants = "fit" if electrical else "params.h"
    r = electrical.resistance if electrical else d["resistance"]
    k = electrical.k_emf if electrical else d["k_tau"]
    timing = Timing.parse(electrical.timing) if electrical else Timing(0.0, "before")
    filtered = electrical is not None and electrical.sense == "filtered"
    if filtered and not (battery and battery > 0):
        raise ValueError("a filtered sense needs the battery voltage")
    s = samples(rows, timing, battery if filtered else None)
    sigma = electrical.rms_residual if electrical else 0.0
    j, w, y = _friction_equations(rows, s, r, k, sigma)
    return FrictionSystem(j, w, y, k, constants)


def fit_friction(rows: MotorRows, motor: int = 1, electrical: Optional[MotorFit] = None,
                 battery: Optional[float] = None) -> FrictionFit:
    """c and b of one motor by least squares on K_tau i - tau_need = c sign(phid) + b phid
    (module docstring), with K_tau, R, the timing and the sense of `electrical`, the fit of
    the same rows, or params.h's (offset 0, before, instant) when it is None. Outliers
    beyond TRIM_SIGMAS x 1.4826 MAD are left out, as in the electrical fit."""
    eqs = friction_system(rows, electrical, battery)
    j, w, y, k, constants = eqs.j, eqs.w, eqs.y, eqs.k_tau, eqs.constants
    if j.size < MIN_FRICTION_ROWS:
        return _refused(motor, k, constants, f"{j.size} rows with |phid| > {MIN_ROTOR_SPEED:g} "
                        f"rad/s and a clear current sign, need {MIN_FRICTION_ROWS}", j.size)
    speed = np.abs(w)
    spread = float(np.std(speed) / np.mean(speed))
    if spread < MIN_SPEED_SPREAD:
        return _refused(motor, k, constants, f"the speeds span too little to separate c "
                        f"from b (|phid| {speed.min():.0f}..{speed.max():.0f} rad/s, "
                        f"std/mean {spread:.3f} < {MIN_SPEED_SPREAD:g})", j.size)
    a = np.column_stack([np.sign(w), w])
    keep = trimmed(a, y)
    x, *_ = np.linalg.lstsq(a[keep], y[keep], rcond=None)
    res = y[keep] - a[keep] @ x
    cov = _covariance(a[keep], res, j[keep], lag_weight=0.5)
    return FrictionFit(motor, float(x[0]), float(np.sqrt(cov[0, 0])), float(x[1]),
                       float(np.sqrt(cov[1, 1])), int(keep.sum()),
                       float(np.sqrt(np.mean(res ** 2))), k, constants)


def fit_runs(paths: Sequence[Union[str, Path]], battery: Optional[float] = None,
             current_offset: float = DEFAULT_CURRENT_OFFSET,
             current_max: float = DEFAULT_CURRENT_MAX,
             timing: Union[None, Timing, Sequence[Optional[Timing]]] = None,
             min_samples: int = MIN_SAMPLES, sense: str = "instant",
             friction: bool = True, joint: bool = True,
             torque_map: str = "report") -> FitResult:
    """Both motors' constants from one or more firmware logs; timing: one for both motors
    or one per motor (None: offset 0, side fitted); sense: one of SENSE_MODELS; friction:
    also each motor's rotor friction, with the fitted constants (fit_friction); joint
    (with friction): also the joint's friction with both motors' (fit_joint_friction);
    torque_map: how the motion's wheel torques are put on the motors (model.TORQUE_MAPS)."""
    from .fit_joint import fit_joint_friction
    defaults = motor_defaults()
    volts = defaults["battery"] if battery is None else battery
    timings: List[Optional[Timing]] = (
        [timing, timing] if timing is None or isinstance(timing, Timing) else list(timing))
    if len(timings) != 2:
        raise ValueError("timing: one for both motors or one per motor")
    rows = load_rows(paths, volts, current_offset, current_max, torque_map)
    derived = firmware_timings(rows[0])
    if derived is not None:
        timings = [t if t is not None else d for t, d in zip(timings, derived)]
    motors = [fit_motor(r, m + 1, timings[m], min_samples, sense=sense, battery=volts)
              for m, r in enumerate(rows)]
    fr = [fit_friction(r, m + 1, motors[m], volts) for m, r in enumerate(rows)] if friction \
        else []
    jf = fit_joint_friction(rows, motors, volts) if friction and joint else None
    return FitResult(motors, [str(p) for p in paths], volts, defaults, fr, jf, torque_map)


# ---- output --------------------------------------------------------------------------------

def _num(x: Optional[float], fmt: str) -> str:
    return "n/a" if x is None else format(x, fmt)


def format_table(res: FitResult) -> str:
    """One line per motor (value +- standard error) plus the dwt::Params defaults."""
    d = res.defaults
    lines = [f"{'motor':<6}{'R [ohm]':>17}{'K_emf [V s/rad]':>24}{'samples':>13}"
             f"{'RMS resid [V]':>15}  sense"]
    for m in res.motors:
        lines.append(f"{m.motor:<6}{m.resistance:>9.4f} +- {m.se_resistance:<6.4f}"
                     f"{m.k_emf:>12.6f} +- {m.se_k_emf:<9.6f}{m.samples:>7}/{m.rows:<6}"
                     f"{m.rms_residual:>14.4f}  {m.sense}")
    lines.append(f"{'params':<6}{_num(d['resistance'], '9.4f'):>9}{'':9}"
                 f"{_num(d['k_emf'], '12.6f'):>12}{'':12}  defaults (dwt::Params; k_tau "
                 f"{_num(d['k_tau'], 'g')}); battery {res.battery:g} V used")
    if res.friction:
        lines += _friction_lines(res)
    if res.joint is not None:
        from .fit_joint import summary
        lines += summary(res.joint)
    # One Motor in params.h serves both motors: their mean is what to put there.
    r = sum(m.resistance for m in res.motors) / len(res.motors)
    k = sum(m.k_emf for m in res.motors) / len(res.motors)
    lines.append(f"to use them: lib/dwt/src/dwt/params.h, struct Motor: resistance = "
                 f"real({r:.4g}), k_tau = k_emf = real({k:.4g}) (the motors' mean), then "
                 "flash again")
    friction = _friction_params(res.friction, res.joint)
    if friction:
        lines.append(friction)
    return "\n".join(lines)


def friction_row(label: str, c: Optional[float], se_c: Optional[float], b: Optional[float],
                 se_b: Optional[float], rows: int, rms: Optional[float], note: str) -> str:
    """One line of the friction table: c and b +- standard error, rows, RMS residual."""
    return (f"{label:<6}{c:>11.3e} +- {se_c:<8.2e}{b:>13.3e} +- {se_b:<10.2e}{rows:>6}"
            f"{rms:>15.2e}  {note}")


def _friction_lines(res: FitResult) -> List[str]:
    """The friction table: c and b +- standard error per motor, then the defaults."""
    lines = [f"{'motor':<6}{'Coulomb c [N m]':>22}{'viscous b [N m s/rad]':>27}{'rows':>8}"
             f"{'RMS resid [N m]':>17}  K_tau from"]
    if res.torque_map != "report":
        lines.insert(0, f"friction with the motion's torques put on the motors by "
                        f"{res.torque_map.replace('-', ' ')} (--torque-map), not eqs. 91-92")
    for f in res.friction:
        if f.refused is not None:
            lines.append(f"{f.motor:<6}friction refused: {f.refused}")
            continue
        lines.append(friction_row(str(f.motor), f.coulomb, f.se_coulomb, f.viscous,
                                  f.se_viscous, f.rows, f.rms_residual, f.constants))
    d = res.defaults
    lines.append(f"{'params':<6}{_num(d['coulomb'], '11.3e'):>11}{'':12}"
                 f"{_num(d['viscous'], '13.3e'):>13}{'':14}  defaults (dwt::Params, rotor "
                 "friction: simulation only)")
    return lines


def _friction_params(friction: Sequence[FrictionFit],
                     joint: Optional["JointFrictionFit"] = None) -> str:
    """What to do with the friction fit: the joint fit's when it was made, else the motors'
    own when both were fitted ('' otherwise)."""
    if joint is not None and joint.refused is None:
        return _joint_params(joint)
    if not friction or any(f.refused is not None for f in friction):
        return ""
    # validate() refuses friction < 0: a fit below zero (within its errors) is none
    c = max(0.0, sum(f.coulomb or 0.0 for f in friction) / len(friction))
    b = max(0.0, sum(f.viscous or 0.0 for f in friction) / len(friction))
    return ("friction: the robot compensates each motor's own with `dwt friction --port PORT "
            "--from-fit FIT.json` (this fit with --json FIT.json), no flashing; the motors' mean "
            f"for the simulated robot: --motor-viscous {b:.3g} --motor-coulomb {c:.3g}")


def _joint_params(joint: "JointFrictionFit") -> str:
    """The advice of a joint fit: its motor values and the joint's, both >= 0."""
    c = max(0.0, sum(f.coulomb or 0.0 for f in joint.motors) / len(joint.motors))
    b = max(0.0, sum(f.viscous or 0.0 for f in joint.motors) / len(joint.motors))
    return ("friction: the robot compensates each motor's own and the joint's with `dwt "
            "friction --port PORT --from-fit FIT.json` (this fit with --json FIT.json; it "
            "applies \"joint_friction\": the motor values fitted with the joint's, and the "
            "joint's), no flashing; for the simulated robot: the motors' mean "
            f"--motor-viscous {b:.3g} --motor-coulomb {c:.3g}, the joint "
            f"--joint-viscous {max(0.0, joint.viscous or 0.0):.3g} "
            f"--joint-coulomb {max(0.0, joint.coulomb or 0.0):.3g}")


def run_cli(args: argparse.Namespace) -> int:
    """`dwt fit`: prints the table, writes --json. Exit 1 on a FitError (unusable log, too
    few samples), 2 on a bad --timing."""
    offset = DEFAULT_CURRENT_OFFSET if args.current_offset is None else args.current_offset
    specs: List[str] = args.timing or []
    try:
        if len(specs) > 2:
            raise ValueError("at most twice (motor 1, motor 2)")
        parsed: List[Optional[Timing]] = [Timing.parse(x) for x in specs]
    except ValueError as e:
        print(f"dwt fit: error: --timing: {e}", file=sys.stderr)
        return 2
    timing: Optional[List[Optional[Timing]]] = None
    if parsed:
        timing = list(parsed) * (2 if len(parsed) == 1 else 1)
    problem = _named_twice(args.csv)
    if problem:
        print(f"dwt fit: error: {problem}", file=sys.stderr)
        return 2
    problem = _check_json_path(args.json)
    if problem:
        print(f"dwt fit: error: --json: {problem}", file=sys.stderr)
        return 2
    try:
        res = fit_runs(args.csv, battery=args.battery, current_offset=offset, timing=timing,
                       sense=args.sense, joint=not getattr(args, "no_joint", False),
                       torque_map=getattr(args, "torque_map", "report"))
    except FitError as e:
        print(f"dwt: error: {e}", file=sys.stderr)
        return 1
    print(format_table(res))
    for m in res.motors:
        warning = _far_from_defaults(m, res.defaults)
        if warning:
            print(f"dwt fit: warning: {warning}", file=sys.stderr)
    if args.json is not None:
        # Through a temporary file: a write that fails part-way (a full disk) leaves an
        # earlier fit as it was, not truncated.
        with csvlog.replacing(args.json) as tmp:
            tmp.write_text(json.dumps(res.as_json(), indent=2) + "\n", encoding="utf-8")
    return 0


FAR_FACTOR = 5.0  # a fitted constant this many times off the default is worth a second look


def _far_from_defaults(m: MotorFit, defaults: Dict[str, float]) -> Optional[str]:
    """A warning when a fit lands far from the params.h defaults: usually a wrong
    --battery or --current-offset, or a log of another robot, rather than the motor."""
    far = [f"{name} = {value:.4g} is {value / default:.3g}x the default {default:g}"
           for name, value, default in (("R", m.resistance, defaults["resistance"]),
                                        ("K_emf", m.k_emf, defaults["k_emf"]))
           if default > 0 and not 1 / FAR_FACTOR <= value / default <= FAR_FACTOR]
    if not far:
        return None
    return (f"motor {m.motor}: {'; '.join(far)}: check --battery, --current-offset and "
            "that the log is of this robot before putting them in params.h")


def _named_twice(paths: Sequence[Path]) -> Optional[str]:
    """Why the logs cannot be fitted together (None if they can): one file named twice,
    under the same name or another (a link, ./), would count its rows twice and weight
    that run double without a word."""
    seen: Dict[Tuple[int, int], Path] = {}
    for p in paths:
        try:
            st = p.stat()
        except OSError:
            continue  # read_run says what is wrong with it, in the fit's own words
        first = seen.get((st.st_dev, st.st_ino))
        if first is None:
            seen[(st.st_dev, st.st_ino)] = p
        else:
            same = "twice" if str(first) == str(p) else f"twice (as {first} and {p})"
            return f"{p}: the same log given {same}: its rows would count double"
    return None


def _check_json_path(out: Optional[Path]) -> Optional[str]:
    """Why `out` cannot be written (None if it can): it is a directory, its directory does
    not exist. Checked before the fit, not after the table (the CLI refuses an input)."""
    if out is None:
        return None
    if out.is_file():
        # `dwt fit --json run1.csv run2.csv` names a log as the JSON: only an earlier
        # result (JSON) is replaced.
        try:
            json.loads(out.read_text(encoding="utf-8"))
        except (ValueError, OSError):
            return f"{out} exists and is not a JSON file (a log?): it would be overwritten"
    if out.is_dir():
        return f"{out} is a directory"
    if not out.parent.resolve().is_dir():
        return f"no such directory: {out.parent}"
    return None
