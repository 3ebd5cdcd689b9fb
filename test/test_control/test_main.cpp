#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>

#include "dwt/control.h"

using namespace dwt;

namespace {

Reference ref_of(double v, double w, double dv = 0, double dw = 0) {
  Reference r;
  r.yd = {v, w};
  r.yd_dot = {dv, dw};
  return r;
}

// Params with the torque and wheel-rate limits out of the way, to see the bare laws.
Params unlimited() {
  Params p;
  p.limits.wheel_torque = 1e9;
  p.limits.wheel_rate = 1e9;
  return p;
}

const double kAlphas[] = {0.0, 0.5, -1.1, M_PI / 2, 2.7, -M_PI};

}  // namespace

TEST_CASE("K = rho I(alpha) (eq. 126) and u = K (H^-1 y_d - x) (eq. 132)") {
  const Params p = unlimited();
  const Mat2 hi = output_matrix_inverse(p.geometry);
  for (double a : kAlphas) {
    const Mat2 k = gain_matrix(10, a), i = inertia(a);
    CHECK(k.m11 == doctest::Approx(10 * i.m11));
    CHECK(k.m12 == doctest::Approx(10 * i.m12));
    const Reference r = ref_of(0.5, 1.0);
    const Vec2 x = {3, 4};
    const TorqueCommand c = wheel_torque(p, ControllerMode::Paper, 10, a, x, r);
    const Vec2 want = k * (hi * r.yd - x);
    CHECK(c.tau.a == doctest::Approx(want.a));
    CHECK(c.tau.b == doctest::Approx(want.b));
    CHECK(c.xd.a == doctest::Approx((hi * r.yd).a));
  }
}

TEST_CASE("closed-loop poles at -rho, -rho for the linearized model at any alpha") {
  const Params p = unlimited();
  const double rho = 7.5;
  for (double a : kAlphas) {
    // Jacobian of thdd = I^-1 tau(x) with respect to x, by central differences.
    const Reference r = ref_of(0.3, -0.8);
    const Vec2 x0 = {5, 9};
    auto thdd = [&](Vec2 x) {
      return forward_dynamics(Dynamics::Linearized, a, x,
                              wheel_torque(p, ControllerMode::Paper, rho, a, x, r).tau);
    };
    const double h = 1e-5;
    const Vec2 d1 = (1 / (2 * h)) * (thdd({x0.a + h, x0.b}) - thdd({x0.a - h, x0.b}));
    const Vec2 d2 = (1 / (2 * h)) * (thdd({x0.a, x0.b + h}) - thdd({x0.a, x0.b - h}));
    const Mat2 j = {d1.a, d2.a, d1.b, d2.b};
    // Eigenvalues of a 2x2: trace/2 +- sqrt(trace^2/4 - det).
    const double tr = j.m11 + j.m22, disc = tr * tr / 4 - det(j);
    CAPTURE(a);
    CHECK(tr / 2 == doctest::Approx(-rho).epsilon(1e-8));
    CHECK(std::fabs(disc) < 1e-8);
    CHECK(std::fabs(j.m12) < 1e-8);
    CHECK(std::fabs(j.m21) < 1e-8);
  }
}

TEST_CASE("the error decays as exp(-rho t): paper law on the linearized model") {
  const Params p = unlimited();
  const double rho = 10, dt = 1e-3;
  PlantState s;
  s.alpha = 0.7;
  const Reference r = ref_of(0.6, 1.5);
  const Vec2 xd = output_matrix_inverse(p.geometry) * r.yd;
  for (int i = 1; i <= 500; ++i) {
    const Vec2 x = {s.thd1, s.thd2};
    // Torque held over dt by the plant: I thdd = rho I e_k for the whole step, so the error
    // follows Euler's recurrence of de/dt = -rho e, e_i = (1 - rho dt)^i e_0 (exp(-rho t)
    // to O(dt): 2.5 % below it at 0.5 s). What is left is I(alpha)'s change within each
    // step: rho dt |dI/dalpha| / I |alpha_dot| dt / 2 ~ 0.01 x 0.45 x 1 x 5e-4 = 2e-6 of e
    // per step, 1e-3 after 500. A 1 % error in rho moves e_500 by 5 %.
    const Vec2 tau = wheel_torque(p, ControllerMode::Paper, rho, s.alpha, x, r).tau;
    plant_step(p.geometry, Dynamics::Linearized, s, tau, dt);
    if (i % 100 == 0) {
      const double decay = std::pow(1 - rho * dt, i);
      CHECK((xd.a - s.thd1) / xd.a == doctest::Approx(decay).epsilon(2e-3).scale(0));
      CHECK((xd.b - s.thd2) / xd.b == doctest::Approx(decay).epsilon(2e-3).scale(0));
    }
  }
}

TEST_CASE("computed torque: exp(-rho t) on the full model too; the paper law is off there") {
  const Params p = unlimited();
  const double rho = 10, dt = 1e-4;
  for (ControllerMode mode : {ControllerMode::ComputedTorque, ControllerMode::Paper}) {
    PlantState s;
    s.alpha = 0.9;
    s.thd1 = 20;
    s.thd2 = 5;
    const Reference r = ref_of(0.3, -2.0);
    const Vec2 xd = output_matrix_inverse(p.geometry) * r.yd;
    const Vec2 e0 = xd - Vec2{s.thd1, s.thd2};
    double worst = 0;
    for (int i = 1; i <= 3000; ++i) {
      const Vec2 tau = wheel_torque(p, mode, rho, s.alpha, {s.thd1, s.thd2}, r).tau;
      plant_step(p.geometry, Dynamics::Full, s, tau, dt);
      const double decay = std::exp(-rho * i * dt);
      worst = std::fmax(worst, std::fabs((xd.a - s.thd1) - e0.a * decay) / std::fabs(e0.a));
      worst = std::fmax(worst, std::fabs((xd.b - s.thd2) - e0.b * decay) / std::fabs(e0.b));
    }
    MESSAGE("mode " << int(mode) << ": worst deviation from exp(-rho t) " << worst);
    if (mode == ControllerMode::ComputedTorque)
      CHECK(worst < 2e-3);
    else
      CHECK(worst > 5e-3);  // C(alpha, x) x is not compensated
  }
}

TEST_CASE("feed-forward tau = I(alpha) H^-1 yd_dot tracks open loop on the linearized model") {
  const Params p = unlimited();
  PlantState s;
  s.alpha = 0.4;
  const double dv = 0.5, dw = 1.0, dt = 1e-3;
  for (int i = 0; i < 1000; ++i) {
    const double t = i * dt;
    const Reference r = ref_of(dv * t, dw * t, dv, dw);
    const Vec2 tau = wheel_torque(p, ControllerMode::Feedforward, 10, s.alpha, {s.thd1, s.thd2}, r).tau;
    plant_step(p.geometry, Dynamics::Linearized, s, tau, dt);
  }
  const Vec2 want = output_matrix_inverse(p.geometry) * Vec2{dv * 1.0, dw * 1.0};
  // I(alpha) changes a little within each held-torque step: 1e-5 relative.
  CHECK(s.thd1 == doctest::Approx(want.a).epsilon(1e-4));
  CHECK(s.thd2 == doctest::Approx(want.b).epsilon(1e-4));
}

// ../shared/notes/model-facts.md: tau1 = rho (I11 + I12)(0) x 25 against the 0.1165 N m limit.
TEST_CASE("rho_max = 2.79 1/s for the step input") {
  const Mat2 i0 = inertia(0.0);
  const double rho_max = 0.1165 / ((i0.m11 + i0.m12) * 25);
  MESSAGE("rho_max = " << rho_max);
  CHECK(rho_max == doctest::Approx(2.79).epsilon(0.001));
  const Params p;
  const Reference step = ref_of(1.0, 0);  // x_d - x = [25, 25] from rest
  const TorqueCommand at_278 = wheel_torque(p, ControllerMode::Paper, 2.78, 0.0, {0, 0}, step);
  CHECK(at_278.tau.a < 0.1165);
  CHECK(at_278.tau.a == doctest::Approx(2.78 * 0.041745).epsilon(1e-4));
  const TorqueCommand at_3 = wheel_torque(p, ControllerMode::Paper, 3.0, 0.0, {0, 0}, step);
  CHECK(std::fmax(at_3.tau.a, at_3.tau.b) == doctest::Approx(0.1165));  // saturated
  CHECK(at_3.tau.a / at_3.tau.b == doctest::Approx(at_278.tau.a / at_278.tau.b));
}

TEST_CASE("saturation keeps direction; wheel rates and torques are limited") {
  const Vec2 v = saturate({50, -25}, 25);
  CHECK(v.a == doctest::Approx(25));
  CHECK(v.b == doctest::Approx(-12.5));
  const Vec2 u = saturate({3, 4}, 25);
  CHECK(u.a == 3);
  CHECK(u.b == 4);
  const Params p;
  // 1.2 m/s asks for 30 rad/s: the desired wheel rates are held to 25 rad/s.
  const TorqueCommand c = wheel_torque(p, ControllerMode::Paper, 10, 0.0, {0, 0}, ref_of(1.2, 2.0));
  CHECK(std::fmax(std::fabs(c.xd.a), std::fabs(c.xd.b)) == doctest::Approx(25));
  CHECK(c.xd.a / c.xd.b == doctest::Approx((1.2 / 0.04 - 2.5 * 2.0) / (1.2 / 0.04 + 2.5 * 2.0)));
  CHECK(std::fmax(std::fabs(c.tau.a), std::fabs(c.tau.b)) == doctest::Approx(0.1165));
  // An unknown mode gives no torque.
  const TorqueCommand z = wheel_torque(p, static_cast<ControllerMode>(7), 10, 0.0, {0, 0}, ref_of(1, 0));
  CHECK(z.tau.a == 0);
  CHECK(z.tau.b == 0);
}

TEST_CASE("the commanded wheel accelerations are what the torques give: I thdd + c = tau") {
  // thdd feeds the control loop's one-period-ahead rotor speed for V_emf; check it against
  // the dynamics (eq. 105) rather than against the law's own arithmetic: with no Coriolis
  // compensation I(alpha) thdd = tau, with computed torque I thdd + C x = tau, and a
  // saturated torque pair scales thdd by the same factor.
  Params p;
  for (double a : {0.0, 0.7, -2.1}) {
    const Vec2 x = {3.0, -1.5};
    for (ControllerMode m : {ControllerMode::Paper, ControllerMode::Feedforward,
                             ControllerMode::ComputedTorque}) {
      for (double v : {0.2, 1.0}) {  // small: unsaturated; 1.0 m/s step: saturated
        const TorqueCommand c = wheel_torque(p, m, 10, a, x, ref_of(v, 0.4, 0.5, -0.3));
        const Vec2 it = inertia(a) * c.thdd;
        const Vec2 cx = m == ControllerMode::ComputedTorque ? coriolis(a, x) * x : Vec2{0, 0};
        const bool saturated = std::fabs(std::fabs(c.tau.a) - p.limits.wheel_torque) < 1e-12 ||
                               std::fabs(std::fabs(c.tau.b) - p.limits.wheel_torque) < 1e-12;
        if (!saturated || m != ControllerMode::ComputedTorque) {
          CHECK(it.a + cx.a == doctest::Approx(c.tau.a).epsilon(1e-9));
          CHECK(it.b + cx.b == doctest::Approx(c.tau.b).epsilon(1e-9));
        }
      }
    }
  }
}

TEST_CASE("voltage law: V = R tau/K_tau + K_emf phid + K_i sum(err dt), eqs. 133-136") {
  Params p;
  p.motor.k_emf = 0.021;  // unlike the defaults (K_emf = K_tau in SI), so they cannot swap
  VoltageLaw law;
  const Vec2 tau = {0.002, -0.001}, phid = {100, -50}, phid_d = {110, -60};
  const VoltageTerms v = law.step(p, tau, phid, phid_d, 0.05, 22.2);
  const double r = p.motor.resistance, kt = p.motor.k_tau, ke = p.motor.k_emf, ki = p.motor.k_i;
  CHECK(v.current.a == doctest::Approx(0.002 / kt));
  CHECK(v.v_tau.a == doctest::Approx(r * 0.002 / kt));
  CHECK(v.v_tau.b == doctest::Approx(-r * 0.001 / kt));
  CHECK(v.v_emf.a == doctest::Approx(ke * 100));
  CHECK(v.v_f.a == doctest::Approx(ki * 10 * 0.05));
  CHECK(v.v_f.b == doctest::Approx(-ki * 10 * 0.05));
  CHECK(v.v.a == doctest::Approx(v.v_tau.a + v.v_emf.a + v.v_f.a));
  CHECK(law.integral().a == doctest::Approx(0.5));
  // V_emf may be taken at another speed (the loop's coming-period estimate) while V_f
  // still integrates the measured error.
  VoltageLaw split;
  const VoltageTerms w = split.step(voltage_coeffs(p, 0.05, 22.2), tau, {130, -80}, phid,
                                    phid_d, false);
  CHECK(w.v_emf.a == doctest::Approx(ke * 130));
  CHECK(w.v_emf.b == doctest::Approx(ke * -80));
  CHECK(split.integral().a == doctest::Approx(10 * 0.05));
  CHECK(split.integral().b == doctest::Approx(-10 * 0.05));
  // The current is saturated before V_tau.
  const VoltageTerms big = law.step(p, {1.0, 0}, {0, 0}, {0, 0}, 0.05, 22.2);
  CHECK(big.current.a == doctest::Approx(p.limits.current));
  CHECK(big.v_tau.a == doctest::Approx(r * p.limits.current));
}

TEST_CASE("voltage law anti-windup: the integral stops growing while the output is saturated") {
  Params p;
  VoltageLaw law;
  // A stalled motor asked for full speed: the error stays large, the output saturates.
  const Vec2 stalled = {0, 0}, wanted = {1000, -1000};
  double previous = 0;
  int growing = 0;
  VoltageTerms v;
  for (int i = 0; i < 400; ++i) {
    v = law.step(p, {0.004, -0.004}, stalled, wanted, 0.05, 22.2);
    if (law.integral().a > previous) ++growing;
    previous = law.integral().a;
  }
  const double v_limit = std::fmin(p.limits.voltage, p.limits.pwm * 22.2);
  CHECK(v.v.a == doctest::Approx(v_limit));
  CHECK(v.v.b == doctest::Approx(-v_limit));
  // It grew only until the output reached the limit, then held: V_f is exactly what puts
  // V_tau + V_emf + V_f on the limit (V_emf = 0 stalled), reached after
  // (v_limit - V_tau) / (K_i * 1000 * 0.05) = 176.3, so 177 steps of growth.
  const double held = law.integral().a;
  const double v_tau = p.motor.resistance * 0.004 / p.motor.k_tau;
  CHECK(held * p.motor.k_i + v_tau == doctest::Approx(v_limit).epsilon(1e-9));
  CHECK(growing == int(std::ceil((v_limit - v_tau) / (p.motor.k_i * 1000 * 0.05))));
  for (int i = 0; i < 10; ++i) law.step(p, {0.004, -0.004}, stalled, wanted, 0.05, 22.2);
  CHECK(law.integral().a == held);
  // When the error reverses, it unwinds at once (no stored excess to burn off).
  law.step(p, {0, 0}, {1200, -1200}, {1000, -1000}, 0.05, 22.2);
  CHECK(law.integral().a < held);
  // Saturated by the battery: the limit is pwm * battery when below the voltage limit.
  VoltageLaw low;
  VoltageTerms lb;
  // Long enough for V_f to reach the limit at the default K_i (1000 x 0.05 x K_i per step).
  for (int i = 0; i < 400; ++i) lb = low.step(p, {0.004, 0}, {0, 0}, {1000, 0}, 0.05, 12.0);
  CHECK(lb.v.a == doctest::Approx(p.limits.pwm * 12.0));
  low.reset();
  CHECK(low.integral().a == 0);
}

TEST_CASE("duty from voltage: signed, limited to pwm, 0 without a battery") {
  const Params p;
  const Vec2 d = duty_from_voltage(p, {11.1, -30}, 22.2);
  CHECK(d.a == doctest::Approx(0.5));
  CHECK(d.b == doctest::Approx(-p.limits.pwm));
  const Vec2 z = duty_from_voltage(p, {11.1, -30}, 0);
  CHECK(z.a == 0);
  CHECK(z.b == 0);
}

TEST_CASE("voltage law: the integral holds while the torque or the current is saturated") {
  Params p;
  const Vec2 tau = {0.002, -0.002}, phid = {100, -100}, wanted = {150, -150};
  // Torque saturated (hold_integral) and the error pushing the same way as the torque: held.
  VoltageLaw law;
  VoltageTerms v = law.step(p, tau, phid, wanted, 0.05, 22.2);
  const Vec2 before = law.integral();
  CHECK(before.a == doctest::Approx(50 * 0.05));
  for (int i = 0; i < 20; ++i) v = law.step(p, tau, phid, wanted, 0.05, 22.2, true);
  CHECK(law.integral().a == before.a);
  CHECK(law.integral().b == before.b);
  CHECK(v.v_f.a == doctest::Approx(p.motor.k_i * before.a));  // V_f itself still applied
  // Error against the torque (overshoot while still saturated): it unwinds as usual.
  law.step(p, tau, wanted, phid, 0.05, 22.2, true);
  CHECK(law.integral().a == doctest::Approx(before.a - 50 * 0.05));
  CHECK(law.integral().b == doctest::Approx(before.b + 50 * 0.05));
  // Not saturated: it integrates.
  VoltageLaw free_law;
  for (int i = 0; i < 3; ++i) free_law.step(p, tau, phid, wanted, 0.05, 22.2, false);
  CHECK(free_law.integral().a == doctest::Approx(3 * 50 * 0.05));
  // The current saturated (1 A at |tau_rotor| = K_tau): held without being told.
  VoltageLaw i_law;
  const Vec2 big = {2 * p.motor.k_tau, -2 * p.motor.k_tau};
  for (int i = 0; i < 5; ++i) v = i_law.step(p, big, phid, wanted, 0.05, 22.2);
  CHECK(v.current.a == doctest::Approx(p.limits.current));
  CHECK(i_law.integral().a == 0);
  CHECK(i_law.integral().b == 0);
}

// Computed torque with a moving reference: tau = I(alpha) (H^-1 yd_dot + rho (H^-1 yd - x))
// + C(alpha, x) x, written out here from eqs. 108, 109 and 114 (report coefficients).
TEST_CASE("computed torque with yd_dot != 0: I (H^-1 yd_dot + rho e) + C x, written out") {
  const Params p = unlimited();
  const double r = p.geometry.r, l5 = p.geometry.l5, rho = 7;
  for (double a : kAlphas) {
    const Reference ref = ref_of(0.6, 1.5, 0.8, -2.0);
    const Vec2 x = {12, 18};
    const TorqueCommand c = wheel_torque(p, ControllerMode::ComputedTorque, rho, a, x, ref);
    // H^-1 (eq. 114): thd1 = v/r - (l5/2r) w, thd2 = v/r + (l5/2r) w.
    auto hinv = [&](double v, double w) {
      return std::pair<double, double>{v / r - l5 / (2 * r) * w, v / r + l5 / (2 * r) * w};
    };
    const auto xd = hinv(0.6, 1.5), ad = hinv(0.8, -2.0);
    const double u1 = ad.first + rho * (xd.first - x.a), u2 = ad.second + rho * (xd.second - x.b);
    const double c2a = std::cos(2 * a), sa = std::sin(a), s2 = std::sin(2 * a);
    const double c1 = std::cos(a), c3 = std::cos(3 * a);
    const double i11 = (0.751213 + 0.170970 * c2a - 0.021247 * sa) * 1e-3;
    const double i12 = (0.576631 + 0.170970 * c2a) * 1e-3;
    const double i22 = (0.751894 + 0.170970 * c2a + 0.021246 * sa) * 1e-3;
    const double k11 = (3.48117 * s2 + 1.20648 * c1 - 0.99401 * c3) * 1e-5 * x.a +
                       (0.78154 * c1 - 0.99401 * c3 - 3.35764 * s2) * 1e-5 * x.b;
    const double k22 = (3.35764 * s2 + 0.78154 * c1 - 0.99401 * c3) * 1e-5 * x.a +
                       (1.20648 * c1 - 0.99401 * c3 - 3.48117 * s2) * 1e-5 * x.b;
    const double t1 = i11 * u1 + i12 * u2 + k11 * (x.a + x.b);
    const double t2 = i12 * u1 + i22 * u2 + k22 * (x.a + x.b);
    CAPTURE(a);
    CHECK(c.tau.a == doctest::Approx(t1).epsilon(1e-6));
    CHECK(c.tau.b == doctest::Approx(t2).epsilon(1e-6));
    CHECK(c.thdd.a == doctest::Approx(u1).epsilon(1e-9));  // I^-1 (tau - C x)
    CHECK(c.thdd.b == doctest::Approx(u2).epsilon(1e-9));
  }
}
