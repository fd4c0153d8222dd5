// Test support (host and Cortex-M7 test image): a frame as one line of text, each field of its
// LAYOUTS entry in order, integers in decimal, float32 as its 8 hex digits of bits, arrays
// comma-separated -- the text tests/test_firmware.py makes from protocol.decode_payload.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "gjx_protocol.hpp"

namespace gjx {
// Decodes the frame's payload into its typed message, writes the description into desc and
// the frame re-encoded from the typed message into out (>= kMaxFrame). Returns the re-encoded
// length, or 0 when the payload does not decode.
size_t describe_and_reencode(const Frame& f, char* desc, size_t desc_cap, uint8_t* out);
}  // namespace gjx
