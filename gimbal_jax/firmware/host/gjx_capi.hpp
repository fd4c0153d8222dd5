// What the host C ABI's files share (host/gjx_capi.cpp, host/gjx_twin_capi.cpp): the output
// buffer frames are written into, and the box a Device lives in (its config, the device, the
// buffer its emitted frames go to, its on-board solver).  Callers allocate the box
// (gjx_sizeof_device); nothing here allocates.
#pragma once
#include <string.h>

#include "gjx_device.hpp"

namespace gjx {

struct Out { uint8_t* buf; size_t cap; size_t len; };

inline void put(Out& o, const uint8_t* p, size_t k) {
  if (o.len + k <= o.cap) memcpy(o.buf + o.len, p, k);
  o.len += k;  // a caller sees len > cap: its buffer was too small
}

struct DeviceBox { DeviceConfig cfg; Device dev; Out out; IkSolver ik; };

}  // namespace gjx
