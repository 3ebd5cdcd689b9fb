#include "summary.h"

#include <cmath>
#include <cstdio>

namespace sim {

void Json::key(const char* k) {
  if (!body_.empty()) body_ += ", ";
  body_ += quote(k) + ": ";
}

Json& Json::num(const char* k, double v) {
  key(k);
  if (!std::isfinite(v)) {
    body_ += "null";
    return *this;
  }
  char b[64];
  std::snprintf(b, sizeof b, "%.9g", v);
  body_ += b;
  return *this;
}

Json& Json::num(const char* k, int64_t v) {
  key(k);
  body_ += std::to_string(v);
  return *this;
}

Json& Json::boolean(const char* k, bool v) {
  key(k);
  body_ += v ? "true" : "false";
  return *this;
}

Json& Json::str(const char* k, const std::string& v) {
  key(k);
  body_ += quote(v);
  return *this;
}

Json& Json::raw(const char* k, const std::string& json) {
  key(k);
  body_ += json.empty() ? "null" : json;
  return *this;
}

std::string Json::quote(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += c;
    } else if (uint8_t(c) < 0x20) {
      char b[8];
      std::snprintf(b, sizeof b, "\\u%04x", c);
      o += b;
    } else {
      o += c;
    }
  }
  return o + "\"";
}

static std::string stats_json(const Stats& s) {
  Json j;
  j.num("count", s.count()).num("median", s.median()).num("max", s.max()).num("min", s.min());
  return j.done();
}

// stats_json plus the values themselves (the first Stats::kKept, 20,000) and, if given,
// the method.
static std::string stats_with_values(const Stats& s, const char* method) {
  std::string js = stats_json(s);
  std::string list = ", \"values\": [";
  const std::vector<uint32_t>& v = s.first_values();
  for (size_t i = 0; i < v.size(); i++) list += (i ? "," : "") + std::to_string(v[i]);
  list += "]";
  if (*method) list += std::string(", \"method\": \"") + method + "\"";
  js.insert(js.size() - 1, list);
  return js;
}

// --backlash (backlash.h): per motor the time off both faces, the impacts and the largest
// |gap|; per wheel the encoder-implied minus the true wheel angle (plant.h's
// BacklashFigures). All 0 without backlash.
static std::string backlash_json(const Plant& pl, double play_deg) {
  Json b;
  b.num("play_deg", play_deg);
  for (int k = 0; k < 2; k++) {
    const Backlash& m = pl.backlash(k);
    Json e;
    e.num("free_s", m.free_seconds()).num("impacts", m.impacts()).num("gap_max_rad", m.gap_max());
    b.raw(k == 0 ? "motor1" : "motor2", e.done());
  }
  const BacklashFigures& w = pl.wheel_error();
  for (int k = 0; k < 2; k++) {
    Json e;
    e.num("error_max_rad", w.max_abs[k]).num("error_span_rad", w.hi[k] - w.lo[k]);
    b.raw(k == 0 ? "wheel1" : "wheel2", e.done());
  }
  return b.done();
}

// The alpha sensor's frames and errors (as5047p.h) and the bus's conflicts (spi_bus.h),
// the latter also without the sensor. The CSn times: the shortest seen, null until seen.
static std::string alpha_sensor_json(const As5047p* chip, uint64_t conflicts) {
  const As5047p::Stats st = chip ? chip->stats() : As5047p::Stats();
  auto ns = [](double s) { return s < 0 ? NAN : s * 1e9; };
  Json a;
  a.boolean("fitted", chip != nullptr);
  a.num("frames", st.frames).num("angle_reads", st.angle_reads);
  a.num("mode_errors", st.mode_errors).num("parity_errors", st.parity_errors);
  a.num("framing_errors", st.framing_errors).num("invalid_commands", st.invalid_commands);
  a.num("bus_conflicts", conflicts);
  a.num("csn_high_min_ns", ns(st.csn_high_min_s)).num("csn_lead_min_ns", ns(st.csn_lead_min_s));
  return a.done();
}

std::string make_summary(const RunInfo& r) {
  Json j;
  j.str("elf", r.elf);
  j.str("end_state", r.end_state);
  j.num("sim_seconds", r.sim_seconds);
  j.num("cycles", r.cycles);
  j.num("wall_seconds", r.wall_seconds);
  j.num("realtime_factor", r.wall_seconds > 0 ? r.sim_seconds / r.wall_seconds : 0.0);
  j.num("flash_bytes", r.flash_bytes);
  j.num("ram_static_bytes", r.data_bytes + r.bss_bytes);

  Probes& p = *r.probes_rw;
  j.num("stack_peak_bytes", p.stack_peak_painted());
  j.num("stack_peak_sampled_bytes", p.stack_peak_sampled());
  j.num("free_ram_start", uint32_t(p.static_end()));  // __heap_start: painted from here
  j.str("stack_method", "painted free RAM (.bss end to RAMEND), lowest overwritten byte; "
                        "SP sampled at markers/ISRs/plant steps as a cross-check");
  // Every step's cycles too, in marker order: the k-th value is the step whose telemetry
  // frame says step = k, so a host can pick the steps of one run state. The same steps
  // without the interrupts nested in them (mostly the encoders') are the step's own work.
  j.raw("step_cycles", stats_with_values(p.step_cycles(), ""));
  j.raw("step_own_cycles",
        stats_with_values(p.step_own_cycles(),
                          "step marker cycles minus every interrupt that ran inside the "
                          "step (response + vector to RETI + RETI)"));
  j.raw("usb_task_cycles", stats_json(p.usb_cycles()));
  {
    // Start jitter: the spread of the compare-match-to-step-marker latency (16 cycles/us).
    const Stats& l = p.step_latency();
    j.raw("step_start_latency_cycles", stats_json(l));
    j.num("step_start_jitter_us", l.empty() ? 0.0 : (l.max() - l.min()) / 16.0);
  }
  {
    Stats all;
    for (int k = 0; k < 2; k++) all.merge(p.isr_cycles(k));
    // simavr raises the vector's RUNNING irq as it jumps to the vector and lowers it while
    // executing RETI, before RETI's own 4 cycles are counted; the 4-cycle interrupt
    // response comes before. The total an interrupt costs the main program is both added.
    constexpr uint32_t kResponseAndReti = 4 + 4;
    const bool any = !all.empty();
    Json e;
    e.num("median", any ? all.median() + kResponseAndReti : 0u);
    e.num("max", any ? all.max() + kResponseAndReti : 0u);
    e.num("count", all.count());
    e.num("vector_to_reti_median", all.median()).num("vector_to_reti_max", all.max());
    e.raw("int0", stats_json(p.isr_cycles(0))).raw("int1", stats_json(p.isr_cycles(1)));
    e.str("method", "median/max: 4 (interrupt response) + vector entry to RETI (simavr's "
                    "per-vector RUNNING irq, int0/int1 raw) + 4 (RETI)");
    j.raw("encoder_isr_cycles", e.done());
  }
  {
    Json c;
    for (int k = 0; k < 2; k++) {
      Json e;
      e.num("up", r.enc[k]->sent_up()).num("down", r.enc[k]->sent_down());
      e.num("net", r.enc[k]->sent_net()).num("glitches", r.enc[k]->glitches());
      e.num("late", r.enc[k]->late_pulses()).num("max_queue", r.enc[k]->max_queue());
      c.raw(k == 0 ? "enc1" : "enc2", e.done());
    }
    j.raw("counts_sent", c.done());
  }
  {
    std::string list = "[";
    for (const auto& f : r.faults->injected()) {
      Json e;
      e.str("kind", f.kind).num("t", f.t).num("amount", f.amount);
      if (list.size() > 1) list += ", ";
      list += e.done();
    }
    j.raw("faults_injected", list + "]");
  }
  j.num("watchdog_resets", p.watchdog_resets());
  j.num("resets", p.resets());
  j.num("open_resets", r.open_resets);
  if (r.reset_on_open_s >= 0) j.num("reset_on_open_s", r.reset_on_open_s);
  else j.raw("reset_on_open_s", "null");
  j.num("watchdog_second_timeouts", r.watchdog_forced);
  // The longest interval between two WDRs, against the time-out set at the end (us).
  j.num("watchdog_feed_max_us", r.watchdog_feed_max_us);
  j.num("watchdog_timeout_us", r.watchdog_timeout_us);
  // The longest interval over the time-out in force during it, and the most an interval
  // exceeded the control period (over intervals of one period; us).
  j.num("watchdog_feed_max_ratio", r.watchdog_feed_max_ratio);
  j.num("watchdog_feed_late_max_us", r.watchdog_feed_late_max_us);
  {
    std::string list = "[";
    for (double t : p.reset_times()) {
      char b[32];
      std::snprintf(b, sizeof b, "%s%.6f", list.size() > 1 ? ", " : "", t);
      list += b;
    }
    j.raw("reset_times", list + "]");
  }
  j.num("ls7184_mode", r.ls7184_mode);
  if (r.plant) {
    Plant& pl = *r.plant;
    const PwmConfig a = pl.driver(0).pwm();
    Json w;
    w.str("timer0", a.describe()).boolean("phase_correct", a.phase_correct).num("freq_hz", a.freq_hz);
    w.num("unsupported_mode_steps",
          uint64_t(pl.driver(0).unsupported_mode_steps() + pl.driver(1).unsupported_mode_steps()));
    j.raw("pwm", w.done());
    const auto& s = pl.state();
    Json q;
    q.num("hz", r.plant_hz).num("steps", pl.steps());
    q.num("x5", s.x5).num("y5", s.y5).num("th5", s.th5).num("alpha", s.alpha);
    q.num("thd1", s.thd1).num("thd2", s.thd2).num("th1", s.th1).num("th2", s.th2);
    q.num("i1_max_A", pl.max_abs_current(0)).num("i2_max_A", pl.max_abs_current(1));
    q.num("energy_in_J", pl.energy_in()).boolean("stalled", pl.stalled());
    q.num("inertia_scale", pl.inertia_scale()).num("wheel_radius_m", pl.wheel_radius());
    q.str("torque_map", pl.virtual_work() ? "virtual-work" : "report");
    const dwt::PlantFriction& f = pl.friction();
    q.num("joint_viscous", f.joint.viscous).num("joint_coulomb", f.joint.coulomb);
    q.num("front_axle_viscous", f.front.viscous).num("front_axle_coulomb", f.front.coulomb);
    q.num("rear_axle_viscous", f.rear.viscous).num("rear_axle_coulomb", f.rear.coulomb);
    q.num("rear_track_m", f.rear_track).num("rear_wheel_radius_m", f.rear_radius);
    j.raw("plant", q.done());
    j.raw("backlash", backlash_json(pl, r.backlash_deg));
  } else {
    j.raw("plant", "null");
  }
  if (r.tick) {
    Json t;
    t.num("hz", r.tick_test_hz).boolean("opened", r.tick->opened());
    t.num("window_start", r.tick->window_start()).num("reversal", r.tick->reversal());
    t.num("pause_s", 0.10);
    t.num("window_end", r.tick->window_end());
    j.raw("tick_test", t.done());
  }
  {
    Json s;
    s.num("to_host", r.link->bytes_to_host()).num("from_host", r.link->bytes_from_host());
    s.num("dropped", r.link->bytes_dropped()).num("injected", r.link->bytes_injected());
    s.num("cut", r.link->bytes_cut());
    s.num("unheard", r.link->bytes_unheard());
    s.num("first_opens", uint64_t(r.link->first_opens()));
    s.num("discarded", r.link->bytes_discarded()).num("stale", r.link->bytes_stale());
    s.str("pty", r.link->name());
    j.raw("serial", s.done());
  }
  j.raw("usb", r.usb_json);
  j.raw("alpha_sensor", alpha_sensor_json(r.alpha_sensor, r.spi_conflicts));
  return j.done();
}

}  // namespace sim
