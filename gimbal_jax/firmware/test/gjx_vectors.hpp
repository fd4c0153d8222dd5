// The vectors of gjx_selftest.cpp, defined in the generated gjx_vectors.cpp
// (tests/test_firmware.py write_vectors): data only, compiled without instrumentation.
#pragma once
#include <stdint.h>

extern const uint8_t kFrameBytes[];
extern const uint32_t kFrameOff[];
extern const unsigned kFrameCount;
extern const char* const kFrameDesc[];
extern const uint8_t kStream[];
extern const uint32_t kChunkLen[];
extern const uint32_t kChunkT[];
extern const unsigned kChunkCount;
extern const int64_t kStreamStats[8];
extern const uint16_t kStreamCrc;
extern const float kPiGains[9];
extern const float kPiDt, kPiN, kPiKe;
extern const unsigned kPiT;
extern const float kPiIn[];
extern const float kPiOut[];
extern const float kStabGains[17];
extern const float kStabDt;
extern const float kStabMotor[4];
extern const unsigned kStabT;
extern const float kStabIn[];
extern const float kStabOut[];
