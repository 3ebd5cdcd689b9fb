#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <string>

#include "dwt/dynamics.h"
#include "dwt/kinematics.h"

using namespace dwt;

namespace {

// eq. 108 written out again from the printed coefficients, independently of the library.
Mat2 printed_inertia(double a) {
  const double i11 = (0.751213 + 0.170970 * std::cos(2 * a) - 0.021247 * std::sin(a)) * 1e-3;
  const double i12 = (0.576631 + 0.170970 * std::cos(2 * a)) * 1e-3;
  const double i22 = (0.751894 + 0.170970 * std::cos(2 * a) + 0.021246 * std::sin(a)) * 1e-3;
  return {i11, i12, i12, i22};
}

// eq. 109, likewise.
Mat2 printed_coriolis(double a, double t1, double t2) {
  const double s2 = std::sin(2 * a), c1 = std::cos(a), c3 = std::cos(3 * a);
  const double c11 = (3.48117 * s2 + 1.20648 * c1 - 0.99401 * c3) * 1e-5 * t1 +
                     (0.78154 * c1 - 0.99401 * c3 - 3.35764 * s2) * 1e-5 * t2;
  const double c22 = (3.35764 * s2 + 0.78154 * c1 - 0.99401 * c3) * 1e-5 * t1 +
                     (1.20648 * c1 - 0.99401 * c3 - 3.48117 * s2) * 1e-5 * t2;
  return {c11, c11, c22, c22};
}

void check_close(const Mat2& got, const Mat2& want, double tol) {
  CHECK(got.m11 == doctest::Approx(want.m11).epsilon(tol));
  CHECK(got.m12 == doctest::Approx(want.m12).epsilon(tol));
  CHECK(got.m21 == doctest::Approx(want.m21).epsilon(tol));
  CHECK(got.m22 == doctest::Approx(want.m22).epsilon(tol));
}

const double kAlphas[] = {0.0, 0.3, -0.7, 1.2, M_PI / 2, 2.5, M_PI, -2.9, 4.0};

}  // namespace

TEST_CASE("I(alpha) is eq. 108 as printed") {
  for (double a : kAlphas) {
    CAPTURE(a);
    check_close(inertia(a), printed_inertia(a), 1e-12);
    check_close(inertia(sincos_of(a)), printed_inertia(a), 1e-12);
  }
  // Spot value at alpha = 0: I11 + I12 = 0.041745 / 25, from eq. 108's printed
  // coefficients ((0.922183 + 0.747601) x 1e-3; ../shared/notes/model-facts.md).
  const Mat2 i0 = inertia(0.0);
  CHECK(i0.m11 + i0.m12 == doctest::Approx(0.041745 / 25).epsilon(1e-5));
}

TEST_CASE("C(alpha, thd) is eq. 109 as printed, shape [[C11, C11], [C22, C22]]") {
  const double rates[][2] = {{1, 2}, {-3, 5}, {25, 25}, {-10, 7.5}};
  for (double a : kAlphas)
    for (const auto& r : rates) {
      CAPTURE(a);
      const Mat2 c = coriolis(a, {r[0], r[1]});
      check_close(c, printed_coriolis(a, r[0], r[1]), 1e-12);
      CHECK(c.m11 == c.m12);
      CHECK(c.m21 == c.m22);
      const Vec2 ct = coriolis_torque(sincos_of(a), {r[0], r[1]});
      const Vec2 want = c * Vec2{r[0], r[1]};
      CHECK(ct.a == doctest::Approx(want.a).epsilon(1e-12));
      CHECK(ct.b == doctest::Approx(want.b).epsilon(1e-12));
    }
}

TEST_CASE("dI/dalpha matches a central difference of I(alpha)") {
  for (double a : kAlphas) {
    const double h = 1e-6;
    const Mat2 d = inertia_derivative(a);
    const Mat2 fd = (1 / (2 * h)) * Mat2{inertia(a + h).m11 - inertia(a - h).m11,
                                          inertia(a + h).m12 - inertia(a - h).m12,
                                          inertia(a + h).m21 - inertia(a - h).m21,
                                          inertia(a + h).m22 - inertia(a - h).m22};
    CHECK(d.m11 == doctest::Approx(fd.m11).epsilon(1e-6));
    CHECK(d.m12 == doctest::Approx(fd.m12).epsilon(1e-6));
    CHECK(d.m22 == doctest::Approx(fd.m22).epsilon(1e-6));
  }
}

TEST_CASE("energy identity thd^T C thd = 1/2 thd^T (dI/dalpha alpha_dot) thd") {
  const Geometry g;
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), rate(-25, 25);
  // The printed coefficients are rounded to 6 figures, so compare each sample against the
  // size of the terms it is made of: |C| |thd|^2 (../shared/notes/model-facts.md: residual ~1.5e-6).
  double worst = 0, sum_d2 = 0, sum_l2 = 0;
  for (int i = 0; i < 2000; ++i) {
    const double a = angle(rng);
    const Vec2 thd = {rate(rng), rate(rng)};
    const double lhs = dot(thd, coriolis(a, thd) * thd);
    const double alpha_dot = alpha_rate(g, std::sin(a), thd);
    const double rhs = 0.5 * dot(thd, (alpha_dot * inertia_derivative(a)) * thd);
    const double scale = (std::fabs(thd.a) + std::fabs(thd.b)) * 1e-5 * 10 * dot(thd, thd);
    worst = std::fmax(worst, std::fabs(lhs - rhs) / scale);
    sum_d2 += (lhs - rhs) * (lhs - rhs);
    sum_l2 += lhs * lhs;
  }
  const double rms = std::sqrt(sum_d2 / sum_l2);
  MESSAGE("rms relative residual " << rms << ", worst against the term size " << worst);
  CHECK(rms < 1e-5);
  CHECK(worst < 1e-5);
}

namespace {
// Power that the rounding of the printed eq. 109 injects: with tau = 0,
// dE/dt = -(thd^T C thd - 1/2 thd^T (dI/dalpha alpha_dot) thd).
double rounding_power(const Geometry& g, const PlantState& s) {
  const Vec2 thd = {s.thd1, s.thd2};
  const double alpha_dot = alpha_rate(g, std::sin(s.alpha), thd);
  return dot(thd, coriolis(s.alpha, thd) * thd) -
         0.5 * dot(thd, (alpha_dot * inertia_derivative(s.alpha)) * thd);
}

// A robot coasting (tau = 0) from thd = (10, -5) rad/s at alpha for 2 s of 0.1 ms steps under
// friction f, with `loss(state)` the power [W] that f takes out, integrated by the trapezoid
// alongside (and the rounding's power, above): its kinetic energy from e0 to e, `lost` the
// friction's work, `worst` the largest |E - (e0 - lost + injected)| on the way [J].
struct Coast { double e0, e, lost, worst; };
template <class Loss>
Coast coast(const Geometry& g, const PlantFriction& f, double alpha, double scale, Loss loss) {
  PlantState s;
  s.thd1 = 10;
  s.thd2 = -5;
  s.alpha = alpha;
  const double e0 = kinetic_energy(s, scale), dt = 1e-4;
  double lost = 0, injected = 0, worst = 0, e = e0;
  for (int i = 0; i < 20000; ++i) {
    const double l0 = loss(s), r0 = rounding_power(g, s);
    plant_step(g, Dynamics::Full, s, {0, 0}, dt, 0, scale, f);
    lost += 0.5 * dt * (l0 + loss(s));
    injected -= 0.5 * dt * scale * (r0 + rounding_power(g, s));
    e = kinetic_energy(s, scale);
    worst = std::fmax(worst, std::fabs(e - (e0 - lost + injected)));
  }
  MESSAGE("kinetic energy " << e0 << " -> " << e << " J, lost to friction " << lost
                            << " J, worst imbalance " << worst << " J");
  return {e0, e, lost, worst};
}
}  // namespace

// The integrator conserves energy to 1e-6 once the power injected by the 6-figure rounding
// of eqs. 108-109 (identity residual ~1.5e-6) is accounted for. That rounding alone moves E
// by up to ~5e-5, whatever dt (same drift at 2, 1 and 0.5 ms) and whatever the speed (the
// deviation is a function of the alpha path: the printed C belongs to a slightly different I).
TEST_CASE("kinetic energy is conserved with tau = 0 on the full model (RK4, 1 ms, 10 s)") {
  const Geometry g;
  const double starts[][3] = {{10, -5, 0.3}, {20, 24, 1.0}, {-15, 8, -2.0}, {3, 25, 0.0},
                              {2, -1, 0.3}};
  for (const auto& st : starts) {
    PlantState s;
    s.thd1 = st[0];
    s.thd2 = st[1];
    s.alpha = st[2];
    const double e0 = kinetic_energy(s), dt = 1e-3;
    double injected = 0, worst_raw = 0, worst = 0;
    for (int i = 0; i < 10000; ++i) {
      const double p0 = rounding_power(g, s);
      plant_step(g, Dynamics::Full, s, {0, 0}, dt);
      injected -= 0.5 * dt * (p0 + rounding_power(g, s));  // trapezoid
      const double e = kinetic_energy(s);
      worst_raw = std::fmax(worst_raw, std::fabs(e - e0) / e0);
      worst = std::fmax(worst, std::fabs(e - e0 - injected) / e0);
    }
    CAPTURE(st[0]);
    CAPTURE(st[1]);
    CAPTURE(st[2]);
    MESSAGE("energy drift " << worst_raw << " raw, " << worst
                            << " after the rounding power; alpha ends at " << s.alpha);
    CHECK(worst < 1e-6);
    CHECK(worst_raw < 1e-4);
  }
}

// A robot of scaled inertia (inertia_scale s: s I, s C): from rest it accelerates as
// (s I)^-1 tau, and the work of the torques is its kinetic energy 1/2 thd^T s I thd, up to
// the printed C's rounding power, which scales with s like C itself.
TEST_CASE("plant_step with an inertia scale: (s I)^-1 tau from rest, work = kinetic energy") {
  const Geometry g;
  for (const double scale : {0.6, 1.7}) {
    CAPTURE(scale);
    PlantState rest;
    rest.alpha = 0.3;
    const Vec2 tau = {0.002, -0.003};
    const double dt = 1e-5;
    plant_step(g, Dynamics::Full, rest, tau, dt, 0, scale);
    const Vec2 want = inverse(scale * printed_inertia(0.3)) * tau;
    CHECK(rest.thd1 == doctest::Approx(want.a * dt).epsilon(1e-6));
    CHECK(rest.thd2 == doctest::Approx(want.b * dt).epsilon(1e-6));

    PlantState s;
    s.thd1 = 10;
    s.thd2 = -5;
    s.alpha = 0.3;
    const double e0 = kinetic_energy(s, scale);
    CHECK(e0 == doctest::Approx(scale * kinetic_energy(s)));
    double work = 0, injected = 0, worst = 0, e = e0;
    for (int i = 0; i < 2000; ++i) {
      const double p0 = s.thd1 * tau.a + s.thd2 * tau.b, r0 = rounding_power(g, s);
      plant_step(g, Dynamics::Full, s, tau, 1e-3, 0, scale);
      work += 0.5e-3 * (p0 + s.thd1 * tau.a + s.thd2 * tau.b);  // trapezoid of thd^T tau
      injected -= 0.5e-3 * scale * (r0 + rounding_power(g, s));
      e = kinetic_energy(s, scale);
      worst = std::fmax(worst, std::fabs(e - e0 - work - injected));
    }
    MESSAGE("work " << work << " J, kinetic energy " << e0 << " -> " << e << " J, worst "
                    << "imbalance " << worst << " J");
    CHECK(std::fabs(work) > 0.5 * e0);  // the torques did change the energy
    CHECK(worst < 1e-6 * std::fmax(e, e0));
  }
}

// Friction at the alpha joint, a torque -(b alpha_dot + c tanh(alpha_dot / 0.01)) between
// the planet-carrier and the chassis: a coasting robot loses, as kinetic energy, exactly the
// work that torque does on alpha, the integral of (b alpha_dot + c tanh(.)) alpha_dot, and
// the torques at the wheels are J^T tau_joint with alpha_dot = J thd (eq. 103).
TEST_CASE("joint friction: generalized wheel torques J^T tau_joint, energy lost = its work") {
  const Geometry g;
  const JointFriction none;
  const JointFriction j = {2e-3, 1e-3};
  const double sa = std::sin(0.4);
  const Vec2 thd = {12.0, -3.0};
  const double rate = alpha_rate(g, sa, thd);
  const double e1 = alpha_rate(g, sa, {1, 0}), e2 = alpha_rate(g, sa, {0, 1});
  const double tau_joint = -(2e-3 * rate + 1e-3 * std::tanh(rate / 0.01));
  const Vec2 q = joint_friction_torques(g, j, sa, thd);
  CHECK(q.a == doctest::Approx(tau_joint * e1).epsilon(1e-12));
  CHECK(q.b == doctest::Approx(tau_joint * e2).epsilon(1e-12));
  CHECK(q.a * thd.a + q.b * thd.b == doctest::Approx(tau_joint * rate).epsilon(1e-12));
  const Vec2 zero = joint_friction_torques(g, none, sa, thd);
  CHECK(zero.a == 0.0);
  CHECK(zero.b == 0.0);

  PlantFriction f;
  f.joint = j;
  for (const double scale : {1.0, 1.7}) {
    CAPTURE(scale);
    const Coast c = coast(g, f, 0.3, scale, [&](const PlantState& x) {  // [W]
      const double r = alpha_rate(g, std::sin(x.alpha), {x.thd1, x.thd2});
      return (j.viscous * r + j.coulomb * std::tanh(r / 0.01)) * r;
    });
    CHECK(c.lost > 0.2 * c.e0);  // the joint did take a good part of it
    CHECK(c.worst < 1e-6 * c.e0);
  }
}

namespace {
// The rear wheels' rates from the chassis' twist as chassis_twist's comment gives it
// (v6 = (r/2) cos a (thd1 + thd2), w6 = (r/(2 l0)) sin a (thd1 + thd2)), written out again:
// rear wheel 1, on wheel 1's side (the left, design.md: th5 grows with thd2 - thd1, so it
// is the inner wheel of a left turn), at v6 - w6 l6/2.
Vec2 rear_rates(const Geometry& g, const PlantFriction& f, double alpha, Vec2 thd) {
  const double sum = thd.a + thd.b;
  const double v6 = g.r / 2 * std::cos(alpha) * sum;
  const double w6 = g.r / (2 * g.l0) * std::sin(alpha) * sum;
  const double half = w6 * f.rear_track / 2;
  return {(v6 - half) / f.rear_radius, (v6 + half) / f.rear_radius};
}
double resist(const AxleFriction& a, double w) {
  return -(a.viscous * w + a.coulomb * std::tanh(w / 0.05));  // 0.05 rad/s: kAxleSmoothing
}

// The power the axles take out [W]: sum over the four wheels of -tau w.
double axle_loss(const Geometry& g, const PlantFriction& f, const PlantState& x) {
  const Vec2 rr = rear_rates(g, f, x.alpha, {x.thd1, x.thd2});
  return -(resist(f.front, x.thd1) * x.thd1 + resist(f.front, x.thd2) * x.thd2 +
           resist(f.rear, rr.a) * rr.a + resist(f.rear, rr.b) * rr.b);
}
}  // namespace

// Friction at the wheel axles (dynamics.h AxleFriction): the front wheels' acts on their own
// rates; the rear wheels' on the wheels as sum_k J_k^T tau_k, J_k the gradient of the rear
// wheel k's rate in thd, here by central differences of rear_rates and checked by virtual
// work (the generalized torques' work on any dthd is the rear torques' work on dphid).
TEST_CASE("axle friction: front torques on the wheels' own rates, rear ones J_k^T tau_k") {
  const Geometry g;
  PlantFriction f;
  f.front = {2e-3, 1e-3};
  f.rear = {3e-3, 2e-3};
  f.rear_track = 0.26;   // not the defaults, so that l6 and r6 enter the check
  f.rear_radius = 0.03;
  const Vec2 thd = {6.0, -2.5};
  const Vec2 q_front = front_axle_friction_torques(f.front, thd);
  const double want_a = -(2e-3 * 6.0 + 1e-3 * std::tanh(6.0 / 0.05));
  const double want_b = -(2e-3 * -2.5 + 1e-3 * std::tanh(-2.5 / 0.05));
  CHECK(q_front.a == doctest::Approx(want_a).epsilon(1e-12));
  CHECK(q_front.b == doctest::Approx(want_b).epsilon(1e-12));
  for (const double alpha : {0.0, 0.4, -1.1, 2.0}) {
    CAPTURE(alpha);
    const Vec2 rr = rear_rates(g, f, alpha, thd);
    const double h = 1e-6;
    const Vec2 d1 = (1 / (2 * h)) * (rear_rates(g, f, alpha, {thd.a + h, thd.b}) -
                                     rear_rates(g, f, alpha, {thd.a - h, thd.b}));
    const Vec2 d2 = (1 / (2 * h)) * (rear_rates(g, f, alpha, {thd.a, thd.b + h}) -
                                     rear_rates(g, f, alpha, {thd.a, thd.b - h}));
    const double t1 = resist(f.rear, rr.a), t2 = resist(f.rear, rr.b);  // rear wheels 1, 2
    const Vec2 want = {d1.a * t1 + d1.b * t2, d2.a * t1 + d2.b * t2};   // J_1^T t1 + J_2^T t2
    const Vec2 q = rear_axle_friction_torques(g, f, sincos_of(alpha), thd);
    CHECK(q.a == doctest::Approx(want.a).epsilon(1e-8));
    CHECK(q.b == doctest::Approx(want.b).epsilon(1e-8));
    const Vec2 dthd = {0.7, -1.3};
    const Vec2 drr = rear_rates(g, f, alpha, thd + dthd) - rr;  // linear in thd
    CHECK(dot(q, dthd) == doctest::Approx(t1 * drr.a + t2 * drr.b).epsilon(1e-10));
    const Vec2 all = plant_friction_torques(g, f, sincos_of(alpha), thd);
    CHECK(all.a == doctest::Approx(q.a + q_front.a).epsilon(1e-12));
    CHECK(all.b == doctest::Approx(q.b + q_front.b).epsilon(1e-12));
  }
  // Driving straight at alpha = 0 every rear wheel rolls at v6 / r6 = (r / r6) (thd1 + thd2) / 2.
  const Vec2 gains = rear_wheel_gains(g, f, sincos_of(0.0));
  CHECK(gains.a == doctest::Approx(0.040 / 0.03 / 2).epsilon(1e-12));
  CHECK(gains.b == doctest::Approx(0.040 / 0.03 / 2).epsilon(1e-12));
  const Vec2 none = plant_friction_torques(g, PlantFriction(), sincos_of(0.4), thd);
  CHECK(none.a == 0.0);
  CHECK(none.b == 0.0);
}

// A coasting robot loses, as kinetic energy, exactly the axles' work (the integral of
// axle_loss), the front's and the rear's alone and together, at alpha 0 and away from it (the
// rear's sin alpha term), and with the joint's too.
TEST_CASE("axle friction: a coasting robot loses exactly the axles' work as kinetic energy") {
  const Geometry g;
  const AxleFriction front = {2e-3, 1e-3}, rear = {3e-3, 1.5e-3};
  struct Case { const char* name; bool front, rear, joint; };
  const Case cases[] = {{"front", true, false, false},
                        {"rear", false, true, false},
                        {"both", true, true, false},
                        {"both and the joint", true, true, true}};
  for (const Case& k : cases) {
    for (const double alpha : {0.0, 1.0}) {
      for (const double scale : {1.0, 1.7}) {
        const std::string name = k.name;
        CAPTURE(name);
        CAPTURE(alpha);
        CAPTURE(scale);
        PlantFriction f;
        if (k.front) f.front = front;
        if (k.rear) f.rear = rear;
        if (k.joint) f.joint = {2e-3, 1e-3};
        const Coast c = coast(g, f, alpha, scale, [&](const PlantState& x) {
          const double r = alpha_rate(g, std::sin(x.alpha), {x.thd1, x.thd2});
          const double joint = f.joint.viscous * r + f.joint.coulomb * std::tanh(r / 0.01);
          return axle_loss(g, f, x) + joint * r;
        });
        CHECK(c.lost > 0.2 * c.e0);  // the friction did take a good part of it
        CHECK(c.worst < 1e-6 * c.e0);
      }
    }
  }
}

// Constant motor shaft torques on the coasting robot, mapped to the wheels either way. By
// virtual work the motors' power tau_m . w_m (w_m from eqs. 41 and 72) is all the robot
// gets: their work is its kinetic energy. Eqs. 91-92 give the wheels as much when the
// motors drive straight (alpha_dot = 0 at alpha = 0), but 1 / (1 - 2 r/l5) = 1.67 times as
// much in a turn in place at alpha = 0: w_m = (1 - 2 r/l5) (1, 1) for thd = (-1, 1), while
// the wheels take tau_m1 + tau_m2 from 91-92.
TEST_CASE("motor torques by virtual work do the motors' work; eqs. 91-92 do more in a turn") {
  const Params p;
  const Geometry& g = p.geometry;
  const double shrink = 1 - 2 * g.r / g.l5;  // 0.6: det M with the 1:1 DWT
  const Vec2 turn = wheel_torques_virtual_work(p, 0, {1, 1});
  CHECK(turn.a == doctest::Approx(-shrink).epsilon(1e-12));
  CHECK(turn.b == doctest::Approx(shrink).epsilon(1e-12));
  const Vec2 straight = wheel_torques_virtual_work(p, 0, {-1, 1});
  const Vec2 report = wheel_torques(p.gears, {-1, 1});
  CHECK(straight.a == doctest::Approx(report.a).epsilon(1e-12));
  CHECK(straight.b == doctest::Approx(report.b).epsilon(1e-12));

  for (const bool virtual_work : {true, false}) {
    CAPTURE(virtual_work);
    PlantState s;
    s.thd1 = -4;  // turning left in place, then spun up further
    s.thd2 = 4;
    s.alpha = 0.2;
    const Vec2 tau_m = {2e-3, 2e-3};
    auto wheel = [&](const PlantState& x) {
      return virtual_work ? wheel_torques_virtual_work(p, std::sin(x.alpha), tau_m)
                          : wheel_torques(p.gears, tau_m);
    };
    auto motor_power = [&](const PlantState& x) {
      return dot(tau_m, motor_speeds(p, std::sin(x.alpha), {x.thd1, x.thd2}));
    };
    const double e0 = kinetic_energy(s), dt = 1e-4;
    double work = 0, injected = 0;
    for (int i = 0; i < 10000; ++i) {  // 1 s
      const double w0 = motor_power(s), r0 = rounding_power(g, s);
      plant_step(g, Dynamics::Full, s, wheel(s), dt);
      work += 0.5 * dt * (w0 + motor_power(s));
      injected -= 0.5 * dt * (r0 + rounding_power(g, s));
    }
    const double gained = kinetic_energy(s) - e0 - injected;
    MESSAGE("motors' work " << work << " J, kinetic energy gained " << gained << " J");
    CHECK(work > 0.5 * e0);  // the motors did spin it up
    if (virtual_work)
      CHECK(std::fabs(gained - work) < 1e-5 * work);
    else
      CHECK(gained > 1.3 * work);  // energy from nowhere: 1.67 at alpha = 0
  }
}

TEST_CASE("the linearized model (C = 0) has thdd = I^-1 tau; the full one differs when moving") {
  const Vec2 thd = {10, 20}, tau = {0.05, -0.02};
  const Vec2 lin = forward_dynamics(Dynamics::Linearized, 0.4, thd, tau);
  const Vec2 want = inverse(inertia(0.4)) * tau;
  CHECK(lin.a == doctest::Approx(want.a));
  CHECK(lin.b == doctest::Approx(want.b));
  const Vec2 full = forward_dynamics(Dynamics::Full, 0.4, thd, tau);
  const Vec2 full_want = inverse(inertia(0.4)) * (tau - coriolis(0.4, thd) * thd);
  CHECK(full.a == doctest::Approx(full_want.a));
  CHECK(full.b == doctest::Approx(full_want.b));
  CHECK(full.a != doctest::Approx(lin.a));
}

TEST_CASE("I(alpha) stays positive definite") {
  for (int i = 0; i <= 720; ++i) {
    const Mat2 m = inertia(i * M_PI / 360);
    CHECK(m.m11 > 0);
    // The printed eq. 108's smallest det, at alpha = pi/2 (cos 2a = -1, sin a = 1):
    // (0.558996 x 0.602170 - 0.405661^2) 1e-6 = 1.7205e-7 [kg^2 m^4].
    CHECK(det(m) > 1.7e-7);
  }
}

TEST_CASE("plant_step integrates the pose: straight run at alpha = 0") {
  const Geometry g;
  PlantState s;
  s.thd1 = s.thd2 = 25;  // 1 m/s along th5 = pi/2
  for (int i = 0; i < 1000; ++i) plant_step(g, Dynamics::Full, s, {0, 0}, 1e-3);
  CHECK(s.x5 == doctest::Approx(0).epsilon(1e-9));
  CHECK(s.y5 == doctest::Approx(1.0).epsilon(1e-9));
  CHECK(s.th5 == doctest::Approx(M_PI / 2));
  CHECK(s.alpha == doctest::Approx(0));
  CHECK(s.th1 == doctest::Approx(25));
}

TEST_CASE("a blocked wheel: the free one follows its own row of eq. 108, the blocked one stays") {
  const Geometry g;
  for (int blocked = 1; blocked <= 2; ++blocked) {
    CAPTURE(blocked);
    PlantState s;
    s.alpha = 0.3;
    const Vec2 tau = {0.05, 0.1};
    const double dt = 1e-5;
    const double th_blocked = blocked == 1 ? s.th1 : s.th2;
    plant_step(g, Dynamics::Full, s, tau, dt, uint8_t(blocked));
    // From rest C thd = 0: I_jj thdd_j = tau_j (thdd_k = 0 takes the coupling I_jk away).
    const Mat2 i = printed_inertia(0.3);
    if (blocked == 1) {
      CHECK(s.thd1 == 0);
      CHECK(s.th1 == th_blocked);
      CHECK(s.thd2 == doctest::Approx(tau.b / i.m22 * dt).epsilon(1e-6));
    } else {
      CHECK(s.thd2 == 0);
      CHECK(s.th2 == th_blocked);
      CHECK(s.thd1 == doctest::Approx(tau.a / i.m11 * dt).epsilon(1e-6));
    }
  }
  // Moving, tau = 0: the constraint does no work (the blocked wheel does not turn), so
  // the kinetic energy 1/2 I22 thd2^2 is kept, up to the report's rounding of C.
  PlantState s;
  s.thd2 = 20;
  s.alpha = 0.5;
  const double e0 = kinetic_energy(s);
  double worst = 0;
  for (int i = 0; i < 10000; ++i) {
    plant_step(g, Dynamics::Full, s, {0, 0}, 1e-3, 1);
    REQUIRE(s.thd1 == 0);
    worst = std::fmax(worst, std::fabs(kinetic_energy(s) - e0) / e0);
  }
  MESSAGE("energy drift with wheel 1 blocked " << worst << "; alpha ends at " << s.alpha);
  CHECK(worst < 1e-4);
  CHECK(std::fabs(s.alpha - 0.5) > 0.01);  // the carrier did turn about the blocked wheel
}
