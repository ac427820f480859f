// Parallel closed-loop evaluation.
#include "flowmatch/evaluate.h"

#include <omp.h>

#include <cmath>
#include <exception>
#include <stdexcept>

#include "flowmatch/toy_env.h"

namespace symflow::fm {

nlohmann::json EvalResult::to_json() const {
  return {{"episodes", episodes},     {"successes", successes}, {"success_rate", success_rate},
          {"std_error", std_error},   {"ci95_low", ci_low},     {"ci95_high", ci_high},
          {"mean_steps", mean_steps}, {"success", success},     {"steps", steps},
          {"mean_score", mean_score}, {"score", score}};
}

EvalResult EvalResult::from_json(const nlohmann::json& j) {
  EvalResult r;
  r.episodes = j.at("episodes").get<int>();
  r.successes = j.at("successes").get<int>();
  r.success_rate = j.at("success_rate").get<double>();
  r.std_error = j.at("std_error").get<double>();
  r.ci_low = j.at("ci95_low").get<double>();
  r.ci_high = j.at("ci95_high").get<double>();
  r.mean_steps = j.at("mean_steps").get<double>();
  r.mean_score = j.at("mean_score").get<double>();
  r.success = j.at("success").get<std::vector<uint8_t>>();
  r.steps = j.at("steps").get<std::vector<int>>();
  r.score = j.at("score").get<std::vector<double>>();
  return r;
}

std::unique_ptr<sims::Env> make_task_env(const std::string& task, const std::string& variant) {
  if (task == "toy_reach") return std::make_unique<ToyReachEnv>();
  return sims::make_env(task, variant == "default" ? "" : variant);
}

EvalResult evaluate(std::shared_ptr<const PolicyModel> model, const sims::Env& prototype,
                    const EvalOptions& o) {
  if (o.episodes < 1) throw std::invalid_argument("evaluate: episodes must be >= 1");
  if (prototype.obs_dim() != model->obs_dim() || prototype.act_dim() != model->act_dim())
    throw std::invalid_argument(
        "evaluate: the environment '" + prototype.task() + "' has " +
        std::to_string(prototype.obs_dim()) + " observation and " +
        std::to_string(prototype.act_dim()) + " action dimensions, the policy " +
        std::to_string(model->obs_dim()) + " and " + std::to_string(model->act_dim()));
  EvalResult r;
  r.episodes = o.episodes;
  r.success.assign(o.episodes, 0);
  r.steps.assign(o.episodes, 0);
  r.score.assign(o.episodes, 0.0);
  std::exception_ptr error;
#pragma omp parallel num_threads(o.threads)
  {
    std::unique_ptr<sims::Env> env;
    std::unique_ptr<Policy> policy;
    try {
      env = prototype.clone();
      policy = std::make_unique<Policy>(model);
    } catch (...) {
#pragma omp critical(symflow_eval_error)
      if (!error) error = std::current_exception();
    }
    std::vector<double> obs(prototype.obs_dim()), act(prototype.act_dim());
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i < o.episodes; ++i) {
      if (!env || !policy) continue;
      try {
        env->reset(kEvalSeedOffset + o.seed + uint64_t(i), o.config);
        policy->reset(1, (o.seed + 1) * 0x9E3779B97F4A7C15ull + uint64_t(i));
        bool success = false;
        double best = 0;
        int t = 0;
        for (; t < env->max_steps(); ++t) {
          env->observe(obs.data());
          policy->act(obs.data(), act.data());
          sims::StepResult s = env->step(act.data());
          if (s.success) success = true;
          if (t == 0 || s.reward > best) best = s.reward;
          if (s.done) {
            ++t;
            break;
          }
        }
        r.success[i] = success || env->success();
        r.steps[i] = t;
        r.score[i] = best;
      } catch (...) {
#pragma omp critical(symflow_eval_error)
        if (!error) error = std::current_exception();
      }
    }
  }
  if (error) std::rethrow_exception(error);
  double steps = 0, score = 0;
  for (int i = 0; i < o.episodes; ++i) {  // in episode order: independent of the threads
    r.successes += r.success[i];
    steps += r.steps[i];
    score += r.score[i];
  }
  r.mean_score = score / o.episodes;
  const double n = o.episodes, p = r.successes / n;
  r.success_rate = p;
  r.std_error = std::sqrt(p * (1 - p) / n);
  const double z = 1.959963984540054, z2 = z * z;
  const double centre = (p + z2 / (2 * n)) / (1 + z2 / n);
  const double half = z * std::sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n);
  r.ci_low = std::max(0.0, centre - half);
  r.ci_high = std::min(1.0, centre + half);
  r.mean_steps = steps / n;
  return r;
}

EvalResult evaluate(const std::string& run_dir, const sims::Env& prototype, const EvalOptions& o) {
  Policy p = Policy::load(run_dir);
  return evaluate(std::shared_ptr<const PolicyModel>(p.model_ptr()), prototype, o);
}

EvalResult evaluate(const std::string& run_dir, const EvalOptions& o) {
  Policy p = Policy::load(run_dir);
  auto env = make_task_env(p.model().task, p.model().variant);
  return evaluate(p.model_ptr(), *env, o);
}

}  // namespace symflow::fm
