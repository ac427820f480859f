// Demonstration datasets: episodes of (observation, action) pairs and the task's reflection,
// stored in HDF5 in a robomimic-like layout (docs/formats.md):
//
//   /                      attrs: format, format_version, task, variant, obs_names, act_names,
//                                 obs_perm, obs_sign, act_perm, act_sign
//   /data                  attrs: num_demos, total (sum of episode lengths)
//   /data/demo_<i>/obs     (T x d_obs) float32
//   /data/demo_<i>/actions (T x d_act) float32
//   /data/demo_<i>         attrs: num_samples (T), seed (uint64), config ("e" or "g_r"),
//                                 success (uint8 0/1)
//
// write_dataset() writes to "<path>.tmp" and renames, so a reader never sees half a file.
// load_dataset() validates every field and throws std::runtime_error naming the file and the
// field that is missing or malformed.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "equivariance/signed_perm.h"
#include "sims/env.h"

namespace symflow::fm {

// One demonstration: T control steps; obs[t] was observed, then actions[t] was applied.
struct Episode {
  int length = 0;              // T
  std::vector<float> obs;      // (T x d_obs), row-major
  std::vector<float> actions;  // (T x d_act), row-major
  uint64_t seed = 0;           // the Env::reset() seed
  sims::MirrorSide config = sims::MirrorSide::kE;
  bool success = false;  // the expert's episode met the task's success test

  const float* obs_at(int t, int d_obs) const { return obs.data() + int64_t(t) * d_obs; }
  const float* action_at(int t, int d_act) const { return actions.data() + int64_t(t) * d_act; }
};

struct DemoDataset {
  std::string task;                    // e.g. "box_lift"
  std::string variant;                 // e.g. "default"
  std::vector<std::string> obs_names;  // (d_obs)
  std::vector<std::string> act_names;  // (d_act)
  eq::SignedPerm obs_reflection;       // g_r on one observation (d_obs)
  eq::SignedPerm act_reflection;       // g_r on one action (d_act)
  std::vector<Episode> episodes;

  int obs_dim() const { return static_cast<int>(obs_names.size()); }
  int act_dim() const { return static_cast<int>(act_names.size()); }
  int64_t total_steps() const;
  // Fraction of episodes whose success flag is set (0 for an empty dataset).
  double success_rate() const;
  // Checks sizes, representations and that every observation and action is finite (the test
  // load_dataset() applies to a file, for data built in memory); throws std::invalid_argument
  // naming `what`, the field and, for a non-finite value, the episode, step and dimension.
  void validate(const std::string& what) const;
};

// Writes `ds` to `path` (through "<path>.tmp" and a rename). Throws on any HDF5 error.
void write_dataset(const DemoDataset& ds, const std::string& path);

// Reads and validates a file written by write_dataset() (or by anything that follows the
// layout, e.g. h5py). Throws std::runtime_error("<path>: <field>: <what is wrong>").
DemoDataset load_dataset(const std::string& path);

}  // namespace symflow::fm
