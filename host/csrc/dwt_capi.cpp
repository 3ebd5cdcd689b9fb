// extern "C" shim over lib/dwt (the C++ model library) for the Python host package.
// Loaded with ctypes by host/dwt/_native.py. Every function here only marshals plain
// doubles/ints to and from the library; the equations live in lib/dwt/src only.
//
// Conventions: matrices are written row-major into double[4] (m11, m12, m21, m22);
// 2-vectors into double[2]; a pose is double[4] (x5, y5, th5, alpha); a plant state is
// double[8] (th1, th2, thd1, thd2, x5, y5, th5, alpha). Default dwt::Params are used.
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "dwt/alpha_sensor.h"
#include "dwt/control.h"
#include "dwt/control_loop.h"
#include "dwt/dynamics.h"
#include "dwt/kinematics.h"
#include "dwt/validate.h"
#include "dwt/link.h"
#include "dwt/motor_rig.h"
#include "dwt/params.h"
#include "dwt/path.h"
#include "dwt/trajectory.h"

#define DWT_CAPI extern "C" __attribute__((visibility("default")))

namespace {

const dwt::Params& params() {
  static const dwt::Params p;
  return p;
}

void put(const dwt::Mat2& m, double* out) {
  out[0] = m.m11;
  out[1] = m.m12;
  out[2] = m.m21;
  out[3] = m.m22;
}

void put(dwt::Vec2 v, double* out) {
  out[0] = v.a;
  out[1] = v.b;
}

dwt::Pose make_pose(double x5, double y5, double th5, double alpha) {
  dwt::Pose q;
  q.x5 = x5;
  q.y5 = y5;
  q.th5 = th5;
  q.alpha = alpha;
  return q;
}

dwt::Pose get_pose(const double* p) { return make_pose(p[0], p[1], p[2], p[3]); }

dwt::Pose pose_of(const dwt::PlantState& s) { return make_pose(s.x5, s.y5, s.th5, s.alpha); }

void put_pose(const dwt::Pose& q, double* p) {
  p[0] = q.x5;
  p[1] = q.y5;
  p[2] = q.th5;
  p[3] = q.alpha;
}

// The state's members in the order of the Python side's 8-vector.
constexpr dwt::real dwt::PlantState::*kStateFields[8] = {
    &dwt::PlantState::th1, &dwt::PlantState::th2, &dwt::PlantState::thd1,
    &dwt::PlantState::thd2, &dwt::PlantState::x5, &dwt::PlantState::y5,
    &dwt::PlantState::th5, &dwt::PlantState::alpha};

dwt::PlantState get_state(const double* s) {
  dwt::PlantState q;
  for (int i = 0; i < 8; ++i) q.*kStateFields[i] = s[i];
  return q;
}

void put_state(const dwt::PlantState& q, double* s) {
  for (int i = 0; i < 8; ++i) s[i] = q.*kStateFields[i];
}

bool valid_kind(int kind) { return kind >= 0 && kind < dwt::kTrajectoryCount; }
bool valid_mode(int mode) { return mode >= 0 && mode < dwt::kControllerModeCount; }
bool valid_dynamics(int d) { return d == 0 || d == 1; }

}  // namespace

// ---- version and parameters ------------------------------------------------------------

DWT_CAPI int dwt_capi_version(void) { return 1; }

DWT_CAPI int dwt_sizeof_real(void) { return (int)sizeof(dwt::real); }

// out: r, l5, l0, wheel_rate limit, wheel_torque limit, gearhead, n1, n2
DWT_CAPI void dwt_params(double* out) {
  const dwt::Params& p = params();
  out[0] = p.geometry.r;
  out[1] = p.geometry.l5;
  out[2] = p.geometry.l0;
  out[3] = p.limits.wheel_rate;
  out[4] = p.limits.wheel_torque;
  out[5] = p.gears.gearhead;
  out[6] = p.gears.n1();
  out[7] = p.gears.n2();
}

// Motor defaults (params.h): R [ohm], K_tau [N m/A], K_emf [V s/rad], battery [V].
DWT_CAPI void dwt_motor_params(double* out) {
  const dwt::Motor& m = params().motor;
  out[0] = m.resistance;
  out[1] = m.k_tau;
  out[2] = m.k_emf;
  out[3] = m.battery;
  out[4] = m.viscous;  // [N m s/rad] at the rotor (params.h: simulation only)
  out[5] = m.coulomb;  // [N m] at the rotor
}

DWT_CAPI int dwt_validate_params(void) { return (int)dwt::validate(params()); }

// dwt::kRhoMin [1/s], the smallest closed-loop pole ControlLoop (and so the firmware) takes.
DWT_CAPI double dwt_rho_min(void) { return dwt::kRhoMin; }

DWT_CAPI const char* dwt_status_name(int status) {
  return dwt::status_name((dwt::Status)status);
}

// ---- dynamics ----------------------------------------------------------------------------

DWT_CAPI void dwt_inertia(double alpha, double* out) { put(dwt::inertia(alpha), out); }

DWT_CAPI void dwt_inertia_derivative(double alpha, double* out) {
  put(dwt::inertia_derivative(alpha), out);
}

DWT_CAPI void dwt_coriolis(double alpha, double thd1, double thd2, double* out) {
  put(dwt::coriolis(alpha, dwt::Vec2{thd1, thd2}), out);
}

DWT_CAPI int dwt_forward_dynamics(int dynamics, double alpha, double thd1, double thd2,
                                  double tau1, double tau2, double* out) {
  if (!valid_dynamics(dynamics)) return -1;
  put(dwt::forward_dynamics((dwt::Dynamics)dynamics, alpha, dwt::Vec2{thd1, thd2},
                            dwt::Vec2{tau1, tau2}),
      out);
  return 0;
}

DWT_CAPI int dwt_plant_step(int dynamics, double* state, double tau1, double tau2,
                            double dt) {
  if (!valid_dynamics(dynamics)) return -1;
  dwt::PlantState s = get_state(state);
  dwt::plant_step(params().geometry, (dwt::Dynamics)dynamics, s, dwt::Vec2{tau1, tau2}, dt);
  put_state(s, state);
  return 0;
}

DWT_CAPI double dwt_kinetic_energy(const double* state) {
  return dwt::kinetic_energy(get_state(state));
}

// ---- kinematics --------------------------------------------------------------------------

DWT_CAPI void dwt_output_matrix(double* out) { put(dwt::output_matrix(params().geometry), out); }

DWT_CAPI void dwt_output_matrix_inverse(double* out) {
  put(dwt::output_matrix_inverse(params().geometry), out);
}

DWT_CAPI double dwt_alpha_rate(double alpha, double thd1, double thd2) {
  return dwt::alpha_rate(params().geometry, sin(alpha), dwt::Vec2{thd1, thd2});
}

DWT_CAPI void dwt_chassis_twist(double alpha, double thd1, double thd2, double* out) {
  put(dwt::chassis_twist(params().geometry, sin(alpha), cos(alpha), dwt::Vec2{thd1, thd2}),
      out);
}

// pose: double[4]; out: x6, y6, th6
DWT_CAPI void dwt_chassis_pose(const double* pose, double* out) {
  const dwt::ChassisPose c = dwt::chassis_pose(params().geometry, get_pose(pose));
  out[0] = c.x6;
  out[1] = c.y6;
  out[2] = c.th6;
}

// Vectorised chassis_pose over n poses given as four arrays; writes three arrays.
DWT_CAPI void dwt_chassis_pose_n(size_t n, const double* x5, const double* y5,
                                 const double* th5, const double* alpha, double* x6,
                                 double* y6, double* th6) {
  const dwt::Geometry& g = params().geometry;
  for (size_t i = 0; i < n; ++i) {
    const dwt::ChassisPose c = dwt::chassis_pose(g, make_pose(x5[i], y5[i], th5[i], alpha[i]));
    x6[i] = c.x6;
    y6[i] = c.y6;
    th6[i] = c.th6;
  }
}

DWT_CAPI void dwt_integrate_pose(double* pose, double thd1, double thd2, double dt) {
  dwt::Pose p = get_pose(pose);
  dwt::integrate_pose(params().geometry, p, dwt::Vec2{thd1, thd2}, dt);
  put_pose(p, pose);
}

DWT_CAPI void dwt_integrate_carrier(double* pose, double v5, double w5, double dt) {
  dwt::Pose p = get_pose(pose);
  dwt::integrate_carrier(p, dwt::Vec2{v5, w5}, dt);
  put_pose(p, pose);
}

DWT_CAPI void dwt_motor_speed_matrix(double alpha, double* out) {
  put(dwt::motor_speed_matrix(params(), sin(alpha)), out);
}

DWT_CAPI void dwt_motor_speeds(double alpha, double thd1, double thd2, double* out) {
  put(dwt::motor_speeds(params(), sin(alpha), dwt::Vec2{thd1, thd2}), out);
}

DWT_CAPI void dwt_wheel_rates(double alpha, double wm1, double wm2, double* out) {
  put(dwt::wheel_rates(params(), sin(alpha), dwt::Vec2{wm1, wm2}), out);
}

DWT_CAPI void dwt_motor_torques(double tau1, double tau2, double* out) {
  put(dwt::motor_torques(params().gears, dwt::Vec2{tau1, tau2}), out);
}

// The motor shaft torques whose virtual work is that of wheel torques tau at alpha
// (MotorMap::torques_for, the inverse of dwt::wheel_torques_virtual_work).
DWT_CAPI void dwt_motor_torques_virtual_work(double alpha, double tau1, double tau2, double* out) {
  put(dwt::MotorMap(params(), 1).torques_for(sin(alpha), dwt::Vec2{tau1, tau2}), out);
}

DWT_CAPI void dwt_wheel_torques_virtual_work(double alpha, double tm1, double tm2, double* out) {
  put(dwt::wheel_torques_virtual_work(params(), sin(alpha), dwt::Vec2{tm1, tm2}), out);
}

DWT_CAPI void dwt_wheel_torques(double tm1, double tm2, double* out) {
  put(dwt::wheel_torques(params().gears, dwt::Vec2{tm1, tm2}), out);
}

// ---- trajectories and control -----------------------------------------------------------

// The report's rho for the trajectory (dwt::paper_rho), or -1 for an unknown kind.
DWT_CAPI double dwt_paper_rho(int kind) {
  return valid_kind(kind) ? double(dwt::paper_rho((dwt::TrajectoryKind)kind)) : -1;
}

// Returns the duration [s] of the default (Appendix B) trajectory, or -1 if refused.
DWT_CAPI double dwt_trajectory_duration(int kind) {
  if (!valid_kind(kind)) return -1;
  dwt::Trajectory tr;
  if (tr.configure(dwt::default_spec((dwt::TrajectoryKind)kind)) != dwt::Status::Ok) return -1;
  return tr.duration();
}

// Samples the default trajectory at n times; out is n x 4 (v5_d, w5_d, dv5_d, dw5_d).
DWT_CAPI int dwt_trajectory_sample(int kind, size_t n, const double* t, double* out) {
  if (!valid_kind(kind)) return -1;
  dwt::Trajectory tr;
  const dwt::Status st = tr.configure(dwt::default_spec((dwt::TrajectoryKind)kind));
  if (st != dwt::Status::Ok) return (int)st;
  for (size_t i = 0; i < n; ++i) {
    const dwt::Reference r = tr.at(t[i]);
    out[4 * i + 0] = r.yd.a;
    out[4 * i + 1] = r.yd.b;
    out[4 * i + 2] = r.yd_dot.a;
    out[4 * i + 3] = r.yd_dot.b;
  }
  return 0;
}

DWT_CAPI void dwt_gain_matrix(double rho, double alpha, double* out) {
  put(dwt::gain_matrix(rho, alpha), out);
}

DWT_CAPI void dwt_saturate(double a, double b, double limit, double* out) {
  put(dwt::saturate(dwt::Vec2{a, b}, limit), out);
}

// out: xd1, xd2, tau1, tau2
DWT_CAPI int dwt_wheel_torque(int mode, double rho, double alpha, double thd1, double thd2,
                              double v5_d, double w5_d, double dv5_d, double dw5_d,
                              double* out) {
  if (!valid_mode(mode)) return -1;
  dwt::Reference ref;
  ref.yd = dwt::Vec2{v5_d, w5_d};
  ref.yd_dot = dwt::Vec2{dv5_d, dw5_d};
  const dwt::TorqueCommand c = dwt::wheel_torque(params(), (dwt::ControllerMode)mode, rho,
                                                 alpha, dwt::Vec2{thd1, thd2}, ref);
  out[0] = c.xd.a;
  out[1] = c.xd.b;
  out[2] = c.tau.a;
  out[3] = c.tau.b;
  return 0;
}

// ---- the simulation of report §3.6 --------------------------------------------------------

// Column order of a simulation row: the first 20 CSV columns of docs/design.md.
enum {
  kColT, kColV5Ref, kColV5, kColW5Ref, kColW5, kColThd1Ref, kColThd1, kColThd2Ref, kColThd2,
  kColX5Ref, kColY5Ref, kColX5, kColY5, kColTh5, kColAlpha, kColX6, kColY6, kColTh6,
  kColTau1, kColTau2, kColCount
};

struct dwt_sim_config {
  int32_t kind;        // dwt::TrajectoryKind 0..5
  int32_t mode;        // dwt::ControllerMode
  int32_t dynamics;    // dwt::Dynamics
  int32_t steps_per_control;  // integration steps per controller update (1 = continuous)
  int32_t steps_per_sample;   // integration steps per output row
  int32_t n_steps;            // integration steps in the run
  double rho;          // [1/s]
  double dt;           // integration step [s]
  double x5, y5, th5, alpha;  // initial pose
  // The simulated robot against the one the controller is tuned for (report §5's study of
  // the configuration-dependent control under other parameters): its inertia as a
  // multiple of the report's (plant_step's inertia_scale) and its wheel radius [m].
  double plant_inertia_scale;
  double plant_wheel_radius;
  // loop 0: the torque law of §3.6 on the robot (the Simulink study). loop 1: the
  // firmware's ControlLoop (counts in, duty out, every steps_per_control steps) driving the
  // robot through its DC motors (dwt::MotorRig), with rotor friction motor_coulomb [N m]
  // and motor_viscous [N m s/rad] on both motors, and the loop told comp_coulomb and
  // comp_viscous for both (its friction compensation).
  int32_t loop;
  int32_t pad;
  double motor_coulomb, motor_viscous;
  double comp_coulomb, comp_viscous;
  // Friction at the alpha joint (dynamics.h JointFriction), either loop, and (loop 1) the
  // loop's compensation of it (control.h joint_compensation).
  double joint_viscous, joint_coulomb;
  double comp_joint_coulomb, comp_joint_viscous;
  // loop 1: nonzero gives the loop the alpha sensor's reading of the true alpha at every
  // control step (ControlLoop::measure_alpha of AlphaCounter::update, zero 0, not
  // reversed), as the firmware does with its AS5047P; 0: alpha is dead-reckoned (eq. 103).
  int32_t alpha_sensor;
  // loop 1: nonzero makes the robot's motors act on the wheels by virtual work
  // (dwt::wheel_torques_virtual_work, MotorRig::virtual_work) instead of eqs. 91-92.
  int32_t plant_virtual_work;
  // Friction at the wheel axles (dynamics.h AxleFriction), either loop: the front wheels'
  // on the planet-carrier, the rear wheels' on the chassis, and the rear wheels' track and
  // radius [m] that the rear's needs (PlantFriction's rear_track, rear_radius).
  double front_axle_viscous, front_axle_coulomb;
  double rear_axle_viscous, rear_axle_coulomb;
  double rear_track, rear_wheel_radius;
};

struct dwt_sim_stats {
  double peak_tau1, peak_tau2;  // max |tau| applied [N m]
  double rms_path_error;        // RMS of |(x5,y5) - (x5_ref,y5_ref)| over all steps [m]
  double max_path_error;        // [m]
  double final_energy;          // kinetic energy at the end [J]
  int32_t rows;                 // rows written
  int32_t reserved;
  // loop 1: max |the loop's alpha - the true alpha| at its control steps [rad] (the
  // estimate the loop steers by: dead-reckoned, or from the alpha sensor); loop 0: 0.
  double max_alpha_error;
};

DWT_CAPI int dwt_sim_columns(void) { return kColCount; }

DWT_CAPI size_t dwt_sizeof_sim_config(void) { return sizeof(dwt_sim_config); }
DWT_CAPI size_t dwt_sizeof_sim_stats(void) { return sizeof(dwt_sim_stats); }

// Rows needed for a config: one at t = 0 and one every steps_per_sample steps, plus the end.
DWT_CAPI int32_t dwt_sim_rows(const dwt_sim_config* c) {
  if (c->steps_per_sample <= 0 || c->n_steps < 0) return -1;
  return c->n_steps / c->steps_per_sample + 2;
}

namespace {

// The plant's friction as the config gives it (either loop).
dwt::PlantFriction plant_friction(const dwt_sim_config* c) {
  dwt::PlantFriction f;
  f.joint = {c->joint_viscous, c->joint_coulomb};
  f.front = {c->front_axle_viscous, c->front_axle_coulomb};
  f.rear = {c->rear_axle_viscous, c->rear_axle_coulomb};
  f.rear_track = c->rear_track;
  f.rear_radius = c->rear_wheel_radius;
  return f;
}

// Friction b, c >= 0 and finite; the rear wheels' track and radius > 0 and finite.
bool plant_friction_ok(const dwt_sim_config* c) {
  const double at_least_0[] = {c->joint_viscous,      c->joint_coulomb,     c->front_axle_viscous,
                               c->front_axle_coulomb, c->rear_axle_viscous, c->rear_axle_coulomb};
  for (const double v : at_least_0)
    if (!(v >= 0) || !isfinite(v)) return false;
  return c->rear_track > 0 && isfinite(c->rear_track) && c->rear_wheel_radius > 0 &&
         isfinite(c->rear_wheel_radius);
}

// One output row: the time, the reference (y_d, desired wheel rates, reference pose), the
// robot's true state (its y = H thd, wheel rates, pose, chassis pose) and the wheel torques.
void put_row(double* row, double t, dwt::Vec2 yd, dwt::Vec2 xd, const dwt::Pose& ref_pose,
             const dwt::Geometry& g, const dwt::PlantState& s, dwt::Vec2 tau) {
  const dwt::Vec2 y = dwt::output_matrix(g) * dwt::Vec2{s.thd1, s.thd2};
  const dwt::ChassisPose ch = dwt::chassis_pose(g, pose_of(s));
  const double vals[kColCount] = {
      t, yd.a, y.a, yd.b, y.b, xd.a, s.thd1, xd.b, s.thd2, ref_pose.x5, ref_pose.y5,
      s.x5, s.y5, s.th5, s.alpha, ch.x6, ch.y6, ch.th6, tau.a, tau.b};
  memcpy(row, vals, sizeof vals);
}

// A run's summary as it goes: peak |tau| per wheel, the path error's RMS and maximum.
struct RunStats {
  double peak1 = 0, peak2 = 0, sum_e2 = 0, max_e = 0;
  int32_t samples = 0;
  void torque(dwt::Vec2 tau) {
    peak1 = fmax(peak1, fabs(tau.a));
    peak2 = fmax(peak2, fabs(tau.b));
  }
  void path(const dwt::PlantState& s, const dwt::Pose& ref) {
    const double e = hypot(s.x5 - ref.x5, s.y5 - ref.y5);
    sum_e2 += e * e;
    max_e = fmax(max_e, e);
    ++samples;
  }
  double max_alpha_error = 0;
  void alpha(double estimate, double truth) {
    max_alpha_error = fmax(max_alpha_error, fabs(estimate - truth));
  }
  void put(dwt_sim_stats* out, double energy, int32_t rows) const {
    if (!out) return;
    out->max_alpha_error = max_alpha_error;
    out->peak_tau1 = peak1;
    out->peak_tau2 = peak2;
    out->rms_path_error = samples > 0 ? sqrt(sum_e2 / samples) : 0.0;
    out->max_path_error = max_e;
    out->final_energy = energy;
    out->rows = rows;
    out->reserved = 0;
  }
};

// The AS5047P's angle at alpha (16384 counts a turn, zero 0, growing with alpha): the
// whole counts below alpha mod 2 pi, as a sensor quantizes.
uint16_t sensor_reading(double alpha) {
  const double turn = 6.283185307179586;
  double a = fmod(alpha, turn);
  if (a < 0) a += turn;
  const int32_t n = (int32_t)floor(a * (dwt::link::kAlphaCountsPerTurn / turn));
  return uint16_t(n & 0x3FFF);  // a that rounds up to a whole turn: 16384 is 0 again
}

// loop 1 of dwt_simulate: the firmware's loop (dwt::ControlLoop) on the robot driven
// through its motors. Rows as loop 0's, with the loop's last output held between its steps
// (its y_d, desired wheel rates, reference pose, commanded wheel torques); the path error
// compares the robot's true pose with the loop's reference pose at each control step, the
// instant the loop's own estimate is of.
int simulate_loop(const dwt_sim_config* c, double* out, dwt_sim_stats* stats) {
  const dwt::Params& p = params();  // the controller's
  dwt::ControlLoop loop;
  dwt::Status st = loop.configure(p, c->steps_per_control * c->dt);
  if (st == dwt::Status::Ok) st = loop.set_friction(1, {c->comp_coulomb, c->comp_viscous});
  if (st == dwt::Status::Ok) st = loop.set_friction(2, {c->comp_coulomb, c->comp_viscous});
  if (st == dwt::Status::Ok)
    st = loop.set_friction(dwt::kJointFriction, {c->comp_joint_coulomb, c->comp_joint_viscous});
  const dwt::Pose start = make_pose(c->x5, c->y5, c->th5, c->alpha);
  loop.reset_pose(start);
  if (st == dwt::Status::Ok)
    st = loop.start((dwt::TrajectoryKind)c->kind, (dwt::ControllerMode)c->mode, c->rho);
  if (st != dwt::Status::Ok) return (int)st;

  dwt::MotorRig rig;  // the robot
  rig.p.geometry.r = c->plant_wheel_radius;
  rig.p.motor.coulomb = c->motor_coulomb;
  rig.p.motor.viscous = c->motor_viscous;
  rig.inertia_scale = c->plant_inertia_scale;
  rig.dynamics = (dwt::Dynamics)c->dynamics;
  rig.friction = plant_friction(c);
  rig.virtual_work = c->plant_virtual_work != 0;
  rig.plant.x5 = c->x5;
  rig.plant.y5 = c->y5;
  rig.plant.th5 = c->th5;
  rig.plant.alpha = c->alpha;

  // With the sensor, the loop is given the reading of the alpha at the instant of the
  // step's counts, continuous over turns as the firmware's AlphaCounter makes it (its
  // first reading on alpha_of_reading's branch, [-pi, pi): the start's alpha is in it).
  dwt::AlphaCounter alpha_counts;
  auto measure = [&]() {
    if (c->alpha_sensor)
      loop.measure_alpha(alpha_counts.update(sensor_reading(rig.plant.alpha), 0, false));
  };
  measure();
  dwt::LoopOutput o = loop.step(0, 0, p.motor.battery);  // t = 0: the first reference
  rig.duty = o.duty;
  int32_t counts1 = 0, counts2 = 0, rows = 0;
  RunStats run;
  auto record = [&](double t) {
    put_row(out + (size_t)rows++ * kColCount, t, o.ref.yd, o.cmd.xd, o.ref_pose,
            rig.p.geometry, rig.plant, o.cmd.tau);
  };
  run.path(rig.plant, o.ref_pose);
  run.alpha(o.pose.alpha, rig.plant.alpha);
  for (int32_t k = 0; k <= c->n_steps; ++k) {
    if (k > 0 && k % c->steps_per_control == 0) {  // a control step, at t = k dt
      measure();
      o = loop.step(int16_t(counts1), int16_t(counts2), p.motor.battery);
      rig.duty = o.duty;
      counts1 = counts2 = 0;
      run.path(rig.plant, o.ref_pose);
      run.alpha(o.pose.alpha, rig.plant.alpha);
    }
    if (k % c->steps_per_sample == 0 || k == c->n_steps) record(k * c->dt);
    if (k == c->n_steps) break;
    run.torque(o.cmd.tau);
    const std::pair<int16_t, int16_t> n = rig.advance(c->dt, c->dt);
    counts1 += n.first;
    counts2 += n.second;
  }
  run.put(stats, dwt::kinetic_energy(rig.plant, c->plant_inertia_scale), rows);
  return 0;
}

}  // namespace

// Simulates the whole run: continuous plant (RK4 plant_step at c->dt) under the torque law
// wheel_torque evaluated every steps_per_control integration steps and held in between
// (zero-order hold). The reference pose is integrated from y_d (midpoint of each step).
// Fills out (max_rows x 20, row-major). Returns 0, or a negative code for a bad config,
// or a positive dwt::Status from the trajectory.
DWT_CAPI int dwt_simulate(const dwt_sim_config* c, double* out, int32_t max_rows,
                          dwt_sim_stats* stats) {
  if (!valid_kind(c->kind)) return -1;
  if (!valid_mode(c->mode)) return -2;
  if (!valid_dynamics(c->dynamics)) return -3;
  if (c->steps_per_control <= 0 || c->steps_per_sample <= 0 || c->n_steps < 0) return -4;
  if (!(c->dt > 0) || !(c->rho > 0)) return -5;
  if (max_rows < dwt_sim_rows(c)) return -6;
  if (!(c->plant_inertia_scale > 0) || !(c->plant_wheel_radius > 0) ||
      !isfinite(c->plant_inertia_scale) || !isfinite(c->plant_wheel_radius))
    return -7;
  if (!plant_friction_ok(c)) return -10;
  if (c->alpha_sensor != 0 && c->loop != 1) return -11;  // the torque law takes the true alpha
  if (c->loop == 1) {
    if (!(c->motor_coulomb >= 0) || !(c->motor_viscous >= 0) || !isfinite(c->motor_coulomb) ||
        !isfinite(c->motor_viscous) || c->kind == 0)
      return -8;
    return simulate_loop(c, out, stats);
  }
  if (c->loop != 0) return -9;

  const dwt::Params& p = params();  // the controller's
  dwt::Geometry g = p.geometry;     // the robot's
  g.r = c->plant_wheel_radius;
  const dwt::ControllerMode mode = (dwt::ControllerMode)c->mode;
  const dwt::Dynamics dyn = (dwt::Dynamics)c->dynamics;
  const dwt::PlantFriction friction = plant_friction(c);

  dwt::Trajectory tr;
  const dwt::Status st = tr.configure(dwt::default_spec((dwt::TrajectoryKind)c->kind));
  if (st != dwt::Status::Ok) return (int)st;

  dwt::PlantState s;
  s.x5 = c->x5;
  s.y5 = c->y5;
  s.th5 = c->th5;
  s.alpha = c->alpha;
  dwt::Pose ref_pose = make_pose(c->x5, c->y5, c->th5, c->alpha);

  dwt::TorqueCommand held = {{0, 0}, {0, 0}, {0, 0}};
  RunStats run;
  int32_t rows = 0;

  auto record = [&](double t, const dwt::Reference& ref, const dwt::TorqueCommand& now) {
    put_row(out + (size_t)rows++ * kColCount, t, ref.yd, now.xd, ref_pose, g, s, held.tau);
  };

  for (int32_t k = 0; k <= c->n_steps; ++k) {
    const double t = k * c->dt;
    const dwt::Reference ref = tr.at(t);
    const dwt::TorqueCommand now =
        dwt::wheel_torque(p, mode, c->rho, s.alpha, dwt::Vec2{s.thd1, s.thd2}, ref);
    if (k % c->steps_per_control == 0) held = now;
    if (k % c->steps_per_sample == 0 || k == c->n_steps) record(t, ref, now);
    if (k == c->n_steps) break;

    run.torque(held.tau);
    dwt::plant_step(g, dyn, s, held.tau, c->dt, 0, c->plant_inertia_scale, friction);
    const dwt::Reference mid = tr.at(t + 0.5 * c->dt);
    dwt::integrate_carrier(ref_pose, mid.yd, c->dt);
    run.path(s, ref_pose);
  }
  run.put(stats, dwt::kinetic_energy(s, c->plant_inertia_scale), rows);
  return 0;
}

// ---- the serial link (link.h) -------------------------------------------------------------

// ---- friction compensation (control.h) ----

// at = 1 or 2 (a motor): {kCoulombMax [N m], kViscousMax [N m s/rad], kFrictionRamp
// [rad/s]}; at = kJointFriction: the joint's {kJointCoulombMax, kJointViscousMax, kJointRamp}.
DWT_CAPI void dwt_friction_limits(int at, double* out) {
  const bool joint = at == dwt::kJointFriction;
  out[0] = joint ? dwt::kJointCoulombMax : dwt::kCoulombMax;
  out[1] = joint ? dwt::kJointViscousMax : dwt::kViscousMax;
  out[2] = joint ? dwt::kJointRamp : dwt::kFrictionRamp;
}
// What ControlLoop::set_friction (and the firmware's command check) accepts at `at`.
DWT_CAPI int dwt_friction_ok(int at, double coulomb, double viscous) {
  return at >= 0 && at <= 255 && dwt::friction_ok_at(uint8_t(at), {coulomb, viscous}) ? 1 : 0;
}
DWT_CAPI double dwt_friction_torque(double coulomb, double viscous, double phid_desired) {
  return dwt::friction_torque({coulomb, viscous}, phid_desired);
}
DWT_CAPI size_t dwt_link_sizeof_friction(void) { return sizeof(dwt::link::FrictionCommand); }
DWT_CAPI int dwt_link_friction_pages(void) { return dwt::link::kFrictionPages; }

// The alpha sensor's record and command (link.h), for the host's layout check: sizeof
// AlphaSensorRecord, offsetof its zero, flags, reserved; sizeof AlphaSensorCommand, offsetof
// its flags, zero; kAlphaSensor, kAlphaEnabled, kAlphaReversed, kAlphaCountsPerTurn,
// kAlphaOff, kAlphaOk, kAlphaError, kAlphaRefused; sizeof FrictionRecord; kMaxCommandPayload.
// Returns the
// count written (at most n).
DWT_CAPI int dwt_link_alpha_layout(size_t* out, int n) {
  using namespace dwt::link;
  const size_t v[] = {sizeof(AlphaSensorRecord), offsetof(AlphaSensorRecord, zero),
                      offsetof(AlphaSensorRecord, flags), offsetof(AlphaSensorRecord, reserved),
                      sizeof(AlphaSensorCommand), offsetof(AlphaSensorCommand, flags),
                      offsetof(AlphaSensorCommand, zero), kAlphaSensor, kAlphaEnabled,
                      kAlphaReversed, kAlphaCountsPerTurn, kAlphaOff, kAlphaOk, kAlphaError,
                      kAlphaRefused, sizeof(FrictionRecord), kMaxCommandPayload};
  const int m = (int)(sizeof v / sizeof v[0]);
  for (int i = 0; i < m && i < n; ++i) out[i] = v[i];
  return m < n ? m : n;
}
// link.h's status_page: the byte of frame `seq` paging `friction` (a FrictionRecord's 24
// bytes) then `alpha` (an AlphaSensorRecord's 4), with `status` in its low bits.
DWT_CAPI int dwt_link_status_page(int status, const uint8_t* friction, const uint8_t* alpha,
                                  int seq) {
  return dwt::link::status_page(uint8_t(status), friction, alpha, uint16_t(seq));
}
// alpha [rad] in [-pi, pi) from an alpha sensor reading (alpha_sensor.h).
DWT_CAPI double dwt_alpha_of_reading(int angle, int zero, int reversed) {
  return dwt::alpha_of_reading(uint16_t(angle), uint16_t(zero), reversed != 0);
}

DWT_CAPI size_t dwt_link_sizeof_telemetry(void) { return sizeof(dwt::link::Telemetry); }
DWT_CAPI size_t dwt_link_sizeof_start(void) { return sizeof(dwt::link::StartCommand); }
DWT_CAPI size_t dwt_link_sizeof_manual(void) { return sizeof(dwt::link::ManualCommand); }
DWT_CAPI size_t dwt_link_sizeof_stop(void) { return sizeof(dwt::link::StopCommand); }
DWT_CAPI size_t dwt_link_sizeof_config(void) { return sizeof(dwt::link::ConfigCommand); }
DWT_CAPI int dwt_link_schema_version(void) { return dwt::link::kSchemaVersion; }
DWT_CAPI int dwt_link_state_chassis(void) { return dwt::link::kStateChassis; }
DWT_CAPI size_t dwt_link_max_payload(void) { return dwt::link::kMaxPayload; }

#define DWT_TELEMETRY_FIELDS(X)                                                           \
  X(type) X(version) X(seq) X(step) X(period_us) X(state) X(mode) X(kind) X(rx_rejects)  \
  X(faults) X(overruns) X(step_cycles) X(t) X(count1) X(count2) X(v5_ref) X(w5_ref)      \
  X(thd1_ref) X(thd2_ref) X(thd1) X(thd2) X(x5_ref) X(y5_ref) X(x5) X(y5) X(th5)         \
  X(alpha) X(tau1) X(tau2) X(i1_mA) X(i2_mA) X(vtau1_mV) X(vtau2_mV) X(vemf1_mV)         \
  X(vemf2_mV) X(vf1_mV) X(vf2_mV) X(pwm1) X(pwm2) X(joy_buttons) X(joy_x) X(joy_y)       \
  X(usb_state) X(status_page) X(alpha_sensor)

#define DWT_COUNT_FIELD(name) +1
#define DWT_OFFSET_FIELD(name) offsetof(dwt::link::Telemetry, name),
#define DWT_SIZE_FIELD(name) sizeof(((dwt::link::Telemetry*)0)->name),
#define DWT_NAME_FIELD(name) #name "\0"

DWT_CAPI int dwt_link_telemetry_field_count(void) { return 0 DWT_TELEMETRY_FIELDS(DWT_COUNT_FIELD); }

// Fills offsets and sizes (each of field_count entries) in declaration order; returns the
// count. names receives the NUL-separated field names (capacity `names_cap` bytes).
DWT_CAPI int dwt_link_telemetry_layout(size_t* offsets, size_t* sizes, char* names,
                                       size_t names_cap) {
  static const size_t off[] = {DWT_TELEMETRY_FIELDS(DWT_OFFSET_FIELD)};
  static const size_t siz[] = {DWT_TELEMETRY_FIELDS(DWT_SIZE_FIELD)};
  static const char nm[] = DWT_TELEMETRY_FIELDS(DWT_NAME_FIELD);
  const int n = (int)(sizeof(off) / sizeof(off[0]));
  for (int i = 0; i < n; ++i) {
    offsets[i] = off[i];
    sizes[i] = siz[i];
  }
  if (names && names_cap > 0) {
    const size_t m = sizeof(nm) < names_cap ? sizeof(nm) : names_cap;
    memcpy(names, nm, m);
  }
  return n;
}

DWT_CAPI uint16_t dwt_link_crc16(const uint8_t* data, size_t n) {
  return dwt::link::crc16_xmodem(data, n);
}

DWT_CAPI size_t dwt_link_encode_frame(const uint8_t* payload, size_t n, uint8_t* out) {
  return dwt::link::encode_frame(payload, n, out);
}

// Feeds `n` bytes through the library's FrameDecoder. Each good frame's payload is
// appended to `out` (capacity out_cap bytes) with its length in `sizes` (max_frames).
// Returns the number of good frames; *errors receives the decoder's error count.
DWT_CAPI int dwt_link_decode_stream(const uint8_t* data, size_t n, uint8_t* out,
                                    size_t out_cap, size_t* sizes, int max_frames,
                                    int* errors) {
  dwt::link::FrameDecoder dec;
  int frames = 0;
  size_t used = 0;
  for (size_t i = 0; i < n; ++i) {
    if (dec.feed(data[i])) {
      if (frames < max_frames && used + dec.size() <= out_cap) {
        memcpy(out + used, dec.payload(), dec.size());
        used += dec.size();
        sizes[frames] = dec.size();
        ++frames;
      }
    }
  }
  if (errors) *errors = dec.errors();
  return frames;
}

// ---- waypoint paths (dwt/path.h) ---------------------------------------------------------
// A path lives on the heap behind an opaque pointer (it holds its segments: a few KB).
// Poses are double[3] (x, y, th); limits double[4] (speed, accel, turn rate, turn accel);
// gains double[3] (kx, ky, kth).

namespace {

dwt::PlanarPose get_planar(const double* p) { return {p[0], p[1], p[2]}; }

void put_reference(const dwt::PathReference& r, double* out) {
  const double v[7] = {r.pose.x, r.pose.y, r.pose.th, r.twist.a, r.twist.b, r.twist_dot.a,
                       r.twist_dot.b};
  memcpy(out, v, sizeof v);
}

}  // namespace

DWT_CAPI int dwt_path_max_waypoints(void) { return dwt::Path::kMaxWaypoints; }

DWT_CAPI void dwt_path_default_gains(double* out) {
  out[0] = dwt::kPathGains.kx;
  out[1] = dwt::kPathGains.ky;
  out[2] = dwt::kPathGains.kth;
}

// n waypoints xy (2n doubles). *status: the dwt::Status; nullptr unless it is Ok.
DWT_CAPI void* dwt_path_new(const double* xy, int n, const double* limits, int* status) {
  dwt::Path* p = new dwt::Path;
  const dwt::Status st =
      p->configure(xy, n, dwt::PathLimits{limits[0], limits[1], limits[2], limits[3]});
  *status = (int)st;
  if (st == dwt::Status::Ok) return p;
  delete p;
  return nullptr;
}

DWT_CAPI void dwt_path_free(void* path) { delete static_cast<dwt::Path*>(path); }

DWT_CAPI double dwt_path_duration(const void* path) {
  return static_cast<const dwt::Path*>(path)->duration();
}

DWT_CAPI int dwt_path_segment_count(const void* path) {
  return static_cast<const dwt::Path*>(path)->segment_count();
}

// out: turn (1) or straight (0), waypoint index, t0, duration, amplitude, start x, y, th.
// Returns -1 for k out of range.
DWT_CAPI int dwt_path_segment(const void* path, int k, double* out) {
  const dwt::Path& p = *static_cast<const dwt::Path*>(path);
  if (k < 0 || k >= p.segment_count()) return -1;
  const dwt::PathSegment& s = p.segment(k);
  const double v[8] = {s.turn ? 1.0 : 0.0, (double)s.waypoint, s.t0, s.duration, s.amplitude,
                       s.start.x, s.start.y, s.start.th};
  memcpy(out, v, sizeof v);
  return 0;
}

// The reference at n times; out is n x 7 (x, y, th, v, w, dv, dw). seg (n ints, or null):
// the segment of each (-1 outside the path).
DWT_CAPI void dwt_path_at(const void* path, size_t n, const double* t, double* out, int* seg) {
  const dwt::Path& p = *static_cast<const dwt::Path*>(path);
  for (size_t i = 0; i < n; ++i) {
    const dwt::PathReference r = p.at(t[i]);
    put_reference(r, out + 7 * i);
    if (seg != nullptr) seg[i] = r.segment;
  }
}

// One step of the pose loop: the pose `world` (x5, y5, th5 as the firmware reports it)
// brought into the frame of `origin` (the pose where the path started), the reference at
// t, and the set-point of dwt::track. out: v5, w5, then the pose in the path's frame
// (x, y, th). Returns the reference's segment (-1 outside the path).
DWT_CAPI int dwt_path_track(const void* path, double t, const double* origin,
                            const double* world, const double* gains, double v_max,
                            double w_max, double* out) {
  const dwt::Path& p = *static_cast<const dwt::Path*>(path);
  const dwt::PathReference ref = p.at(t);
  const dwt::PlanarPose q = dwt::relative_pose(get_planar(origin), get_planar(world));
  const dwt::Vec2 sp =
      dwt::track(ref, q, dwt::PathGains{gains[0], gains[1], gains[2]}, dwt::Vec2{v_max, w_max});
  const double v[5] = {sp.a, sp.b, q.x, q.y, q.th};
  memcpy(out, v, sizeof v);
  return ref.segment;
}
