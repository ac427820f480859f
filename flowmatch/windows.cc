// Window sampling over episodes.
#include "flowmatch/windows.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

#include "common/rng.h"

namespace symflow::fm {

WindowSampler::WindowSampler(const DemoDataset& ds, std::vector<int> episode_ids, WindowSpec spec)
    : ds_(&ds), spec_(spec) {
  if (spec.obs_horizon < 1 || spec.pred_horizon < 1)
    throw std::invalid_argument(
        "WindowSampler: horizons must be >= 1 (H = " + std::to_string(spec.obs_horizon) +
        ", T_p = " + std::to_string(spec.pred_horizon) + ")");
  for (int e : episode_ids) {
    if (e < 0 || e >= int(ds.episodes.size()))
      throw std::out_of_range("WindowSampler: episode " + std::to_string(e) + " of " +
                              std::to_string(ds.episodes.size()));
    for (int t = 0; t < ds.episodes[e].length; ++t) index_.emplace_back(e, t);
  }
}

void WindowSampler::get(int64_t i, float* obs, float* actions) const {
  const auto [e, t] = index_.at(i);
  const Episode& ep = ds_->episodes[e];
  const int d_obs = ds_->obs_dim(), d_act = ds_->act_dim();
  for (int h = 0; h < spec_.obs_horizon; ++h) {
    int s = std::max(0, t - spec_.obs_horizon + 1 + h);
    std::memcpy(obs + h * d_obs, ep.obs_at(s, d_obs), sizeof(float) * d_obs);
  }
  for (int k = 0; k < spec_.pred_horizon; ++k) {
    int s = std::min(ep.length - 1, t + k);
    std::memcpy(actions + k * d_act, ep.action_at(s, d_act), sizeof(float) * d_act);
  }
}

EpisodeSplit split_episodes(int n, double val_fraction, uint64_t seed) {
  std::vector<int> ids(n);
  for (int i = 0; i < n; ++i) ids[i] = i;
  // Fisher-Yates with the portable draws, so the split is the same on every standard library.
  Rng rng(seed);
  shuffle(ids.begin(), ids.end(), rng);
  int n_val = int(std::lround(val_fraction * n));
  if (val_fraction > 0 && n > 1) n_val = std::max(n_val, 1);
  n_val = std::min(n_val, n - 1 < 0 ? 0 : n - 1);
  EpisodeSplit s;
  s.val.assign(ids.begin(), ids.begin() + n_val);
  s.train.assign(ids.begin() + n_val, ids.end());
  std::sort(s.val.begin(), s.val.end());
  std::sort(s.train.begin(), s.train.end());
  return s;
}

}  // namespace symflow::fm
