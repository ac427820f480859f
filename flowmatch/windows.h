// Training windows over demonstration episodes, padded the way Diffusion Policy pads.
//
// A window at step t of an episode of length T holds
//   obs:     the H observations o_{t-H+1} .. o_t      (H x d_obs), indices below 0 -> 0
//   actions: the T_p actions    a_t .. a_{t+T_p-1}    (T_p x d_act), indices above T-1 -> T-1
// i.e. the first observation and the last action are repeated at the episode edges. Every step
// t in [0, T) of every selected episode is one window.
#pragma once

#include <cstdint>
#include <vector>

#include "flowmatch/dataset.h"

namespace symflow::fm {

struct WindowSpec {
  int obs_horizon = 2;    // H
  int pred_horizon = 16;  // T_p
};

class WindowSampler {
 public:
  // Windows over the episodes `episode_ids` of `ds` (which must outlive the sampler).
  WindowSampler(const DemoDataset& ds, std::vector<int> episode_ids, WindowSpec spec);

  int64_t size() const { return int64_t(index_.size()); }
  const WindowSpec& spec() const { return spec_; }
  int obs_size() const { return spec_.obs_horizon * ds_->obs_dim(); }     // H * d_obs
  int chunk_size() const { return spec_.pred_horizon * ds_->act_dim(); }  // T_p * d_act
  // Copies window `i` (0 <= i < size()) into obs (H*d_obs) and actions (T_p*d_act).
  void get(int64_t i, float* obs, float* actions) const;

 private:
  const DemoDataset* ds_;
  WindowSpec spec_;
  std::vector<std::pair<int, int>> index_;  // (episode, t) per window
};

// A deterministic split of episodes 0..n-1: `val_fraction` of them (rounded, at least one when
// n > 1 and val_fraction > 0) go to validation, chosen by a shuffle seeded with `seed`.
struct EpisodeSplit {
  std::vector<int> train, val;
};
EpisodeSplit split_episodes(int n, double val_fraction, uint64_t seed);

}  // namespace symflow::fm
