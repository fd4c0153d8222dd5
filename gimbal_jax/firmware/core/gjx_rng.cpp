// See gjx_rng.hpp. The steps are those of NumPy's PCG64 (pcg64_next64) and of
// numpy.random.Generator's random / standard_normal (random_standard_uniform,
// random_standard_normal), so a run draws the NumPy runtime's numbers exactly.
#include "gjx_rng.hpp"

#include <math.h>

namespace gjx {
namespace {

// PCG64's multiplier, 2549297995355413924 * 2^64 + 4865540595714422341
constexpr uint64_t kMulHi = 0x2360ED051FC65DA4ull, kMulLo = 0x4385DF649FCCF645ull;
// the ziggurat's rightmost layer x_255 = r and 1/r
constexpr double kZigR = 3.6541528853610088, kZigInvR = 0.27366123732975828;

// hi:lo = a b, the full 128-bit product of two 64-bit words from their 32-bit halves (each
// partial product one 32 x 32 -> 64 multiply)
inline void mul64(uint64_t a, uint64_t b, uint64_t& hi, uint64_t& lo) {
  const uint32_t a0 = static_cast<uint32_t>(a), a1 = static_cast<uint32_t>(a >> 32);
  const uint32_t b0 = static_cast<uint32_t>(b), b1 = static_cast<uint32_t>(b >> 32);
  const uint64_t p00 = static_cast<uint64_t>(a0) * b0, p01 = static_cast<uint64_t>(a0) * b1;
  const uint64_t p10 = static_cast<uint64_t>(a1) * b0, p11 = static_cast<uint64_t>(a1) * b1;
  const uint64_t mid = (p00 >> 32) + (p01 & 0xFFFFFFFFu) + (p10 & 0xFFFFFFFFu);
  lo = (mid << 32) | (p00 & 0xFFFFFFFFu);
  hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
}

}  // namespace

uint64_t Pcg64::next64() {
  // state = state * M + inc (mod 2^128)
  uint64_t hi, lo;
  mul64(state_lo, kMulLo, hi, lo);
  hi += state_hi * kMulLo + state_lo * kMulHi;
  const uint64_t lo2 = lo + inc_lo;
  hi += inc_hi + (lo2 < lo ? 1u : 0u);
  state_hi = hi;
  state_lo = lo2;
  // XSL-RR: rotr64(hi ^ lo, state >> 122)
  const uint64_t x = hi ^ lo2;
  const unsigned rot = static_cast<unsigned>(hi >> 58);
  return (x >> rot) | (x << ((64u - rot) & 63u));
}

double Pcg64::next_double() {
  // (x >> 11) * 2^-53 with the 53-bit integer converted as 21 + 32 bits: both halves and
  // their sum are exact in double (< 2^53), so this is NumPy's value; the M7 converts
  // 32-bit integers in one instruction, 64-bit ones in a library call
  const uint64_t m = next64() >> 11;
  const double hi = static_cast<double>(static_cast<uint32_t>(m >> 32));
  const double lo = static_cast<double>(static_cast<uint32_t>(m));
  return (hi * 4294967296.0 + lo) * (1.0 / 9007199254740992.0);
}

double Pcg64::standard_normal() {
  for (;;) {
    // one word: 8 bits of layer, 1 of sign, 52 of abscissa
    uint64_t r = next64();
    const unsigned idx = static_cast<unsigned>(r & 0xFF);
    r >>= 8;
    const bool negative = (r & 1u) != 0;
    const uint64_t rabs = (r >> 1) & 0x000FFFFFFFFFFFFFull;
    double x = static_cast<double>(rabs) * kZigguratWi[idx];
    if (negative) x = -x;
    if (rabs < kZigguratKi[idx]) return x;  // inside the layer's rectangle (~99 %)
    if (idx == 0) {
      // the tail beyond r (Marsaglia 1964), on 1 - U so that log never sees 0
      for (;;) {
        const double xx = -kZigInvR * log1p(-next_double());
        const double yy = -log1p(-next_double());
        if (yy + yy > xx * xx) return ((rabs >> 8) & 1u) ? -(kZigR + xx) : kZigR + xx;
      }
    }
    // the wedge between two layers: accept under the density exp(-x^2/2)
    if ((kZigguratFi[idx - 1] - kZigguratFi[idx]) * next_double() + kZigguratFi[idx] <
        exp(-0.5 * x * x))
      return x;
  }
}

}  // namespace gjx
