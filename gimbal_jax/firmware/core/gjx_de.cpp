// See gjx_de.hpp; each step names the NumPy expression of runtime/de.py or
// components/bounds.py it computes.
#include "gjx_de.hpp"

#include <math.h>

namespace gjx {
namespace {

inline float clip(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }

// numpy.mod for floats: the remainder with the divisor's sign (b > 0 here)
inline float mod(float a, float b) {
  float m = fmodf(a, b);
  if (m != 0.0f && m < 0.0f) m += b;
  return m;
}

// bounds.apply_bounds on one component: x the trial, parent its member, fresh its
// reinit value
float apply_bounds(uint8_t rule, float x, float parent, float lo, float hi, float fresh) {
  switch (rule) {
    case BOUND_CLIP:
      return clip(x, lo, hi);
    case BOUND_REINIT:                          // outside(x, lo, hi): fresh lo + u (hi - lo)
      return (x < lo || x > hi) ? fresh : x;
    case BOUND_REFLECT: {
      const float width = hi - lo;
      float y = mod(x - lo, 2.0f * width);      // fold onto one period [0, 2w)
      if (y > width) y = 2.0f * width - y;      // the second half mirrors back
      return clip(lo + y, lo, hi);
    }
    default: {                                  // BOUND_MIDPOINT
      if (x < lo) x = 0.5f * (parent + lo);
      if (x > hi) x = 0.5f * (parent + hi);
      return clip(x, lo, hi);
    }
  }
}

}  // namespace

float roll_error(const Chain& c, const float* q) {
  Frames fr;
  forward(c, q, fr);
  const float* l = fr.los;
  const float* up = fr.up;
  float ref[3] = {-l[2] * l[0], -l[2] * l[1], -l[2] * l[2]};  // (0,0,1) projected _|_ LOS
  ref[2] += 1.0f;
  const float cr[3] = {ref[1] * up[2] - ref[2] * up[1], ref[2] * up[0] - ref[0] * up[2],
                       ref[0] * up[1] - ref[1] * up[0]};
  return atan2f(cr[0] * l[0] + cr[1] * l[1] + cr[2] * l[2],
                ref[0] * up[0] + ref[1] * up[1] + ref[2] * up[2]);
}

float objective(const Chain& c, const Weights& w, const float* q, const float t[3],
                const float* q_prev, float* e) {
  *e = pointing_error(c, q, t);
  if (w.pure) return *e;
  float motion = 0.0f, smooth = 0.0f, limit = 0.0f;
  for (uint32_t j = 0; j < c.n; ++j) {
    const float dq = q[j] - q_prev[j];
    const float dq2 = dq * dq;
    motion += w.inertia[j] * dq2;                   // (inertia dq2).sum(axis=0)
    smooth = j ? fmaxf(smooth, dq2) : dq2;          // dq2.max(axis=0)
    const float margin = fminf(q[j] - c.lo[j], c.hi[j] - q[j]);
    const float short_of = fmaxf(w.margin - margin, 0.0f);
    limit += short_of * short_of;                   // (relu(m0 - margin) ** 2).sum
  }
  float f = *e + w.motion * motion + w.smooth * smooth;
  if (w.limit != 0.0f) f = f + w.limit * limit;
  if (w.roll != 0.0f && c.n >= 3) f = f + w.roll * fabsf(roll_error(c, q));
  return f;
}

void de_take_uniform(const Chain& c, const DeParams& p, DeWork& w, unsigned row, unsigned i,
                     double u) {
  const unsigned n = c.n, pop = p.pop;
  if (row < 3) {        // o_k = 1 + floor(u (P - 1 - k)) (u span >= 0: trunc = floor)
    w.offsets[row * pop + i] = static_cast<uint16_t>(1 + static_cast<unsigned>(
        u * (static_cast<double>(pop) - 1.0 - row)));
  } else if (row == 3) {  // j_rand = floor(u_3 n)
    w.jrand[i] = static_cast<uint8_t>(static_cast<unsigned>(u * n));
  } else if (row < 4 + n) {  // cross = u <= CR
    w.cross[(row - 4) * pop + i] = u <= p.CR;
  } else {  // reinit_values: lo + u (hi - lo)
    const unsigned j = row - 4 - n;
    w.fresh[j * pop + i] = c.lo[j] + static_cast<float>(u) * (c.hi[j] - c.lo[j]);
  }
}

void de_finish_draws(const DeParams& p, DeWork& w) {
  const unsigned pop = p.pop;
  uint16_t* o0 = w.offsets;
  uint16_t* o1 = w.offsets + pop;
  uint16_t* o2 = w.offsets + 2 * pop;
  const bool three = p.strategy == RAND1BIN;  // the donors a strategy reads (MUTATIONS' k)
  for (unsigned i = 0; i < pop; ++i) {
    o1[i] = static_cast<uint16_t>(o1[i] + (o1[i] >= o0[i]));    // o2 skips o1
    if (three) {
      const uint16_t a = o0[i] < o1[i] ? o0[i] : o1[i], b = o0[i] < o1[i] ? o1[i] : o0[i];
      o2[i] = static_cast<uint16_t>(o2[i] + (o2[i] >= a));       // o3 skips both
      o2[i] = static_cast<uint16_t>(o2[i] + (o2[i] >= b));
    }
    o0[i] = static_cast<uint16_t>((i + o0[i]) % pop);            // r = (i + o) mod P
    o1[i] = static_cast<uint16_t>((i + o1[i]) % pop);
    o2[i] = static_cast<uint16_t>(three ? (i + o2[i]) % pop : 0);
    w.cross[w.jrand[i] * pop + i] = 1;                           // j_rand always crosses
  }
}

void de_draw(const Chain& c, const DeParams& p, Pcg64& rng, DeWork& w) {
  const unsigned rows = 4 + 2 * c.n;
  for (unsigned row = 0; row < rows; ++row)
    for (unsigned i = 0; i < p.pop; ++i) de_take_uniform(c, p, w, row, i, rng.next_double());
  de_finish_draws(p, w);
}

uint32_t argmin(const float* f, uint32_t pop) {
  uint32_t b = 0;
  for (uint32_t i = 1; i < pop; ++i)
    if (f[i] < f[b]) b = i;
  return b;
}

uint32_t de_generation(const Chain& c, const Weights& wt, const DeParams& p, float* x, float* f,
                       float* e, uint32_t b, const float t[3], const float* q_prev, DeWork& w) {
  const unsigned n = c.n, pop = p.pop;
  const float F = p.F;
  const uint16_t *r1 = w.offsets, *r2 = w.offsets + pop, *r3 = w.offsets + 2 * pop;
  float q[kMaxJoints];
  for (unsigned i = 0; i < pop; ++i) {
    for (unsigned j = 0; j < n; ++j) {
      const float* xj = x + j * pop;
      float v;  // the strategy's mutation (runtime/de.py _rand1, _best1, _current_to_best1)
      if (p.strategy == RAND1BIN) v = xj[r1[i]] + F * (xj[r2[i]] - xj[r3[i]]);
      else if (p.strategy == BEST1BIN) v = xj[b] + F * (xj[r1[i]] - xj[r2[i]]);
      else v = xj[i] + F * (xj[b] - xj[i]) + F * (xj[r1[i]] - xj[r2[i]]);
      const float trial = w.cross[j * pop + i] ? v : xj[i];  // where(cross, v, x)
      q[j] = w.trial[j * pop + i] = apply_bounds(p.bound_rule, trial, xj[i], c.lo[j], c.hi[j],
                                                 w.fresh[j * pop + i]);
    }
    w.ft[i] = objective(c, wt, q, t, q_prev, &w.et[i]);
  }
  for (unsigned i = 0; i < pop; ++i) {  // greedy selection, Alg. 1 l.21: f(u) <= f(x)
    if (w.ft[i] <= f[i]) {
      for (unsigned j = 0; j < n; ++j) x[j * pop + i] = w.trial[j * pop + i];
      f[i] = w.ft[i];
      e[i] = wt.pure ? f[i] : w.et[i];
    }
  }
  return argmin(f, pop);
}

}  // namespace gjx
