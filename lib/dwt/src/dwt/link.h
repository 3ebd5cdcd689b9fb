// The serial link between the robot and the host (docs/protocol.md): frames are
//   COBS( payload || crc16_xmodem(payload) little-endian ) 0x00
// CRC-16/XMODEM (poly 0x1021, init 0) is avr-libc's _crc_xmodem_update and Python's
// binascii.crc_hqx(data, 0). All multi-byte fields are little-endian; floats are IEEE-754
// binary32 (the AVR's float and numpy's '<f4').
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace dwt {
namespace link {

// 2: the friction record paged in status_page holds the joint's too (24 bytes, seq % 64).
// 3: alpha_sensor added at the end; status_page pages the AlphaSensorRecord after it.
const uint8_t kSchemaVersion = 3;
const size_t kMaxPayload = 128;

enum FrameType : uint8_t {
  kTelemetry = 0x01,  // robot -> host, one per control step
  kStart = 0x10,      // host -> robot: run a reference input
  kManual = 0x11,     // host -> robot: manual (v5, w5); must be refreshed within 200 ms
  kStop = 0x12,       // host -> robot: motors off now
  kConfig = 0x13,     // host -> robot: control period (only while idle)
  kChassis = 0x14,    // host -> robot: manual chassis (v6, w6), ManualCommand's layout;
                      // the same 200 ms (dwt::ControlLoop::manual_chassis)
  kFriction = 0x15,   // host -> robot: one motor's or the joint's friction compensation
                      // (only while idle); the robot keeps it in EEPROM
  kAlphaSensor = 0x16,  // host -> robot: the alpha sensor's configuration (only while
                        // idle); the robot keeps it in EEPROM
};

// Fault bits in Telemetry::faults.
enum Fault : uint16_t {
  kFaultCommandTimeout = 1u << 0,  // manual reference not refreshed within 200 ms
  kFaultBadFrame = 1u << 1,        // a command frame was refused since the last telemetry
  kFaultWatchdogReset = 1u << 2,   // this boot followed a watchdog reset (until next start)
  kFaultOverrun = 1u << 3,         // this step started late; latched (until a start) when
                                   // a step ran two periods over and was stopped
  kFaultEncoder = 1u << 4,         // implausible count jump this step; or the alpha sensor
                                   // had not read for kAlphaFreshTime while the chassis
                                   // reversed (latched until a start); motors stopped
  kFaultSaturated = 1u << 5,       // torque, voltage or duty saturated this step
  kFaultJoystickLost = 1u << 6,    // no report for 200 ms, detach, or receiver asleep
  kFaultUsb = 1u << 7,             // USB host error (enumeration or transfer)
  kFaultHidLayout = 1u << 8,       // joystick descriptor refused (no X/Y/button 1)
  kFaultDeadman = 1u << 9,         // joystick button 1 released while moving
  kFaultTxOverflow = 1u << 10,     // a telemetry frame could not be queued
  // The feedback monitor stopped the motors (dwt/feedback_monitor.h); latched until a
  // start. Silent: driven hard, the encoder still (unplugged, or the rotor blocked).
  // Reversed: speeding up against its drive (the encoder counts the wrong way).
  kFaultSilent1 = 1u << 11,
  kFaultSilent2 = 1u << 12,
  kFaultReversed1 = 1u << 13,
  kFaultReversed2 = 1u << 14,
  // Stalled: a wheel held still under a fifth of its torque limit or more for 1.5 s (blocked
  // on the floor, jammed); either wheel (the telemetry's wheel rates say which). Latched
  // like the four above.
  kFaultWheelStalled = 1u << 15,
};

// Telemetry::state: dwt::LoopState's values (0 Idle, 1 Trajectory, 2 Manual), and 3 for a
// Manual of the chassis (ControlLoop::chassis(), the Chassis command or joystick button 5),
// so that a log says which twist the set-point was of. v5_ref/w5_ref are the planet-
// carrier's y_d in either case: under chassis control, what the loop derived this step.
const uint8_t kStateChassis = 3;

#if defined(__GNUC__)
#define DWT_PACKED __attribute__((packed))
#else
#define DWT_PACKED
#endif

struct DWT_PACKED Telemetry {
  uint8_t type;          // kTelemetry
  uint8_t version;       // kSchemaVersion
  uint16_t seq;          // +1 every control step (a gap means a lost frame)
  uint32_t step;         // control steps since boot
  uint16_t period_us;    // control period [us]
  uint8_t state;         // dwt::LoopState, or kStateChassis
  uint8_t mode;          // dwt::ControllerMode
  uint8_t kind;          // dwt::TrajectoryKind
  uint8_t rx_rejects;    // refused command frames since boot (wraps)
  uint16_t faults;       // Fault bits
  uint16_t overruns;     // late steps since boot (saturates)
  uint16_t step_cycles;  // CPU cycles of the previous control step (saturates)
  float t;               // time since the run started [s]
  int32_t count1, count2;        // cumulative LS7184 clock counts
  float v5_ref, w5_ref;          // reference input y_d [m/s, rad/s]
  float thd1_ref, thd2_ref;      // desired wheel rates after saturation [rad/s]
  float thd1, thd2;              // measured wheel rates [rad/s]
  float x5_ref, y5_ref;          // reference planet-carrier position [m]
  float x5, y5, th5, alpha;      // estimated pose [m, m, rad, rad]
  float tau1, tau2;              // wheel torques [N m]
  int16_t i1_mA, i2_mA;          // current magnitude from VPROPI [mA]
  int16_t vtau1_mV, vtau2_mV;    // eq. 133 [mV]
  int16_t vemf1_mV, vemf2_mV;    // eq. 134 [mV]
  int16_t vf1_mV, vf2_mV;        // eq. 135 [mV]
  int16_t pwm1, pwm2;            // signed compare value, -255..255
  uint16_t joy_buttons;          // bit n = button n+1
  int8_t joy_x, joy_y;           // normalized stick, -127..127 (y forward positive)
  uint8_t usb_state;             // USB host state (0 = nothing attached)
  uint8_t status_page;           // bits 0-3: the last refused dwt::Status (0 = none);
                                 // bits 4-7: nibble seq % 64 of the FrictionRecord, then
                                 // of the AlphaSensorRecord
  uint16_t alpha_sensor;         // bits 0-13: the angle read this step (AS5047P ANGLECOM,
                                 // 16384 a turn; 0 unless bits 14-15 say kAlphaOk or
                                 // kAlphaRefused);
                                 // bits 14-15: AlphaStatus
};

// The alpha sensor (an AS5047P magnetic angle sensor on the carrier-chassis joint, beyond
// the report: its §5 names the encoder on alpha that it lacked): status in telemetry.
enum AlphaStatus : uint8_t {
  kAlphaOff = 0,    // not configured: alpha is dead-reckoned (eq. 103)
  kAlphaOk = 1,     // read this step: alpha is the sensor's
  kAlphaError = 2,  // configured, but this step's reading failed (a frame's parity or error
                    // flag, or DIAAGC: magnet too weak or strong, CORDIC overflow, offset
                    // loop not finished): alpha dead-reckoned this step
  kAlphaRefused = 3,  // read, but refused: the readings disagreed with the wheels
                      // (ControlLoop::alpha_refused, kAlphaDriftLimit); alpha dead-reckoned
                      // until a Stop, a joystick taking over or an AlphaSensor command
};
const uint16_t kAlphaCountsPerTurn = 16384;
// AlphaSensorRecord::flags
const uint8_t kAlphaEnabled = 1u << 0;   // read the sensor (D8 becomes its chip select)
const uint8_t kAlphaReversed = 1u << 1;  // its angle grows as alpha decreases
// The sensor's configuration, as the robot stores it and pages it after the FrictionRecord.
struct DWT_PACKED AlphaSensorRecord {
  uint16_t zero;     // the angle it reads at alpha = 0, 0..16383
  uint8_t flags;     // kAlphaEnabled, kAlphaReversed; no other bit
  uint8_t reserved;  // 0
};
// A record the robot takes (from the host or its EEPROM): zero within a turn, no flag
// beyond the two, reserved 0.
inline bool alpha_record_ok(const AlphaSensorRecord& r) {
  return r.zero < kAlphaCountsPerTurn && (r.flags & ~(kAlphaEnabled | kAlphaReversed)) == 0 &&
         r.reserved == 0;
}

// The friction compensation in force (dwt::ControlLoop::frictions: motors 1 and 2, the
// joint) and the alpha sensor's configuration, sent a nibble per telemetry frame in
// status_page's high bits: nibble k = seq % 64 is byte k / 2's low (k even) or high (k odd)
// nibble of the 28 bytes FrictionRecord then AlphaSensorRecord, and 0 for k >= 56 (past
// them). 64 frames carry it all (3.2 s at 50 ms, 0.32 s at 5 ms) at no cost in frame
// length or RAM; a power of two, so that seq % 64 runs on across seq's wrap.
struct DWT_PACKED FrictionRecord {
  float coulomb1, viscous1, coulomb2, viscous2;  // [N m], [N m s/rad] at the rotors
  float coulomb_joint, viscous_joint;            // [N m], [N m s/rad] at the alpha joint
};
const uint8_t kFrictionPages = 64;
// The status_page byte of the frame with sequence number seq; friction: a FrictionRecord's
// 24 bytes, alpha: an AlphaSensorRecord's 4.
inline uint8_t status_page(uint8_t status, const uint8_t* friction, const uint8_t* alpha,
                           uint16_t seq) {
  const uint8_t k = uint8_t(seq) & (kFrictionPages - 1);
  const uint8_t n = 2 * sizeof(FrictionRecord);
  if (k >= n + 2 * sizeof(AlphaSensorRecord)) return status & 0x0f;
  const uint8_t b = k < n ? friction[k >> 1] : alpha[(k - n) >> 1];
  return uint8_t((status & 0x0f) | ((k & 1) ? (b & 0xf0) : uint8_t(b << 4)));
}

struct DWT_PACKED StartCommand {
  uint8_t type;  // kStart
  uint8_t kind;  // dwt::TrajectoryKind 1..5
  uint8_t mode;  // dwt::ControllerMode
  float rho;     // [1/s]
};
struct DWT_PACKED ManualCommand {
  uint8_t type;  // kManual (or kChassis: v5, w5 then carry v6, w6)
  uint8_t mode;
  float rho;
  float v5, w5;  // [m/s, rad/s]
};
struct DWT_PACKED StopCommand {
  uint8_t type;  // kStop
};
struct DWT_PACKED ConfigCommand {
  uint8_t type;        // kConfig
  uint16_t period_ms;  // 5..50
};
struct DWT_PACKED FrictionCommand {
  uint8_t type;   // kFriction
  uint8_t motor;  // 1 or 2, or dwt::kJointFriction (3): the carrier-chassis joint
  float coulomb;  // c [N m] at the rotor, in [0, dwt::kCoulombMax) (the joint: its c, in
                  // [0, dwt::kJointCoulombMax))
  float viscous;  // b [N m s/rad] at the rotor, in [0, dwt::kViscousMax) (the joint's
                  // b, in [0, dwt::kJointViscousMax))
};

struct DWT_PACKED AlphaSensorCommand {
  uint8_t type;   // kAlphaSensor
  uint8_t flags;  // AlphaSensorRecord's
  uint16_t zero;  // AlphaSensorRecord's, 0..16383
};

uint16_t crc16_xmodem(const uint8_t* data, size_t n);

// Encodes payload + CRC with COBS and a trailing 0x00 into out (capacity >= n + 4 +
// (n + 2) / 254, i.e. n + 5 + n / 254 always suffices).
// Returns the number of bytes written.
size_t encode_frame(const uint8_t* payload, size_t n, uint8_t* out);

// The same frame, built in place without a second buffer (the robot's telemetry): the
// payload is in buf[1..n], buf has room for n + 4 bytes, and n + 2 < 255 (no 254-byte COBS
// block, so no byte has to move). Returns n + 4, the frame length.
size_t encode_frame_in_place(uint8_t* buf, size_t n);

// Byte-at-a-time receiver: feed() returns true when a complete frame with a good CRC is
// available in payload()/size() (valid until the next feed()). Bad CRC, overlong or too
// short frames (fewer than type + CRC) are counted and dropped; a 0x00 with nothing
// before it (idle line, resynchronization) is not a frame and is not counted.
class FrameDecoderBase {
 public:
  bool feed(uint8_t byte);
  const uint8_t* payload() const { return buf_; }
  size_t size() const { return size_; }
  uint16_t errors() const { return errors_; }

 protected:
  constexpr FrameDecoderBase(uint8_t* buf, size_t capacity) : buf_(buf), cap_(capacity) {}

 private:
  uint8_t* buf_;
  size_t cap_;  // payload + CRC bytes that fit
  size_t len_ = 0, size_ = 0;
  uint8_t code_ = 0, left_ = 0;
  bool overflow_ = false;
  uint16_t errors_ = 0;
};

// MaxPayload: the longest payload accepted; the robot only needs its commands'
// (kMaxCommandPayload), a host or simulator reading telemetry the full kMaxPayload.
template <size_t MaxPayload>
class BasicFrameDecoder : public FrameDecoderBase {
 public:
  // constexpr: a global decoder is constant-initialized (no start-up code).
  constexpr BasicFrameDecoder() : FrameDecoderBase(storage_, MaxPayload + 2) {}
  BasicFrameDecoder(const BasicFrameDecoder&) = delete;  // buf_ points into this object

 private:
  uint8_t storage_[MaxPayload + 2] = {};
};
typedef BasicFrameDecoder<kMaxPayload> FrameDecoder;
const size_t kMaxCommandPayload = sizeof(ManualCommand);  // the longest command

}  // namespace link
}  // namespace dwt
