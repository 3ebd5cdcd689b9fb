"""The robot model and controller of lib/dwt, through the native binding (never retyped).

Matrices are 2x2 numpy arrays, vectors length-2 arrays; SI units (docs/design.md)."""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Dict, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from . import _native

ArrayLike = Union[float, Sequence[float], npt.NDArray[np.float64]]
Array = npt.NDArray[np.float64]

TRAJECTORIES: Dict[str, int] = {"step": 1, "straight": 2, "rotation": 3, "circle": 4,
                                "parking": 5}
CONTROLLERS: Dict[str, int] = {"paper": 0, "feedforward": 1, "computed-torque": 2}
DYNAMICS: Dict[str, int] = {"full": 0, "linearized": 1}

# Initial pose of the Simulink model, report Fig. 22.
INITIAL_POSE: Tuple[float, float, float, float] = (0.0, 0.0, float(np.pi / 2), 0.0)


@dataclass(frozen=True)
class Params:
    """The library's default dwt::Params (the fields the host needs)."""
    r: float                   # wheel radius [m]
    l5: float                  # front track [m]
    l0: float                  # planet-carrier to chassis axle distance [m]
    wheel_rate_limit: float    # [rad/s]
    wheel_torque_limit: float  # [N m]
    gearhead: float            # rotor turns per gearhead output turn
    n1: float                  # N_{1,m1}
    n2: float                  # N_{2,m2}


def _ptr(a: Array) -> "ctypes._Pointer[ctypes.c_double]":
    return a.ctypes.data_as(_native.c_double_p)


def _mat(fn_name: str, *args: float) -> Array:
    out = np.empty(4)
    getattr(_native.lib(), fn_name)(*args, _ptr(out))
    return out.reshape(2, 2)


def _vec(fn_name: str, *args: float) -> Array:
    out = np.empty(2)
    getattr(_native.lib(), fn_name)(*args, _ptr(out))
    return out


def _pair(v: ArrayLike) -> Tuple[float, float]:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (2,):
        raise ValueError(f"expected a 2-vector, got shape {np.shape(v)}")
    return float(a[0]), float(a[1])


def params() -> Params:
    out = np.empty(8)
    _native.lib().dwt_params(_ptr(out))
    return Params(*[float(x) for x in out])


def motor_params() -> Dict[str, float]:
    """The motor defaults of dwt::Params: resistance [ohm], k_tau [N m/A], k_emf [V s/rad],
    battery [V], viscous [N m s/rad] and coulomb [N m] (rotor friction, simulation only)."""
    out = np.empty(6)
    _native.lib().dwt_motor_params(_ptr(out))
    names = ("resistance", "k_tau", "k_emf", "battery", "viscous", "coulomb")
    return dict(zip(names, (float(x) for x in out)))


def rho_min() -> float:
    """dwt::kRhoMin [1/s]: the smallest rho the control loop (and the firmware) takes."""
    return float(_native.lib().dwt_rho_min())


def status_name(status: int) -> str:
    """dwt::Status's name (params.h), e.g. "bad gain"."""
    return str(_native.lib().dwt_status_name(int(status)).decode())


# ---- friction compensation (control.h, Friction) ------------------------------------------

JOINT_FRICTION = 3   # dwt::kJointFriction: friction_limits' and friction_ok's `at` for the joint


def friction_limits(at: int = 1) -> Tuple[float, float, float]:
    """(c max [N m], b max [N m s/rad], ramp) that the loop takes for motor `at` (1, 2):
    kCoulombMax, kViscousMax, kFrictionRamp [rad/s] of rotor speed; or the joint's
    (JOINT_FRICTION): kJointCoulombMax, kJointViscousMax, kJointRamp [rad/s] of alphadot.
    c and b are accepted in [0, max), the Coulomb term ramps in over +-ramp."""
    out = np.empty(3)
    _native.lib().dwt_friction_limits(int(at), _ptr(out))
    return float(out[0]), float(out[1]), float(out[2])


def friction_ok(coulomb: float, viscous: float, at: int = 1) -> bool:
    """What the firmware accepts at motor `at` or the joint (dwt::friction_ok_at)."""
    return bool(_native.lib().dwt_friction_ok(int(at), float(coulomb), float(viscous)))


def friction_torque(coulomb: float, viscous: float, phid_desired: float) -> float:
    """The rotor torque [N m] the voltage law adds at a desired rotor speed [rad/s]."""
    return float(_native.lib().dwt_friction_torque(float(coulomb), float(viscous),
                                                   float(phid_desired)))


# ---- dynamics (eqs. 105, 108, 109, 116) --------------------------------------------------

def inertia(alpha: float) -> Array:
    """I(alpha), eq. 108 [kg m^2]."""
    return _mat("dwt_inertia", float(alpha))


def inertia_derivative(alpha: float) -> Array:
    """dI/dalpha [kg m^2/rad]."""
    return _mat("dwt_inertia_derivative", float(alpha))


def coriolis(alpha: float, thetadot: ArrayLike) -> Array:
    """C(alpha, thetadot), eq. 109 [kg m^2/s]."""
    t1, t2 = _pair(thetadot)
    return _mat("dwt_coriolis", float(alpha), t1, t2)


def forward_dynamics(alpha: float, thetadot: ArrayLike, tau: ArrayLike,
                     dynamics: str = "full") -> Array:
    """thetaddot = I^-1 (tau - C thetadot), eq. 116 (C = 0 when linearized)."""
    t1, t2 = _pair(thetadot)
    u1, u2 = _pair(tau)
    out = np.empty(2)
    rc = _native.lib().dwt_forward_dynamics(DYNAMICS[dynamics], float(alpha), t1, t2, u1, u2,
                                            _ptr(out))
    if rc != 0:
        raise ValueError(f"bad dynamics {dynamics!r}")
    return out


# Plant state vector: th1, th2, thd1, thd2, x5, y5, th5, alpha.
def initial_state() -> Array:
    s = np.zeros(8)
    s[4:8] = INITIAL_POSE
    return s


def plant_step(state: ArrayLike, tau: ArrayLike, dt: float, dynamics: str = "full") -> Array:
    """One RK4 step of the library's plant with the wheel torques held; returns the new state."""
    s = np.array(state, dtype=float).reshape(8).copy()
    u1, u2 = _pair(tau)
    _native.lib().dwt_plant_step(DYNAMICS[dynamics], _ptr(s), u1, u2, float(dt))
    return s


def kinetic_energy(state: ArrayLike) -> float:
    s = np.ascontiguousarray(state, dtype=float).reshape(8)
    return float(_native.lib().dwt_kinetic_energy(_ptr(s)))


# ---- kinematics ----------------------------------------------------------------------------

def output_matrix() -> Array:
    """H of eq. 114: y = (v5, w5) = H thetadot."""
    return _mat("dwt_output_matrix")


def output_matrix_inverse() -> Array:
    return _mat("dwt_output_matrix_inverse")


def outputs(thetadot: ArrayLike) -> Array:
    """(v5, w5) from wheel rates; thetadot is (2,) or (N, 2), the result has the same shape."""
    x = np.asarray(thetadot, dtype=float)
    return x @ output_matrix().T


def alpha_rate(alpha: float, thetadot: ArrayLike) -> float:
    """eq. 103."""
    t1, t2 = _pair(thetadot)
    return float(_native.lib().dwt_alpha_rate(float(alpha), t1, t2))


def chassis_twist(alpha: float, thetadot: ArrayLike) -> Array:
    """(v6, w6), eqs. 13-14."""
    t1, t2 = _pair(thetadot)
    return _vec("dwt_chassis_twist", float(alpha), t1, t2)


def chassis_pose(x5: ArrayLike, y5: ArrayLike, th5: ArrayLike,
                 alpha: ArrayLike) -> Tuple[Array, Array, Array]:
    """(x6, y6, th6) from the planet-carrier pose, eq. 15; arrays of any equal shape."""
    arrs = np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in (x5, y5, th5, alpha)])
    shape = arrs[0].shape
    ins = [np.ascontiguousarray(a.reshape(-1)) for a in arrs]
    n = ins[0].size
    outs = [np.empty(n) for _ in range(3)]
    _native.lib().dwt_chassis_pose_n(n, *[_ptr(a) for a in ins], *[_ptr(o) for o in outs])
    return outs[0].reshape(shape), outs[1].reshape(shape), outs[2].reshape(shape)


def integrate_pose(pose: ArrayLike, thetadot: ArrayLike, dt: float) -> Array:
    """Pose (x5, y5, th5, alpha) advanced by dt with the wheel rates held."""
    p = np.array(pose, dtype=float).reshape(4).copy()
    t1, t2 = _pair(thetadot)
    _native.lib().dwt_integrate_pose(_ptr(p), t1, t2, float(dt))
    return p


def integrate_carrier(pose: ArrayLike, y: ArrayLike, dt: float) -> Array:
    """Planet-carrier pose advanced by dt with (v5, w5) held (the reference path)."""
    p = np.array(pose, dtype=float).reshape(4).copy()
    v, w = _pair(y)
    _native.lib().dwt_integrate_carrier(_ptr(p), v, w, float(dt))
    return p


def motor_speed_matrix(alpha: float) -> Array:
    """M(alpha) with w_m = M thetadot (eqs. 41, 72)."""
    return _mat("dwt_motor_speed_matrix", float(alpha))


def motor_speeds(alpha: float, thetadot: ArrayLike) -> Array:
    """Gearhead output speeds [rad/s] from the wheel rates."""
    t1, t2 = _pair(thetadot)
    return _vec("dwt_motor_speeds", float(alpha), t1, t2)


def wheel_rates(alpha: float, motor: ArrayLike) -> Array:
    """Wheel rates from the gearhead output speeds (a 2x2 solve at alpha)."""
    m1, m2 = _pair(motor)
    return _vec("dwt_wheel_rates", float(alpha), m1, m2)


def motor_torques(tau_wheel: ArrayLike) -> Array:
    """eqs. 91-92."""
    return _vec("dwt_motor_torques", *_pair(tau_wheel))


def wheel_torques(tau_motor: ArrayLike) -> Array:
    return _vec("dwt_wheel_torques", *_pair(tau_motor))


TORQUE_MAPS = ("report", "virtual-work")


def motor_torques_virtual_work(alpha: float, tau_wheel: ArrayLike) -> Array:
    """The motor shaft torques whose virtual work is that of the wheel torques at alpha:
    M(alpha)^-T tau (docs/design.md, "The report's torque map"), where eqs. 91-92 give
    motor_torques."""
    return _vec("dwt_motor_torques_virtual_work", float(alpha), *_pair(tau_wheel))


def wheel_torques_virtual_work(alpha: float, tau_motor: ArrayLike) -> Array:
    """M(alpha)^T tau_motor: the motors' generalized torques on the wheel angles."""
    return _vec("dwt_wheel_torques_virtual_work", float(alpha), *_pair(tau_motor))


def motor_torques_by(torque_map: str, alpha: float, tau_wheel: ArrayLike) -> Array:
    """The motor shaft torques for wheel torques by one of TORQUE_MAPS."""
    if torque_map == "report":
        return motor_torques(tau_wheel)
    if torque_map == "virtual-work":
        return motor_torques_virtual_work(alpha, tau_wheel)
    raise ValueError(f"unknown torque map {torque_map!r}; one of {', '.join(TORQUE_MAPS)}")


# ---- trajectories and control -------------------------------------------------------------

def _kind(kind: Union[str, int]) -> int:
    if isinstance(kind, str):
        if kind not in TRAJECTORIES:
            raise ValueError(f"unknown trajectory {kind!r}; one of {', '.join(TRAJECTORIES)}")
        return TRAJECTORIES[kind]
    return int(kind)


def paper_rho(kind: Union[str, int]) -> float:
    """The gain rho [1/s] the report runs the trajectory with (2.78 for the step, 10 for
    the others; lib/dwt's paper_rho, which the firmware's joystick uses too)."""
    rho = float(_native.lib().dwt_paper_rho(_kind(kind)))
    if rho < 0:
        raise ValueError(f"trajectory {kind!r} refused by the library")
    return rho


def trajectory_duration(kind: Union[str, int]) -> float:
    """Duration [s] of the Appendix B trajectory."""
    d = float(_native.lib().dwt_trajectory_duration(_kind(kind)))
    if d < 0:
        raise ValueError(f"trajectory {kind!r} refused by the library")
    return d


def trajectory_reference(kind: Union[str, int], t: ArrayLike) -> Array:
    """Reference input at times t: array (N, 4) of v5_d, w5_d, dv5_d/dt, dw5_d/dt."""
    ts = np.ascontiguousarray(np.atleast_1d(np.asarray(t, dtype=float)))
    out = np.empty((ts.size, 4))
    rc = _native.lib().dwt_trajectory_sample(_kind(kind), ts.size, _ptr(ts), _ptr(out))
    if rc != 0:
        raise ValueError(f"trajectory {kind!r} refused by the library (status {rc})")
    return out


def gain_matrix(rho: float, alpha: float) -> Array:
    """K = rho I(alpha), eq. 126."""
    return _mat("dwt_gain_matrix", float(rho), float(alpha))


def saturate(v: ArrayLike, limit: float) -> Array:
    return _vec("dwt_saturate", *_pair(v), float(limit))


def wheel_torque(mode: Union[str, int], rho: float, alpha: float, thetadot: ArrayLike,
                 yd: ArrayLike, yd_dot: ArrayLike = (0.0, 0.0)) -> Tuple[Array, Array]:
    """One evaluation of the torque law: (desired wheel rates, wheel torques), saturated."""
    m = CONTROLLERS[mode] if isinstance(mode, str) else int(mode)
    out = np.empty(4)
    rc = _native.lib().dwt_wheel_torque(m, float(rho), float(alpha), *_pair(thetadot),
                                        *_pair(yd), *_pair(yd_dot), _ptr(out))
    if rc != 0:
        raise ValueError(f"bad controller mode {mode!r}")
    return out[:2].copy(), out[2:].copy()
