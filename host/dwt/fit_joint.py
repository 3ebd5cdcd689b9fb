"""`dwt fit`'s joint fit: the friction at the carrier-chassis joint (angle alpha) together
with both motors' rotor friction (fit_joint_friction). Docstring: see fit.py's, "Friction
at the joint"."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .fit import (MIN_FRICTION_ROWS, MIN_ROTOR_SPEED, MIN_SPEED_SPREAD, Array, FrictionFit,
                  FrictionSystem, IndexArray, MotorFit, MotorRows, friction_row,
                  friction_system, trimmed)

# [rad/s] Rows with |alphadot| below are left out of the joint fit. The measured alphadot
# is J . (thd_j + thd_{j+1}) / 2 from two periods' encoder counts: with 512 counts per
# rotor turn, the gearhead and J M^-1 ~ (1/3, 1/3) it errs by up to ~0.021 rad/s at 10 ms
# (std ~0.006), ~0.004 at 50 ms. Above 0.05 the true rate is then > 0.029 rad/s, of known
# sign, and the simulator's tanh(alphadot / 0.01) is > 0.994 there: sign() is the joint's
# Coulomb column to < 0.6 % at the edge, far less on average. (0.02 to 0.2 gave the same
# c_J, b_J within their standard errors on the simulator's circle and parking logs.)
ALPHA_RATE_MIN = 0.05
# Stacked equations (both motors) where alpha moves, at least: about MIN_FRICTION_ROWS per
# motor, as each motor's own fit needs.
MIN_JOINT_ROWS = 2 * MIN_FRICTION_ROWS
# The joint's columns are told from the motors' by what is left of them after projecting
# onto the four motor columns: separation() is the smallest singular value of that rest
# (columns scaled to unit norm first; 1: orthogonal to the motors', 0: within their span).
# Its inverse is how much the joint's standard errors grow over orthogonal columns, and
# how much a model error that lies along the motor columns (K_tau off by x % puts x % of
# the motion torque there) may leak into c_J and b_J. Below 0.15 that is > 6.7x, on a
# joint torque that is only ~1/6 of a row's residual on the rotors (g ~ 0.01): the
# simulator's circle alone (0.08) gave c_J 2-3x off, beyond its standard errors; parking
# (0.27-0.30) and a rotation in place (~0.02-0.07) are clear of it by about 2x.
MIN_SEPARATION = 0.15
RUN_ADVICE = ("log a run in which alpha moves while the carrier drives (`dwt hil "
              "--trajectory parking`, or a parking manoeuvre logged with `dwt log`) and fit "
              "it with the others")
UNKNOWNS = ("c1", "b1", "c2", "b2", "c_J", "b_J")


@dataclass(frozen=True)
class JointFrictionFit:
    """Friction at the alpha joint, tau_J = -(b_J alphadot + c_J sign(alphadot)), and the
    motors' rotor friction fitted with it (`motors`, one FrictionFit each), or why not."""
    coulomb: Optional[float]        # c_J [N m]
    se_coulomb: Optional[float]
    viscous: Optional[float]        # b_J [N m s/rad]
    se_viscous: Optional[float]
    motors: List[FrictionFit]       # the joint-aware c, b of motors 1 and 2
    rows: int                       # equations used, both motors
    rms_residual: Optional[float]   # [N m]
    refused: Optional[str] = None   # why there is no fit (None: fitted)
    separation: Optional[float] = None   # of the joint's columns from the motors' (above)

    def as_json(self) -> Dict[str, object]:
        """The keys `dwt friction --from-fit` reads ("coulomb", "viscous", "refused", and
        "motors"[i]["coulomb"/"viscous"]); the separation is in the table only."""
        return {"coulomb": self.coulomb, "viscous": self.viscous,
                "se_coulomb": self.se_coulomb, "se_viscous": self.se_viscous,
                "motors": [_motor_json(f) for f in self.motors], "rows": self.rows,
                "rms_residual": self.rms_residual, "refused": self.refused}


def _motor_json(f: FrictionFit) -> Dict[str, object]:
    return {"motor": f.motor, "coulomb": f.coulomb, "viscous": f.viscous,
            "se_coulomb": f.se_coulomb, "se_viscous": f.se_viscous, "rows": f.rows,
            "rms_residual": f.rms_residual, "k_tau": f.k_tau, "constants": f.constants,
            "refused": f.refused}


@dataclass(frozen=True)
class _Block:
    """One motor's equations where alpha moves: rows j, regressors, y = K_tau i - tau_need."""
    j: IndexArray
    a: Array          # (n, 6): the columns of UNKNOWNS, the other motor's two zero
    y: Array
    eqs: FrictionSystem


def _block(rows: MotorRows, m: int, eqs: FrictionSystem) -> _Block:
    """Motor m's (0 or 1) rows of fit_friction's selection where |alphadot| > ALPHA_RATE_MIN,
    with the columns sign(phid), phid (its own), g_m sign(alphadot), g_m alphadot."""
    rate, gain = rows.column("alpha_rate")[eqs.j], rows.column("joint_gain")[eqs.j]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(gain) & (np.abs(rate) > ALPHA_RATE_MIN)
    a = np.zeros((int(ok.sum()), len(UNKNOWNS)))
    w = eqs.w[ok]
    a[:, 2 * m], a[:, 2 * m + 1] = np.sign(w), w
    a[:, 4], a[:, 5] = gain[ok] * np.sign(rate[ok]), gain[ok] * rate[ok]
    return _Block(eqs.j[ok], a, eqs.y[ok], eqs)


def separation(a: Array, motor_cols: int = 4) -> float:
    """Smallest singular value of the joint columns' part orthogonal to the motor columns
    (the first motor_cols), all columns scaled to unit norm: see MIN_SEPARATION."""
    norms = np.linalg.norm(a, axis=0)
    if not np.all(norms > 0):
        return 0.0
    u = a / norms
    q, _ = np.linalg.qr(u[:, :motor_cols])
    rest = u[:, motor_cols:] - q @ (q.T @ u[:, motor_cols:])
    return float(np.linalg.svd(rest, compute_uv=False)[-1])


def _why_not(blocks: Sequence[_Block], a: Array) -> Optional[str]:
    """Why these equations cannot give the joint's friction (None: they can)."""
    for m, b in enumerate(blocks):
        if b.eqs.j.size < MIN_FRICTION_ROWS:
            return (f"motor {m + 1}: {b.eqs.j.size} rows with |phid| > {MIN_ROTOR_SPEED:g} "
                    f"rad/s and a clear current sign, need {MIN_FRICTION_ROWS}")
    if a.shape[0] < MIN_JOINT_ROWS:
        return (f"{a.shape[0]} rows where alpha moves (|alphadot| > {ALPHA_RATE_MIN:g} rad/s "
                f"with a rotor above {MIN_ROTOR_SPEED:g} rad/s), need {MIN_JOINT_ROWS}: "
                f"{RUN_ADVICE}")
    for m, b in enumerate(blocks):
        speed = np.abs(b.a[:, 2 * m + 1])
        if speed.size < MIN_FRICTION_ROWS or np.std(speed) < MIN_SPEED_SPREAD * np.mean(speed):
            return (f"motor {m + 1}: {speed.size} rows where alpha moves, their speeds too "
                    f"few or too alike to separate c from b: {RUN_ADVICE}")
    sep = separation(a)
    if sep < MIN_SEPARATION:
        return (f"the joint's columns cannot be told from the motors' (separation {sep:.3f} "
                f"< {MIN_SEPARATION:g}: alphadot moved in step with the rotor speeds, as in "
                f"a rotation in place, alphadot = w5, or a circle alone): {RUN_ADVICE}")
    return None


def covariance(a: Array, res: Array, j: IndexArray, n_rows: int) -> Array:
    """Sandwich covariance of the unknowns with Newey-West's lag-1 terms at weight 1/2 on
    the scores summed per log row j (0..n_rows-1): within a motor, as fit.py's _covariance
    (neighbouring rows share a period's mean rate); across the motors, the same row's and
    the neighbours' (both motors' tau_need come from the same two wheels' rates, and share
    the joint's columns). Scaled n/(n-p)."""
    n, p = a.shape
    score = np.zeros((n_rows, p))
    np.add.at(score, j, a * res[:, None])
    lag = score[:-1].T @ score[1:]
    meat = score.T @ score + 0.5 * (lag + lag.T)
    bread = np.linalg.inv(a.T @ a)
    return bread @ meat @ bread * (n / max(n - p, 1))


def _refusal(why: str, systems: Sequence[FrictionSystem], rows: int = 0,
             sep: Optional[float] = None) -> JointFrictionFit:
    motors = [FrictionFit(m + 1, None, None, None, None, 0, None, s.k_tau, s.constants, why)
              for m, s in enumerate(systems)]
    return JointFrictionFit(None, None, None, None, motors, rows, None, why, sep)


def fit_joint_friction(rows: Sequence[MotorRows],
                       electrical: Sequence[Optional[MotorFit]] = (None, None),
                       battery: Optional[float] = None) -> JointFrictionFit:
    """c1, b1, c2, b2, c_J, b_J by one least squares on both motors' equations
    K_tau i_m - tau_need_m = c_m sign(phid_m) + b_m phid_m + g_m (b_J alphadot + c_J
    sign(alphadot)) (fit.py's docstring, "Friction at the joint"); rows and electrical:
    motors 1 and 2's, as fit_friction takes them one at a time."""
    systems = [friction_system(r, e, battery) for r, e in zip(rows, electrical)]
    blocks = [_block(r, m, s) for m, (r, s) in enumerate(zip(rows, systems))]
    a = np.vstack([b.a for b in blocks])
    y = np.concatenate([b.y for b in blocks])
    j = np.concatenate([b.j for b in blocks])
    motor = np.concatenate([np.full(b.j.size, m) for m, b in enumerate(blocks)])
    why = _why_not(blocks, a)
    if why is not None:
        return _refusal(why, systems, y.size)
    keep = trimmed(a, y, motor)  # each motor against its own residual spread
    a, y, j, motor = a[keep], y[keep], j[keep], motor[keep]
    x, *_ = np.linalg.lstsq(a, y, rcond=None)
    res = y - a @ x
    se = np.sqrt(np.diag(covariance(a, res, j, rows[0].volts.size)))
    motors = [FrictionFit(m + 1, float(x[2 * m]), float(se[2 * m]), float(x[2 * m + 1]),
                          float(se[2 * m + 1]), int(np.sum(motor == m)),
                          _rms(res[motor == m]), s.k_tau, s.constants)
              for m, s in enumerate(systems)]
    return JointFrictionFit(float(x[4]), float(se[4]), float(x[5]), float(se[5]), motors,
                            int(y.size), _rms(res), None, separation(a))


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(x ** 2)))


def summary(f: JointFrictionFit) -> Tuple[str, ...]:
    """The table's lines for the joint fit (fit.format_table)."""
    if f.refused is not None:
        return (f"{'joint':<6}joint friction refused: {f.refused}",)
    lines = [friction_row("joint", f.coulomb, f.se_coulomb, f.viscous, f.se_viscous, f.rows,
                          f.rms_residual, f"c_J, b_J at alpha (separation {f.separation:.2f})")]
    for m in f.motors:
        lines.append(friction_row(str(m.motor), m.coulomb, m.se_coulomb, m.viscous,
                                  m.se_viscous, m.rows, m.rms_residual, "with the joint"))
    return tuple(lines)
