// The five reference inputs of §3.6 / Appendix B as (v5_d, w5_d) and their derivatives.
#include "dwt/trajectory.h"

namespace dwt {

// s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7; its derivatives factor as
// s'(u) = 140 u^3 (1-u)^3 and s''(u) = 420 u^2 (1-u)^2 (1-2u), cheaper to evaluate.
real poly4567(real u) {
  const real u2 = u * u;
  return u2 * u2 * (35 + u * (-84 + u * (70 - 20 * u)));
}
real poly4567_d1(real u) {
  const real w = u * (1 - u);
  return 140 * w * w * w;
}
real poly4567_d2(real u) {
  const real w = u * (1 - u);
  return 420 * w * w * (1 - 2 * u);
}

Status Trajectory::configure(const TrajectorySpec& spec) {
  *this = Trajectory(spec);
  return valid(spec) ? Status::Ok : Status::BadTrajectory;
}

// Cycloidal S path of B.5: y = dy c(u), x = dx c(y/dy), c(u) = u - sin(2 pi u)/(2 pi),
// u = t/T. With w = c(u), g = c'(u)/T and k = (dx/dy) c'(w), the heading is
// pi/2 - atan(k), so v5 = g sqrt(dy^2 + dx^2 c'(w)^2) and w5 = -dx dy c''(w) g / D.
// sin/cos of pi u and of pi w carry it all: c' = 2 sin^2, c'' = 4 pi sin cos and
// c''' = 4 pi^2 (2 cos^2 - 1) of the same angle. The constants of a run (2/T, 4 pi/T^2,
// dy^2, 2 dx^2, -dx dy) are folded in by configure().
// Out of line: a stage of the control step (DWT_OUTLINE); next to the float routines
// (DWT_NEAR_FLOAT).
DWT_NEAR_FLOAT DWT_OUTLINE Reference Trajectory::parking(real u, bool derivative) const {
  const SinCos pu = sincos_fast(kPi * u);
  const real scu = pu.s * pu.c;
  const real w = u - scu * real(1 / 3.14159265358979323846);
  const SinCos pw = sincos_fast(kPi * w);
  const real s2w = pw.s * pw.s;

  const real g = rate_scale_ * (pu.s * pu.s);  // dw/dt = c'(u)/T
  const real c2 = real(4 * 3.14159265358979323846) * (pw.s * pw.c);  // c''(w)
  const real c2g = c2 * g;
  const real h = dx2_2_ * s2w;                 // dx^2 c'(w)
  const real d = dy2_ + 2 * h * s2w;           // D = dy^2 + dx^2 c'(w)^2 >= dy^2 > 0
  const real inv_d = 1 / d;
  const real m = real(sqrt(d));

  Reference r = {{g * m, neg_dxdy_ * c2g * inv_d}, {0, 0}};
  if (derivative) {
    const real gd = accel_scale_ * scu;  // c''(u)/T^2
    const real rd = h * c2g * inv_d;     // D'/(2 D), D' = 2 dx^2 c'(w) c''(w) g
    const real c3 = real(8 * 9.86960440108935862) * (pw.c * pw.c) -
                    real(4 * 9.86960440108935862);  // c'''(w)
    r.yd_dot.a = m * (gd + g * rd);      // d/dt sqrt(D) = D'/(2 sqrt D)
    r.yd_dot.b = neg_dxdy_ * ((c3 * (g * g) + c2 * gd) - 2 * c2g * rd) * inv_d;
  }
  return r;
}

Reference Trajectory::at(real t, bool derivative) const {
  Reference r = {{0, 0}, {0, 0}};
  if (!(t >= 0) || t > duration_) return r;
  const real u = t * inv_duration_;
  if (spec_.kind == TrajectoryKind::Step) {
    if (t < duration_) r.yd.a = rate_scale_;
  } else if (spec_.kind == TrajectoryKind::Parking) {
    r = parking(u, derivative);
  } else if (spec_.kind != TrajectoryKind::None) {
    // s'(u) = 140 w^3, s''(u) = 420 w^2 (1 - 2u), w = u (1 - u), scales folded in.
    const real w = u * (1 - u), w2 = w * w;
    const real rate = rate_scale_ * w2 * w;
    const real accel = derivative ? accel_scale_ * w2 * (1 - 2 * u) : real(0);
    if (spec_.kind == TrajectoryKind::Straight) {
      r.yd.a = rate;
      r.yd_dot.a = accel;
    } else {  // Rotation, Circle (a left circle: v5 = R w5; radius is 0 for the rotation)
      r.yd.b = rate;
      r.yd_dot.b = accel;
      r.yd.a = spec_.radius * rate;
      r.yd_dot.a = spec_.radius * accel;
    }
  }
  return r;
}

}  // namespace dwt
