// Demonstration collection: run a task's scripted expert for N seeded episodes and record every
// (observation, action) pair, in parallel over episodes with OpenMP.
//
// Episode i is reset with seed `options.seed + i` (the expert too), so the result does not depend
// on the number of threads. With ConfigSet::kBoth, even episodes run in `e` and odd ones in `g_r`.
//
// Example (what `symflow collect` does):
//   fm::CollectOptions o;
//   o.episodes = 100; o.seed = 0; o.configs = fm::ConfigSet::kE;
//   fm::CollectResult r = fm::collect_demos("box_lift", "", o, "box_lift_e.h5");
//   std::printf("expert success %.3f\n", r.success_rate);
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "flowmatch/dataset.h"
#include "sims/env.h"

namespace symflow::fm {

// Which configurations the demonstrations come from.
enum class ConfigSet { kE, kGr, kBoth };
ConfigSet parse_config_set(const std::string& s);  // "e", "g_r" or "both"; throws otherwise
const char* config_set_name(ConfigSet c);

struct CollectOptions {
  int episodes = 100;                 // number of episodes to run
  uint64_t seed = 0;                  // episode i uses Env::reset(seed + i, ...)
  ConfigSet configs = ConfigSet::kE;  // kBoth alternates e (even i) and g_r (odd i)
  int threads = 2;                    // OpenMP threads (results do not depend on it)
  bool successful_only = false;       // drop the episodes the expert failed (else kept, flagged)
  // The scripted expert (sims::make_expert's name; "" = the task's default).
  std::string expert;
  // DART-style noise injection (Laskey et al. 2017): the env executes the expert's action plus
  // Gaussian noise of this standard deviation (in action units, e.g. px for Push-T) on every
  // component, while the dataset records the expert's own action, so the demonstrations show
  // the expert recovering from the states its perturbed self visits. The noise of episode i is
  // drawn from its own stream (seeded by seed + i) and reflected by the action representation
  // in g_r, so the g_r episode of a seed is the mirror image of the e episode. 0 = none.
  double action_noise = 0.0;
};

using ExpertFactory = std::function<std::unique_ptr<sims::Expert>(const sims::Env&)>;

// Runs the episodes on clones of `prototype` with experts from `make_expert`, returns them.
// The returned dataset carries the task, variant, dimension names and reflections of the env.
DemoDataset collect(const sims::Env& prototype, const ExpertFactory& make_expert,
                    const CollectOptions& options);

struct CollectResult {
  std::string path;         // the file written
  int episodes = 0;         // episodes run
  int episodes_kept = 0;    // episodes written (all unless successful_only)
  double success_rate = 0;  // expert success over the episodes run
  int64_t steps = 0;        // (obs, action) pairs written
};

// The entry point the experiment runner calls: collect on sims::make_env(task, variant) with
// sims::make_expert(), write the HDF5 file `out_path` (atomically), and report.
CollectResult collect_demos(const std::string& task, const std::string& variant,
                            const CollectOptions& options, const std::string& out_path);

// The same on any environment (e.g. the toy task of flowmatch/toy_env.h).
CollectResult collect_demos(const sims::Env& prototype, const ExpertFactory& make_expert,
                            const CollectOptions& options, const std::string& out_path);

}  // namespace symflow::fm
