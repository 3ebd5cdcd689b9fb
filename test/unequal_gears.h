// A robot whose two gear trains differ (each ratio off 1), valid for dwt::validate: with
// it det M(alpha) depends on alpha (MotorMap::det_ratio != 0), which the 1:1 DWT never
// exercises. Shared by the tests of the motor map and of the torque maps.
#pragma once
#include "dwt/params.h"

inline dwt::Params unequal_gears() {
  dwt::Params p;
  p.gears.n17 = 1.5;
  p.gears.n79 = 0.8;
  p.gears.n911 = 2.0;
  p.gears.n28 = 1.2;
  p.gears.n810 = 1.1;
  p.gears.n1012 = 0.7;
  return p;
}
