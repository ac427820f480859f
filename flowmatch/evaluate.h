// Closed-loop evaluation of a policy: rollouts over seeded episodes in one configuration, in
// parallel over episodes with OpenMP (one environment clone and one Policy per thread).
//
// Episode i resets the environment with seed `kEvalSeedOffset + seed + i` (disjoint from the
// demonstration seeds 0..N-1 that collection uses) and draws its flow noise from a generator
// seeded by (seed, i), so the result does not depend on the number of threads.
//
// evaluate_twins() runs every episode twice in lockstep: in e, and as its mirror twin in g_r
// (the mirrored initial state, and the mirrored noise g a0 for every chunk). For an exactly
// equivariant policy the g_r rollout is then the mirror image of the e rollout up to the
// simulator's and float arithmetic's precision: a closed-loop equivariance test of the whole
// system, reported per episode (TwinEvalResult).
//
// Example:
//   fm::EvalOptions o;  o.config = sims::MirrorSide::kGr;  o.episodes = 50;
//   fm::EvalResult r = fm::evaluate("runs/box_lift_symaug", o);
//   std::printf("%.2f +- %.2f\n", r.success_rate, r.std_error);
#pragma once

#include <cstdint>
#include <map>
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
  // In g_r: draw g a0 instead of a0 (Policy::reset's mirror_noise), so that episode i is the
  // mirror twin of episode i in e with the same seed. Ignored in e.
  bool mirror_noise = false;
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
  // The environment's diagnostics (sims::Env::diagnostic_names) at the end of every episode,
  // by name; empty for a task that has none (and then left out of the JSON).
  std::map<std::string, std::vector<double>> diagnostics;
  nlohmann::json to_json() const;
  // The inverse of to_json() (extra keys, e.g. "config" and "seed", are ignored). Throws
  // nlohmann::json::exception naming a missing or mistyped key.
  static EvalResult from_json(const nlohmann::json& j);
};

// Both configurations of the same episodes (evaluate_twins()).
struct TwinEvalOptions {
  int episodes = 50;
  uint64_t seed = 0;
  int threads = 2;
  // A twin pair's trajectories agree while max_i |obs_g_r - g obs_e|_i stays at or below this,
  // in the observation's own units (m, rad, px).
  double tolerance = 1e-3;
};

// How far the g_r twins of a set of episodes stayed from the mirror images of the e rollouts.
struct TwinAgreement {
  double tolerance = 0;
  // Per episode, over the control steps both twins ran: the largest deviation of the g_r twin's
  // observation from the mirrored e observation, max_t max_i |obs_g_r(t)_i - (g obs_e(t))_i|,
  // and of its action, max_t max_i |a_g_r(t)_i - (g a_e(t))_i| (a NaN counts as the largest
  // double); the first step whose observation deviation exceeded the tolerance, or at which
  // either twin's observation or action held a NaN whatever the tolerance (-1: none).
  std::vector<double> obs_deviation, act_deviation;
  std::vector<int> diverged_at;
  int outcomes_agree = 0;      // episodes whose twins both succeed or both fail
  int trajectories_agree = 0;  // episodes with diverged_at == -1
  nlohmann::json to_json() const;
  static TwinAgreement from_json(const nlohmann::json& j);  // throws naming a missing key
};

struct TwinEvalResult {
  EvalResult e;    // == evaluate() in e with the same seed
  EvalResult gr;   // == evaluate() in g_r with mirror_noise
  TwinAgreement twins;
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

// Every episode in e and its mirror twin in g_r, stepped together (one thread per pair).
TwinEvalResult evaluate_twins(std::shared_ptr<const PolicyModel> model, const sims::Env& prototype,
                              const TwinEvalOptions& options);
TwinEvalResult evaluate_twins(const std::string& run_dir, const TwinEvalOptions& options);

// The environment of a run's task: sims::make_env(task, variant), or ToyReachEnv for toy_reach.
std::unique_ptr<sims::Env> make_task_env(const std::string& task, const std::string& variant);

}  // namespace symflow::fm
