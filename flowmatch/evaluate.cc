// Parallel closed-loop evaluation.
#include "flowmatch/evaluate.h"

#include <omp.h>

#include <cmath>
#include <exception>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "common/stats.h"

#include "flowmatch/toy_env.h"

namespace symflow::fm {

nlohmann::json EvalResult::to_json() const {
  nlohmann::json j = {
      {"episodes", episodes},     {"successes", successes}, {"success_rate", success_rate},
      {"std_error", std_error},   {"ci95_low", ci_low},     {"ci95_high", ci_high},
      {"mean_steps", mean_steps}, {"success", success},     {"steps", steps},
      {"mean_score", mean_score}, {"score", score}};
  if (!diagnostics.empty()) j["diagnostics"] = diagnostics;
  return j;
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
  if (j.contains("diagnostics"))
    r.diagnostics = j.at("diagnostics").get<std::map<std::string, std::vector<double>>>();
  return r;
}

std::unique_ptr<sims::Env> make_task_env(const std::string& task, const std::string& variant) {
  if (task == "toy_reach") return std::make_unique<ToyReachEnv>();
  return sims::make_env(task, variant == "default" ? "" : variant);
}

namespace {

void check_dims(const PolicyModel& model, const sims::Env& prototype, const char* who) {
  if (prototype.obs_dim() != model.obs_dim() || prototype.act_dim() != model.act_dim())
    throw std::invalid_argument(
        std::string(who) + ": the environment '" + prototype.task() + "' has " +
        std::to_string(prototype.obs_dim()) + " observation and " +
        std::to_string(prototype.act_dim()) + " action dimensions, the policy " +
        std::to_string(model.obs_dim()) + " and " + std::to_string(model.act_dim()));
}

// A NaN in a twin's observation or action counts as this deviation (JSON has no infinity).
constexpr double kNaNDeviation = std::numeric_limits<double>::max();

// max_k |b_k - (g a)_k|, or kNaNDeviation when an entry of either is NaN (std::max would drop
// it: max(d, NaN) is d). `scratch` holds g a.
double mirror_deviation(const eq::SignedPerm& g, const std::vector<double>& a,
                        const std::vector<double>& b, std::vector<double>& scratch) {
  g.apply(a.data(), scratch.data());
  double d = 0;
  for (int k = 0; k < g.size(); ++k) {
    const double e = std::abs(b[k] - scratch[k]);
    if (std::isnan(e)) return kNaNDeviation;
    d = std::max(d, e);
  }
  return d;
}

// One episode of one policy on one environment, a control step at a time.
struct Rollout {
  Rollout(sims::Env* e, Policy* p) : env(e), policy(p) {}
  sims::Env* env;
  Policy* policy;
  std::vector<double> obs, act;
  bool success = false, done = false;
  double best = 0;
  int t = 0;

  void start(uint64_t seed, int episode, sims::MirrorSide config, bool mirror_noise) {
    obs.assign(env->obs_dim(), 0.0);
    act.assign(env->act_dim(), 0.0);
    env->reset(kEvalSeedOffset + seed + uint64_t(episode), config);
    policy->reset(1, (seed + 1) * 0x9E3779B97F4A7C15ull + uint64_t(episode), mirror_noise);
    success = false;
    best = 0;
    t = 0;
    done = env->max_steps() <= 0;
  }
  void observe_and_act() {
    env->observe(obs.data());
    policy->act(obs.data(), act.data());
  }
  void step() {
    const sims::StepResult s = env->step(act.data());
    if (s.success) success = true;
    if (t == 0 || s.reward > best) best = s.reward;
    ++t;
    if (s.done || t >= env->max_steps()) {
      done = true;
      success = success || env->success();
    }
  }
  // Episode i's outcome and the environment's diagnostics at its end into r (whose diagnostics
  // start_result sized: at() only, so that threads writing other episodes never race).
  void write(EvalResult& r, int i) const {
    r.success[i] = success;
    r.steps[i] = t;
    r.score[i] = best;
    const std::vector<std::string> names = env->diagnostic_names();
    std::vector<double> diag(names.size());
    env->diagnostics(diag.data());
    for (size_t k = 0; k < names.size(); ++k) r.diagnostics.at(names[k])[size_t(i)] = diag[k];
  }
};

void start_result(EvalResult& r, int episodes, const sims::Env& prototype) {
  r = EvalResult{};
  r.episodes = episodes;
  r.success.assign(episodes, 0);
  r.steps.assign(episodes, 0);
  r.score.assign(episodes, 0.0);
  for (const std::string& name : prototype.diagnostic_names())
    r.diagnostics[name].assign(size_t(episodes), 0.0);
}

void finish_result(EvalResult& r) {
  double steps = 0, score = 0;
  r.successes = 0;
  for (int i = 0; i < r.episodes; ++i) {  // in episode order: independent of the threads
    r.successes += r.success[i];
    steps += r.steps[i];
    score += r.score[i];
  }
  const double n = r.episodes, p = r.successes / n;
  r.mean_score = score / n;
  r.success_rate = p;
  r.std_error = std::sqrt(p * (1 - p) / n);
  std::tie(r.ci_low, r.ci_high) = stats::wilson_interval(r.successes, r.episodes);
  r.mean_steps = steps / n;
}

// Runs body(i, env, policy) for every episode in parallel, with one environment clone and one
// Policy per thread per `per_thread` (1: evaluate, 2: the twins), and rethrows the first error.
template <class Body>
void for_episodes(std::shared_ptr<const PolicyModel> model, const sims::Env& prototype,
                  int episodes, int threads, int per_thread,
                  const Body& body) {
  std::exception_ptr error;
#pragma omp parallel num_threads(threads)
  {
    std::vector<std::unique_ptr<sims::Env>> envs;
    std::vector<std::unique_ptr<Policy>> policies;
    try {
      for (int k = 0; k < per_thread; ++k) {
        envs.push_back(prototype.clone());
        policies.push_back(std::make_unique<Policy>(model));
      }
    } catch (...) {
#pragma omp critical(symflow_eval_error)
      if (!error) error = std::current_exception();
    }
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i < episodes; ++i) {
      if (int(policies.size()) != per_thread) continue;
      try {
        body(i, envs, policies);
      } catch (...) {
#pragma omp critical(symflow_eval_error)
        if (!error) error = std::current_exception();
      }
    }
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace

EvalResult evaluate(std::shared_ptr<const PolicyModel> model, const sims::Env& prototype,
                    const EvalOptions& o) {
  if (o.episodes < 1) throw std::invalid_argument("evaluate: episodes must be >= 1");
  check_dims(*model, prototype, "evaluate");
  EvalResult r;
  start_result(r, o.episodes, prototype);
  const bool mirror_noise = o.mirror_noise && o.config == sims::MirrorSide::kGr;
  for_episodes(model, prototype, o.episodes, o.threads, 1,
               [&](int i, auto& envs, auto& policies) {
                 Rollout ro(envs[0].get(), policies[0].get());
                 ro.start(o.seed, i, o.config, mirror_noise);
                 while (!ro.done) {
                   ro.observe_and_act();
                   ro.step();
                 }
                 ro.write(r, i);
               });
  finish_result(r);
  return r;
}

TwinEvalResult evaluate_twins(std::shared_ptr<const PolicyModel> model, const sims::Env& prototype,
                              const TwinEvalOptions& o) {
  if (o.episodes < 1) throw std::invalid_argument("evaluate_twins: episodes must be >= 1");
  if (!(o.tolerance >= 0))
    throw std::invalid_argument("evaluate_twins: tolerance must be >= 0, got " +
                                std::to_string(o.tolerance));
  check_dims(*model, prototype, "evaluate_twins");
  const eq::SignedPerm g_obs = prototype.obs_reflection(), g_act = prototype.act_reflection();
  TwinEvalResult r;
  r.twins.tolerance = o.tolerance;
  start_result(r.e, o.episodes, prototype);
  start_result(r.gr, o.episodes, prototype);
  TwinAgreement& tw = r.twins;
  tw.obs_deviation.assign(o.episodes, 0.0);
  tw.act_deviation.assign(o.episodes, 0.0);
  tw.diverged_at.assign(o.episodes, -1);
  for_episodes(model, prototype, o.episodes, o.threads, 2,
               [&](int i, auto& envs, auto& policies) {
                 Rollout a(envs[0].get(), policies[0].get()), b(envs[1].get(), policies[1].get());
                 a.start(o.seed, i, sims::MirrorSide::kE, false);
                 b.start(o.seed, i, sims::MirrorSide::kGr, true);
                 std::vector<double> mirrored(std::max(g_obs.size(), g_act.size()));
                 double obs_dev = 0, act_dev = 0;
                 int diverged = -1;
                 while (!a.done || !b.done) {
                   const bool both = !a.done && !b.done;
                   if (!a.done) a.observe_and_act();
                   if (!b.done) b.observe_and_act();
                   if (both) {
                     const double d = mirror_deviation(g_obs, a.obs, b.obs, mirrored);
                     const double da = mirror_deviation(g_act, a.act, b.act, mirrored);
                     // A NaN in either twin diverges whatever the tolerance (even infinite).
                     const bool nan = d == kNaNDeviation || da == kNaNDeviation;
                     if ((d > o.tolerance || nan) && diverged < 0) diverged = a.t;
                     obs_dev = std::max(obs_dev, d);
                     act_dev = std::max(act_dev, da);
                   }
                   if (!a.done) a.step();
                   if (!b.done) b.step();
                 }
                 a.write(r.e, i);
                 b.write(r.gr, i);
                 tw.obs_deviation[i] = obs_dev;
                 tw.act_deviation[i] = act_dev;
                 tw.diverged_at[i] = diverged;
               });
  finish_result(r.e);
  finish_result(r.gr);
  for (int i = 0; i < o.episodes; ++i) {
    tw.outcomes_agree += r.e.success[i] == r.gr.success[i];
    tw.trajectories_agree += tw.diverged_at[i] < 0;
  }
  return r;
}

TwinEvalResult evaluate_twins(const std::string& run_dir, const TwinEvalOptions& o) {
  Policy p = Policy::load(run_dir);
  auto env = make_task_env(p.model().task, p.model().variant);
  return evaluate_twins(p.model_ptr(), *env, o);
}

nlohmann::json TwinAgreement::to_json() const {
  return {{"tolerance", tolerance},
          {"outcomes_agree", outcomes_agree},
          {"trajectories_agree", trajectories_agree},
          {"obs_deviation", obs_deviation},
          {"act_deviation", act_deviation},
          {"diverged_at", diverged_at}};
}

TwinAgreement TwinAgreement::from_json(const nlohmann::json& j) {
  TwinAgreement t;
  t.tolerance = j.at("tolerance").get<double>();
  t.outcomes_agree = j.at("outcomes_agree").get<int>();
  t.trajectories_agree = j.at("trajectories_agree").get<int>();
  t.obs_deviation = j.at("obs_deviation").get<std::vector<double>>();
  t.act_deviation = j.at("act_deviation").get<std::vector<double>>();
  t.diverged_at = j.at("diverged_at").get<std::vector<int>>();
  return t;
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
