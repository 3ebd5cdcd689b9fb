"""The Simulink study of report §3.6: the continuous robot (lib plant_step, RK4) under the
torque law (lib wheel_torque), discrete with a zero-order hold or continuous. Or, with
loop "firmware", the firmware's control loop (lib ControlLoop) on the robot driven through
its DC motors (lib MotorRig). The whole run is one call into the native binding
(dwt_simulate); Python only sets it up."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np
import numpy.typing as npt

from . import _native, model
from .csvlog import COLUMNS


class SimError(ValueError):
    """Options refused (bad combination) or the library refused the run."""


INT32_MAX = 2**31 - 1   # the step counts are int32 fields of dwt_sim_config
MAX_ROWS = 1_000_000    # output rows of one run (20 doubles each: 160 MB)


@dataclass
class SimOptions:
    trajectory: str
    rho: Optional[float] = None          # default: model.paper_rho(trajectory)
    dynamics: str = "full"               # full | linearized
    controller: str = "paper"            # paper | feedforward | computed-torque
    period_ms: Optional[float] = 50.0    # None: continuous controller
    duration: Optional[float] = None     # default: trajectory duration + 1 s
    dt_ms: float = 1.0                   # integration step
    sample_ms: float = 10.0              # output row interval
    # The robot simulated against the one the controller is tuned for (report §5: is the
    # configuration-dependent control fit for other inertial or geometric parameters?)
    plant_inertia_scale: float = 1.0     # its I(alpha) and C as a multiple of the report's
    plant_wheel_radius: Optional[float] = None  # [m]; default: the controller's (params.h)
    # How its motors' torques reach the wheels (firmware loop only: the torque loop has no
    # motors): "report", eqs. 91-92, as the controller assumes; "virtual-work", M(alpha)^T
    # (docs/design.md, "The report's torque map").
    plant_torque_map: str = "report"
    # loop "torque": the torque law on the robot (§3.6). "firmware": the firmware's control
    # loop (lib ControlLoop: encoder counts, the voltage law, duty) driving the robot
    # through its DC motors, whose rotors lose motor_coulomb c tanh(phid) + motor_viscous b
    # phid, with the loop compensating `compensation` (c, b) on both motors.
    loop: str = "torque"
    motor_coulomb: float = 0.0           # [N m] at each rotor
    motor_viscous: float = 0.0           # [N m s/rad]
    compensation: Tuple[float, float] = (0.0, 0.0)
    # Friction at the joint between the planet-carrier and the chassis (either loop): a
    # torque -(b alpha_dot + c tanh(alpha_dot / 0.01 rad/s)) on alpha.
    joint_viscous: float = 0.0           # b [N m s/rad]
    joint_coulomb: float = 0.0           # c [N m]
    # The firmware loop's compensation of it (c, b), as `dwt friction --joint` sets the
    # robot's (control.h joint_compensation).
    joint_compensation: Tuple[float, float] = (0.0, 0.0)
    # Friction at the wheel axles (either loop): -(b w + c tanh(w / 0.05 rad/s)) on each
    # wheel, w its rate about its axle: the front wheels' in the planet-carrier, the rear
    # wheels' in the chassis (dynamics.h AxleFriction). The rear wheels' track and radius
    # are not in the report: assumed l6 = l5, r6 = r unless given.
    front_axle_viscous: float = 0.0      # b [N m s/rad]
    front_axle_coulomb: float = 0.0      # c [N m]
    rear_axle_viscous: float = 0.0
    rear_axle_coulomb: float = 0.0
    rear_track: float = 0.200            # l6 [m], ASSUMED (dynamics.h kAssumedRearTrack)
    rear_wheel_radius: float = 0.040     # r6 [m], ASSUMED (dynamics.h kAssumedRearRadius)
    # The firmware loop given the alpha sensor's reading of the true alpha at every control
    # step (as `dwt alpha` sets the robot's up), instead of dead-reckoning it (eq. 103).
    alpha_sensor: bool = False


# Accepted plant mismatch: within a factor of 4 of the report's inertia, within 25 % of
# the wheel radius the controller assumes.
INERTIA_SCALE_RANGE = (0.25, 4.0)
WHEEL_RADIUS_RANGE = (0.75, 1.25)  # x params.h's r


@dataclass
class Summary:
    peak_tau1: float
    peak_tau2: float
    rms_path_error: float
    max_path_error: float

    def line(self, label: str = "") -> str:
        head = f"{label}: " if label else ""
        return (f"{head}peak |tau1| {self.peak_tau1:.4f} N m, |tau2| {self.peak_tau2:.4f} N m; "
                f"planet-carrier path error RMS {self.rms_path_error * 1000:.2f} mm, "
                f"max {self.max_path_error * 1000:.2f} mm")


@dataclass
class SimResult:
    options: SimOptions
    rho: float
    duration: float
    data: npt.NDArray[np.float64]        # (rows, 20) in COLUMNS order
    summary: Summary
    final_energy: float
    wall_time: float
    # firmware loop: max |its alpha estimate - the true alpha| over its control steps [rad]
    max_alpha_error: float = 0.0
    columns: tuple = field(default=tuple(COLUMNS))

    def column(self, name: str) -> npt.NDArray[np.float64]:
        return self.data[:, list(self.columns).index(name)]

    def label(self) -> str:
        o = self.options
        per = "continuous" if o.period_ms is None else f"{o.period_ms:g} ms"
        plant = ""
        if o.plant_inertia_scale != 1.0:
            plant += f" plant-inertia x{o.plant_inertia_scale:g}"
        if o.plant_wheel_radius is not None:
            plant += f" plant-r={o.plant_wheel_radius * 1000:g} mm"
        if o.joint_viscous or o.joint_coulomb:
            plant += f" joint-friction c={o.joint_coulomb:g} b={o.joint_viscous:g}"
        if o.front_axle_viscous or o.front_axle_coulomb:
            plant += (f" front-axle-friction c={o.front_axle_coulomb:g} "
                      f"b={o.front_axle_viscous:g}")
        if o.rear_axle_viscous or o.rear_axle_coulomb:
            plant += (f" rear-axle-friction c={o.rear_axle_coulomb:g} b={o.rear_axle_viscous:g}"
                      f" l6={o.rear_track * 1000:g} mm r6={o.rear_wheel_radius * 1000:g} mm")
        if o.loop == "firmware":
            plant += " firmware-loop"
            if o.motor_coulomb or o.motor_viscous:
                plant += f" friction c={o.motor_coulomb:g} b={o.motor_viscous:g}"
            if any(o.compensation):
                plant += f" compensated c={o.compensation[0]:g} b={o.compensation[1]:g}"
            if any(o.joint_compensation):
                plant += (f" joint-compensated c={o.joint_compensation[0]:g} "
                          f"b={o.joint_compensation[1]:g}")
            if o.alpha_sensor:
                plant += " alpha-sensor"
            if o.plant_torque_map != "report":
                plant += f" torque-map={o.plant_torque_map}"
        return (f"{o.trajectory} {o.controller} {o.dynamics} rho={self.rho:g} {per}{plant}")


LOOPS = {"torque": 0, "firmware": 1}
MOTOR_FRICTION_MAX = 100.0   # the simulated robot's bound on its --motor-*/--joint-* friction
# The rear wheels' track and radius: within a factor of 2 of the assumed (the simulator's).
REAR_TRACK_RANGE = (0.100, 0.400)          # [m]
REAR_WHEEL_RADIUS_RANGE = (0.020, 0.080)   # [m]


def _check_loop(opts: SimOptions) -> None:
    """The firmware loop's options: only with it, in range, and with a period the loop takes."""
    if opts.loop not in LOOPS:
        raise SimError(f"unknown loop {opts.loop!r} (torque or firmware)")
    if opts.plant_torque_map not in model.TORQUE_MAPS:
        raise SimError(f"unknown torque map {opts.plant_torque_map!r} "
                       f"({' or '.join(model.TORQUE_MAPS)})")
    for name, v, (lo, hi) in (
            ("joint viscous friction", opts.joint_viscous, (0, MOTOR_FRICTION_MAX)),
            ("joint Coulomb friction", opts.joint_coulomb, (0, MOTOR_FRICTION_MAX)),
            ("front axle viscous friction", opts.front_axle_viscous, (0, MOTOR_FRICTION_MAX)),
            ("front axle Coulomb friction", opts.front_axle_coulomb, (0, MOTOR_FRICTION_MAX)),
            ("rear axle viscous friction", opts.rear_axle_viscous, (0, MOTOR_FRICTION_MAX)),
            ("rear axle Coulomb friction", opts.rear_axle_coulomb, (0, MOTOR_FRICTION_MAX)),
            ("the rear track", opts.rear_track, REAR_TRACK_RANGE),
            ("the rear wheel radius", opts.rear_wheel_radius, REAR_WHEEL_RADIUS_RANGE)):
        if not (math.isfinite(v) and lo <= v <= hi):
            raise SimError(f"{name} must be in [{lo:g}, {hi:g}], not {v:g}")
    if opts.loop == "torque":
        if (opts.motor_coulomb or opts.motor_viscous or any(opts.compensation) or
                any(opts.joint_compensation)):
            raise SimError("motor friction and its compensation need the firmware loop "
                           "(--loop firmware): the torque loop has no motors")
        if opts.alpha_sensor:
            raise SimError("the alpha sensor needs the firmware loop (--loop firmware): the "
                           "torque law is given the true alpha")
        if opts.plant_torque_map != "report":
            raise SimError("the plant's torque map needs the firmware loop (--loop firmware): "
                           "the torque loop applies wheel torques, not motor torques")
        return
    if opts.period_ms is None:
        raise SimError("the firmware loop runs at a period (--period-ms), not --continuous")
    if not 1.0 <= opts.period_ms <= 100.0:
        raise SimError(f"the firmware loop takes periods of 1..100 ms, not {opts.period_ms:g}")
    for name, v in (("motor Coulomb friction", opts.motor_coulomb),
                    ("motor viscous friction", opts.motor_viscous)):
        if not (math.isfinite(v) and 0 <= v <= MOTOR_FRICTION_MAX):
            raise SimError(f"{name} must be in [0, {MOTOR_FRICTION_MAX:g}], not {v:g}")
    c, b = opts.compensation
    if not model.friction_ok(c, b):
        c_max, b_max, _ = model.friction_limits()
        raise SimError(f"the compensation c = {c:g} N m, b = {b:g} N m s/rad is outside what "
                       f"the loop takes (0 <= c < {c_max:g}, 0 <= b < {b_max:g})")
    c, b = opts.joint_compensation
    if not model.friction_ok(c, b, model.JOINT_FRICTION):
        c_max, b_max, _ = model.friction_limits(model.JOINT_FRICTION)
        raise SimError(f"the joint's compensation c = {c:g} N m, b = {b:g} N m s/rad is "
                       f"outside what the loop takes (0 <= c < {c_max:g}, 0 <= b < {b_max:g})")


def _steps(ms: float, dt_ms: float, what: str, way_out: str) -> int:
    ratio = ms / dt_ms
    if not ratio <= INT32_MAX:   # also inf
        raise SimError(f"{what} {ms:g} ms is {ratio:.4g} integration steps of {dt_ms:g} ms, "
                       f"more than {INT32_MAX}; {way_out}")
    n = int(round(ratio))
    if n < 1 or abs(n * dt_ms - ms) > 1e-9 * max(1.0, ms):
        raise SimError(f"{what} {ms:g} ms is not a whole number of {dt_ms:g} ms integration steps")
    return n


def simulate(opts: SimOptions) -> SimResult:
    """Runs one simulation. Raises SimError for refused options, NativeLibraryError if the
    binding is missing."""
    if opts.trajectory not in model.TRAJECTORIES:
        raise SimError(f"unknown trajectory {opts.trajectory!r}")
    if opts.controller not in model.CONTROLLERS:
        raise SimError(f"unknown controller {opts.controller!r}")
    if opts.dynamics not in model.DYNAMICS:
        raise SimError(f"unknown dynamics {opts.dynamics!r}")
    rho = model.paper_rho(opts.trajectory) if opts.rho is None else float(opts.rho)
    for name, v in (("rho", rho), ("the integration step", opts.dt_ms),
                    ("the control period", opts.period_ms),
                    ("the sample interval", opts.sample_ms), ("the duration", opts.duration)):
        if v is not None and not math.isfinite(v):
            raise SimError(f"{name} must be finite, not {v}")
    if not rho > 0:
        raise SimError("rho must be > 0")
    lo, hi = INERTIA_SCALE_RANGE
    if not lo <= opts.plant_inertia_scale <= hi:
        raise SimError(f"the plant's inertia scale must be within {lo:g}..{hi:g}, not "
                       f"{opts.plant_inertia_scale:g}")
    r_nominal = model.params().r
    wheel_radius = r_nominal if opts.plant_wheel_radius is None else opts.plant_wheel_radius
    lo, hi = (k * r_nominal for k in WHEEL_RADIUS_RANGE)
    if not lo <= wheel_radius <= hi:
        raise SimError(f"the plant's wheel radius must be within {lo * 1000:g}..{hi * 1000:g} mm "
                       f"(the controller's {r_nominal * 1000:g} mm +-25 %), not "
                       f"{wheel_radius * 1000:g} mm")
    if not 0 < opts.dt_ms <= 1.0:
        raise SimError("the integration step must be in (0, 1] ms")
    _check_loop(opts)
    if opts.period_ms is None:
        per_control = 1
        # Continuous: the law is evaluated at every integration step, so the step is the
        # period that must stay well inside the closed loop's time constant 1/rho.
        if rho * opts.dt_ms / 1000.0 >= 1.0:
            raise SimError(f"rho x integration step = {rho * opts.dt_ms / 1000:g} >= 1: the "
                           "continuous law is evaluated every --dt-ms (use a smaller rho "
                           "or --dt-ms)")
    else:
        if not opts.period_ms > 0:
            raise SimError("the control period must be > 0")
        if rho * opts.period_ms / 1000.0 >= 1.0:
            raise SimError(f"rho x period = {rho * opts.period_ms / 1000:g} >= 1: the discrete "
                           "loop would ring or go unstable (the library refuses it too)")
        per_control = _steps(opts.period_ms, opts.dt_ms, "the control period",
                             "use a shorter period (--period-ms) or a larger --dt-ms")
    per_sample = _steps(opts.sample_ms, opts.dt_ms, "the sample interval",
                        "use a shorter interval (--sample-ms) or a larger --dt-ms")
    duration = (model.trajectory_duration(opts.trajectory) + 1.0
                if opts.duration is None else float(opts.duration))
    if not duration > 0:
        raise SimError("the duration must be > 0")
    dt = opts.dt_ms / 1000.0
    if duration < dt:
        raise SimError(f"the duration {duration:g} s is shorter than one integration step "
                       f"({opts.dt_ms:g} ms)")
    steps = duration / dt - 1e-9
    if not steps <= INT32_MAX:   # also inf
        raise SimError(f"the duration {duration:g} s is {steps:.4g} integration steps of "
                       f"{opts.dt_ms:g} ms, more than {INT32_MAX}; use a shorter --duration "
                       "or a larger --dt-ms")
    n_steps = int(math.ceil(steps))
    duration = n_steps * dt  # what is simulated: a whole number of steps
    n_rows = n_steps // per_sample + 2   # dwt_sim_rows: t = 0, every sample, the end
    if n_rows > MAX_ROWS:
        raise SimError(f"{duration:g} s sampled every {opts.sample_ms:g} ms is {n_rows} rows, "
                       f"more than {MAX_ROWS}; use a larger sample interval (--sample-ms) "
                       "or a shorter --duration")

    lib = _native.lib()
    x5, y5, th5, alpha = model.INITIAL_POSE
    cfg = _native.SimConfig(
        kind=model.TRAJECTORIES[opts.trajectory], mode=model.CONTROLLERS[opts.controller],
        dynamics=model.DYNAMICS[opts.dynamics], steps_per_control=per_control,
        steps_per_sample=per_sample, n_steps=n_steps, rho=rho, dt=dt,
        x5=x5, y5=y5, th5=th5, alpha=alpha,
        plant_inertia_scale=opts.plant_inertia_scale, plant_wheel_radius=wheel_radius,
        loop=LOOPS[opts.loop], motor_coulomb=opts.motor_coulomb,
        motor_viscous=opts.motor_viscous, comp_coulomb=opts.compensation[0],
        comp_viscous=opts.compensation[1], joint_viscous=opts.joint_viscous,
        joint_coulomb=opts.joint_coulomb, comp_joint_coulomb=opts.joint_compensation[0],
        comp_joint_viscous=opts.joint_compensation[1], alpha_sensor=int(opts.alpha_sensor),
        plant_virtual_work=int(opts.plant_torque_map == "virtual-work"),
        front_axle_viscous=opts.front_axle_viscous, front_axle_coulomb=opts.front_axle_coulomb,
        rear_axle_viscous=opts.rear_axle_viscous, rear_axle_coulomb=opts.rear_axle_coulomb,
        rear_track=opts.rear_track, rear_wheel_radius=opts.rear_wheel_radius)
    rows = int(lib.dwt_sim_rows(cfg))
    if rows != n_rows:   # the config did not reach the library as meant
        raise SimError(f"the library counts {rows} rows for {n_rows}: config not taken as given")
    ncol = int(lib.dwt_sim_columns())
    assert ncol == len(COLUMNS)
    out = np.zeros((rows, ncol))
    stats = _native.SimStats()
    t0 = time.perf_counter()
    rc = lib.dwt_simulate(cfg, out.ctypes.data_as(_native.c_double_p), rows, stats)
    wall = time.perf_counter() - t0
    if rc != 0:
        why = model.status_name(rc) if opts.loop == "firmware" and rc > 0 else f"code {rc}"
        raise SimError(f"the library refused the simulation ({why})")
    data = out if stats.rows == rows else out[: stats.rows].copy()
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():  # a stiff robot makes the explicit step unstable: no run to summarize
        t_bad = data[int(np.argmax(bad)), COLUMNS.index("t_s")]
        raise SimError(f"the simulation diverged at t = {t_bad:g} s (its state no longer "
                       "finite): a robot this stiff (its friction, or a small inertia) needs "
                       f"a smaller integration step than {opts.dt_ms:g} ms (--dt-ms)")
    summary = Summary(stats.peak_tau1, stats.peak_tau2, stats.rms_path_error,
                      stats.max_path_error)
    return SimResult(opts, rho, duration, data, summary, stats.final_energy, wall,
                     stats.max_alpha_error)


def summarize(t: npt.NDArray[np.float64], tau1: npt.NDArray[np.float64],
              tau2: npt.NDArray[np.float64], x5: npt.NDArray[np.float64],
              y5: npt.NDArray[np.float64], x5_ref: npt.NDArray[np.float64],
              y5_ref: npt.NDArray[np.float64]) -> Summary:
    """The summary of a logged run (one sample per row), the same quantities as simulate()."""
    if t.size == 0:
        return Summary(0.0, 0.0, 0.0, 0.0)
    e = np.hypot(x5 - x5_ref, y5 - y5_ref)
    return Summary(float(np.max(np.abs(tau1))), float(np.max(np.abs(tau2))),
                   float(np.sqrt(np.mean(e ** 2))), float(np.max(e)))
