// Status names for the host (dwt::validate itself is constexpr, in dwt/validate.h).
#include "dwt/params.h"

namespace dwt {

#if !defined(__AVR__)
const char* status_name(Status s) {
  switch (s) {
    case Status::Ok: return "ok";
    case Status::BadGeometry: return "bad geometry";
    case Status::BadGear: return "bad gear ratio";
    case Status::BadLimit: return "bad limit";
    case Status::BadMotor: return "bad motor constant";
    case Status::BadGain: return "bad gain";
    case Status::BadPeriod: return "bad period";
    case Status::BadEncoder: return "bad encoder";
    case Status::BadTrajectory: return "bad trajectory";
    case Status::BadMode: return "bad controller mode";
    case Status::BadReference: return "bad reference";
    case Status::NotArmed: return "not armed (send Stop first)";
    case Status::BadFriction: return "bad friction compensation";
    case Status::BadSensor: return "bad alpha sensor configuration";
  }
  return "unknown";
}
#endif

}  // namespace dwt
