// Synthetic demonstrations shaped like the bimanual tasks, for the train-step benchmarks: d_obs
// observation and d_act action dimensions with a swap-the-halves-and-negate-their-first-entry
// reflection, `episodes` episodes of `length` steps of standard normal values (seed 0).
#pragma once

#include <random>
#include <string>

#include "flowmatch/dataset.h"

namespace symflow::bench {

// Left/right blocks of n/2 dimensions swapped; the first entry of each block negated.
inline eq::SignedPerm swap_halves(int n) {
  eq::SignedPerm p = eq::SignedPerm::identity(n);
  const int h = n / 2;
  for (int i = 0; i < n; ++i) {
    p.perm[i] = i < h ? i + h : i - h;
    p.sign[i] = (i % h == 0) ? -1 : 1;
  }
  return p;
}

inline fm::DemoDataset synthetic_demos(int d_obs, int d_act, int episodes, int length) {
  fm::DemoDataset ds;
  ds.task = "synthetic";
  ds.variant = "default";
  for (int i = 0; i < d_obs; ++i) ds.obs_names.push_back("o" + std::to_string(i));
  for (int i = 0; i < d_act; ++i) ds.act_names.push_back("a" + std::to_string(i));
  ds.obs_reflection = swap_halves(d_obs);
  ds.act_reflection = swap_halves(d_act);
  std::mt19937_64 rng(0);
  std::normal_distribution<float> g(0, 1);
  for (int e = 0; e < episodes; ++e) {
    fm::Episode ep;
    ep.length = length;
    ep.success = true;
    for (int t = 0; t < length * d_obs; ++t) ep.obs.push_back(g(rng));
    for (int t = 0; t < length * d_act; ++t) ep.actions.push_back(g(rng));
    ds.episodes.push_back(ep);
  }
  return ds;
}

}  // namespace symflow::bench
