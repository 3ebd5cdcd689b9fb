// The five reference inputs of §3.6 and Appendix B. Each gives the reference input
// y_d = (v5_d, w5_d) and its time derivative (for the feed-forward) at time t, starting
// from the Fig. 22 pose. Time laws are the 4-5-6-7 polynomial
//   s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7,  u = t/T,  max s' = 35/16, max s'' = 84 sqrt(5)/25,
// with T the shortest duration that respects both the velocity and acceleration limits.
#pragma once
#include "params.h"

namespace dwt {

enum class TrajectoryKind : uint8_t {
  None = 0,      // y_d = 0
  Step = 1,      // v5_d = v_max until `amplitude` metres are covered, then 0 (App. B.1)
  Straight = 2,  // 4-5-6-7 along the heading: amplitude 2.0 m, 1.0 m/s, 3.0 m/s^2 (B.2)
  Rotation = 3,  // 4-5-6-7 turn on the spot: 2 pi rad, 5.0 rad/s, 10.0 rad/s^2 (B.3)
  Circle = 4,    // 4-5-6-7 along a left circle: R 0.5 m, 2 pi rad, 0.8 m/s, 3.0 m/s^2 (B.4)
  Parking = 5,   // cycloidal S path: 4.0 s, dx = dy = 1.0 m in the Fig. 22 frame (B.5)
};
const uint8_t kTrajectoryCount = 6;

// Parameters of one trajectory; `defaults(kind)` gives the Appendix B values.
struct TrajectorySpec {
  TrajectorySpec() = default;
  constexpr TrajectorySpec(TrajectoryKind k, real amp, real v, real a, real r, real dur,
                           real x, real y)
      : kind(k), amplitude(amp), v_max(v), a_max(a), radius(r), duration(dur), dx(x), dy(y) {}
  TrajectoryKind kind = TrajectoryKind::None;
  real amplitude = 0;  // m (step, straight), rad (rotation, circle angle)
  real v_max = 0;      // m/s or rad/s (rotation)
  real a_max = 0;      // m/s^2 or rad/s^2 (rotation); unused by step and parking
  real radius = 0;     // m, circle only
  real duration = 0;   // s, parking only (its task time)
  real dx = 0, dy = 0; // m, parking only: displacement across (to the right of) and along
                       // the initial heading; dy > 0, dx of either sign (negative: to the left)
};
constexpr TrajectorySpec default_spec(TrajectoryKind kind) {
  return kind == TrajectoryKind::Step       ? TrajectorySpec(kind, 2, 1, 0, 0, 0, 0, 0)  // B.1
         : kind == TrajectoryKind::Straight ? TrajectorySpec(kind, 2, 1, 3, 0, 0, 0, 0)  // B.2
         : kind == TrajectoryKind::Rotation ? TrajectorySpec(kind, kTwoPi, 5, 10, 0, 0, 0, 0)
         : kind == TrajectoryKind::Circle
             ? TrajectorySpec(kind, kTwoPi, real(0.8), 3, real(0.5), 0, 0, 0)  // B.4
         : kind == TrajectoryKind::Parking ? TrajectorySpec(kind, 0, 0, 0, 0, 4, 1, 1)  // B.5
                                           : TrajectorySpec();  // B.3 above; else None
}

// The gain rho [1/s] the report runs each input with (§3.6, Appendix B's figures): 2.78
// for the step, the largest that keeps its first torque under the wheel limit (its error
// is the whole 25 rad/s at once), 10 for the others.
constexpr real paper_rho(TrajectoryKind kind) {
  return kind == TrajectoryKind::Step ? real(2.78) : real(10);
}

struct Reference {
  Vec2 yd;      // (v5_d [m/s], w5_d [rad/s])
  Vec2 yd_dot;  // (dv5_d/dt, dw5_d/dt)
};

// The 4-5-6-7 polynomial and its first two derivatives in u, and the shortest duration
// T = max(35 A / (16 v), sqrt(84 sqrt(5) A / (25 a))) for amplitude A.
real poly4567(real u);
real poly4567_d1(real u);
real poly4567_d2(real u);
constexpr real poly4567_duration(real amplitude, real v_max, real a_max) {
  return max_of(real(35.0 / 16.0) * amplitude / v_max,
                real(__builtin_sqrt(real(84.0 * 2.2360679774997897 / 25.0) * amplitude / a_max)));
}

class Trajectory {
 public:
  Trajectory() = default;
  // A spec that valid() refuses gives kind None (y_d = 0). constexpr: the firmware keeps
  // its five trajectories configured in flash.
  constexpr explicit Trajectory(const TrajectorySpec& spec)
      : spec_(valid(spec) ? on_spot(spec) : TrajectorySpec()),
        duration_(duration_of(spec_)),  // 0 for kind None
        inv_duration_(duration_ > 0 ? 1 / duration_ : 0),
        rate_scale_(spec_.kind == TrajectoryKind::Step      ? rate_of(spec_, inv_duration_)
                    : spec_.kind == TrajectoryKind::Parking ? 2 * inv_duration_
                                                            : 140 * rate_of(spec_, inv_duration_)),
        accel_scale_(spec_.kind == TrajectoryKind::Parking
                         ? 4 * kPi * inv_duration_ * inv_duration_
                         : 420 * rate_of(spec_, inv_duration_) * inv_duration_),
        dy2_(spec_.kind == TrajectoryKind::Parking ? spec_.dy * spec_.dy : 0),
        dx2_2_(spec_.kind == TrajectoryKind::Parking ? 2 * spec_.dx * spec_.dx : 0),
        neg_dxdy_(spec_.kind == TrajectoryKind::Parking ? -spec_.dx * spec_.dy : 0) {}
  // Refuses non-positive parameters (parking: dx may be negative) with BadTrajectory and
  // then holds kind None.
  Status configure(const TrajectorySpec& spec);
  // The parameters are positive and finite where they must be (parking: dx finite, of
  // either sign); NaN fails every test. An infinite one would give NaN references.
  static constexpr bool valid(const TrajectorySpec& s) {
    return s.kind == TrajectoryKind::None ||
           (s.kind == TrajectoryKind::Step && ok(s.amplitude) && ok(s.v_max)) ||
           ((s.kind == TrajectoryKind::Straight || s.kind == TrajectoryKind::Rotation) &&
            ok(s.amplitude) && ok(s.v_max) && ok(s.a_max)) ||
           (s.kind == TrajectoryKind::Circle && ok(s.amplitude) && ok(s.v_max) &&
            ok(s.a_max) && ok(s.radius)) ||
           (s.kind == TrajectoryKind::Parking && ok(s.duration) && ok(s.dy) &&
            __builtin_isfinite(s.dx));
  }
  Reference at(real t) const { return at(t, true); }  // zero before 0 and after duration()
  // The same; with derivative false yd_dot is left 0 (the paper law does not use it).
  Reference at(real t, bool derivative) const;
  constexpr real duration() const { return duration_; }
  constexpr TrajectoryKind kind() const { return spec_.kind; }
  // Member for member, exactly (a memcmp would also compare the padding after `kind`).
  friend constexpr bool operator==(const Trajectory& p, const Trajectory& q) {
    return p.spec_.kind == q.spec_.kind && p.spec_.amplitude == q.spec_.amplitude &&
           p.spec_.v_max == q.spec_.v_max && p.spec_.a_max == q.spec_.a_max &&
           p.spec_.radius == q.spec_.radius && p.spec_.duration == q.spec_.duration &&
           p.spec_.dx == q.spec_.dx && p.spec_.dy == q.spec_.dy &&
           p.duration_ == q.duration_ && p.inv_duration_ == q.inv_duration_ &&
           p.rate_scale_ == q.rate_scale_ && p.accel_scale_ == q.accel_scale_ &&
           p.dy2_ == q.dy2_ && p.dx2_2_ == q.dx2_2_ && p.neg_dxdy_ == q.neg_dxdy_;
  }

 private:
  TrajectorySpec spec_;
  real duration_ = 0;
  real inv_duration_ = 0;  // 1/T, so at() multiplies instead of dividing
  real rate_scale_ = 0;    // 140 A/T: (u(1-u))^3 -> velocity (step: v_max)
  real accel_scale_ = 0;   // 420 A/T^2: (u(1-u))^2 (1-2u) -> acceleration
                           // parking: rate_scale_ = 2/T, accel_scale_ = 4 pi/T^2
  real dy2_ = 0, dx2_2_ = 0, neg_dxdy_ = 0;  // parking: dy^2, 2 dx^2, -dx dy

  Reference parking(real u, bool derivative) const;
  // T of a valid spec: the step runs amplitude / v_max; the 4-5-6-7 laws their shortest T;
  // the circle's limits are linear (m/s, m/s^2, tangential) while its polynomial runs on
  // the angle; parking is given its T.
  static constexpr real duration_of(const TrajectorySpec& s) {
    return s.kind == TrajectoryKind::Step ? s.amplitude / s.v_max
           : s.kind == TrajectoryKind::Straight || s.kind == TrajectoryKind::Rotation
               ? poly4567_duration(s.amplitude, s.v_max, s.a_max)
           : s.kind == TrajectoryKind::Circle
               ? poly4567_duration(s.amplitude * s.radius, s.v_max, s.a_max)
           : s.kind == TrajectoryKind::Parking ? s.duration
                                               : 0;
  }
  static constexpr bool ok(real x) { return x > 0 && __builtin_isfinite(x); }
  // The step's speed, or the amplitude per T of the others (1 for parking).
  static constexpr real rate_of(const TrajectorySpec& s, real inv_duration) {
    return s.kind == TrajectoryKind::Step      ? s.v_max
           : s.kind == TrajectoryKind::Parking ? inv_duration
                                               : s.amplitude * inv_duration;
  }
  // The rotation turns on the spot: v5 = 0 (its radius is not used as given).
  static constexpr TrajectorySpec on_spot(const TrajectorySpec& s) {
    return s.kind == TrajectoryKind::Rotation
               ? TrajectorySpec(s.kind, s.amplitude, s.v_max, s.a_max, 0, s.duration, s.dx, s.dy)
               : s;
  }
};

}  // namespace dwt
