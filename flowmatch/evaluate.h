// Closed-loop evaluation of a policy: rollouts over seeded episodes in one configuration, in
// parallel over episodes with OpenMP (one environment clone and one Policy per thread).
//
// Episode i resets the environment with seed `kEvalSeedOffset + seed + i` (disjoint from the
// demonstration seeds 0..N-1 that collection uses) and draws its flow noise from a generator
// seeded by (seed, i), so the result does not depend on the number of threads.
//
// Example:
//   fm::EvalOptions o;  o.config = sims::MirrorSide::kGr;  o.episodes = 50;
//   fm::EvalResult r = fm::evaluate("runs/box_lift_symaug", o);
//   std::printf("%.2f +- %.2f\n", r.success_rate, r.std_error);
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "flowmatch/policy.h"
#include "sims/env.h"

namespace symflow::fm {

constexpr uint64_t kEvalSeedOffset = 1000000;

struct EvalOptions {
  sims::MirrorSide config = sims::MirrorSide::kE;
  int episodes = 50;
  uint64_t seed = 0;
  int threads = 2;
};

struct EvalResult {
  int episodes = 0;
  int successes = 0;
  double success_rate = 0;
  double std_error = 0;            // binomial standard error sqrt(p (1 - p) / n)
  double ci_low = 0, ci_high = 0;  // Wilson 95 % interval
  double mean_steps = 0;           // control steps per episode
  // Score of an episode: the largest reward any step returned (Push-T: the best coverage of
  // the target, clip(coverage / 0.95, 0, 1), the score Diffusion Policy reports); mean over
  // episodes. Partial progress shows here while the success rate is still 0.
  double mean_score = 0;
  std::vector<uint8_t> success;  // per episode
  std::vector<int> steps;        // per episode
  std::vector<double> score;     // per episode
  nlohmann::json to_json() const;
  // The inverse of to_json() (extra keys, e.g. "config" and "seed", are ignored). Throws
  // nlohmann::json::exception naming a missing or mistyped key.
  static EvalResult from_json(const nlohmann::json& j);
};

// Rolls out `model` (e.g. Policy::load(run_dir).model() or Trainer::ema_model()) on clones of
// `prototype`.
EvalResult evaluate(std::shared_ptr<const PolicyModel> model, const sims::Env& prototype,
                    const EvalOptions& options);
// Loads the run folder; the environment is the run's task and variant from sims::make_env
// (or the toy_reach task of flowmatch/toy_env.h).
EvalResult evaluate(const std::string& run_dir, const EvalOptions& options);
// The run folder on a given environment.
EvalResult evaluate(const std::string& run_dir, const sims::Env& prototype,
                    const EvalOptions& options);

// The environment of a run's task: sims::make_env(task, variant), or ToyReachEnv for toy_reach.
std::unique_ptr<sims::Env> make_task_env(const std::string& task, const std::string& variant);

}  // namespace symflow::fm
