// Shared by the Push-T expert tests: closed-loop mirror equivariance of a scripted expert.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "sims/pusht.h"

namespace symflow::sims {

// Two experts of type X, seeded `seed`, act closed loop in e and in g_r from the same reset seed
// for up to `steps` steps (fewer if either episode ends; *played says how many). Returns the
// largest distance between the g_r action and the reflection of the e action.
template <class X>
double closed_loop_mirror_deviation(uint64_t seed, int steps, int* played = nullptr) {
  PushTEnv e(false), g(false);
  e.reset(seed, MirrorSide::kE);
  g.reset(seed, MirrorSide::kGr);
  X xe, xg;
  xe.reset(e, seed);
  xg.reset(g, seed);
  const auto ra = e.act_reflection();
  double worst = 0;
  int t = 0;
  while (t < steps) {
    double a[2], b[2], rb[2];
    xe.act(e, a);
    xg.act(g, b);
    ra.apply(a, rb);
    worst = std::max(worst, std::hypot(b[0] - rb[0], b[1] - rb[1]));
    ++t;
    const bool done_e = e.step(a).done, done_g = g.step(b).done;
    if (done_e || done_g) break;
  }
  if (played) *played = t;
  return worst;
}

}  // namespace symflow::sims
