// Parallel collection of expert demonstrations.
#include "flowmatch/collect.h"

#include <omp.h>

#include <cmath>
#include <exception>
#include <stdexcept>
#include <vector>

#include "common/rng.h"

namespace symflow::fm {

ConfigSet parse_config_set(const std::string& s) {
  if (s == "e") return ConfigSet::kE;
  if (s == "g_r" || s == "gr") return ConfigSet::kGr;
  if (s == "both") return ConfigSet::kBoth;
  throw std::invalid_argument("unknown configuration set '" + s + "': expected e, g_r or both");
}

const char* config_set_name(ConfigSet c) {
  switch (c) {
    case ConfigSet::kE:
      return "e";
    case ConfigSet::kGr:
      return "g_r";
    case ConfigSet::kBoth:
      return "both";
  }
  return "?";
}

namespace {

sims::MirrorSide episode_config(ConfigSet set, int i) {
  if (set == ConfigSet::kE) return sims::MirrorSide::kE;
  if (set == ConfigSet::kGr) return sims::MirrorSide::kGr;
  return i % 2 == 0 ? sims::MirrorSide::kE : sims::MirrorSide::kGr;
}

// One expert episode on `env`: obs[t] is observed before actions[t] is applied; with
// `action_noise` the env executes actions[t] plus noise (mirrored in g_r) instead.
Episode run_episode(sims::Env& env, sims::Expert& expert, uint64_t seed, sims::MirrorSide config,
                    double action_noise) {
  const int d_obs = env.obs_dim(), d_act = env.act_dim();
  std::vector<double> obs(d_obs), act(d_act), noise(d_act), executed(d_act);
  const eq::SignedPerm reflect = env.act_reflection();
  Rng rng(seed * 0x9E3779B97F4A7C15ull + 0xDA3E39CB94B95BDBull);
  Episode e;
  e.seed = seed;
  e.config = config;
  env.reset(seed, config);
  expert.reset(env, seed);
  for (int t = 0; t < env.max_steps(); ++t) {
    env.observe(obs.data());
    expert.act(env, act.data());
    for (double v : obs) e.obs.push_back(float(v));
    for (double v : act) e.actions.push_back(float(v));
    ++e.length;
    const double* to_execute = act.data();
    if (action_noise > 0) {
      for (int j = 0; j < d_act; ++j) noise[j] = action_noise * standard_normal(rng);
      if (config == sims::MirrorSide::kGr)
        reflect.apply(noise.data(), executed.data());  // the e twin's noise, reflected
      else
        executed = noise;
      for (int j = 0; j < d_act; ++j) executed[j] += act[j];
      to_execute = executed.data();
    }
    sims::StepResult r = env.step(to_execute);
    if (r.done) break;
  }
  e.success = env.success();
  return e;
}

}  // namespace

DemoDataset collect(const sims::Env& prototype, const ExpertFactory& make_expert,
                    const CollectOptions& o) {
  if (o.episodes < 1) throw std::invalid_argument("collect: episodes must be >= 1");
  if (o.threads < 1) throw std::invalid_argument("collect: threads must be >= 1");
  if (!(o.action_noise >= 0) || !std::isfinite(o.action_noise))
    throw std::invalid_argument("collect: action_noise must be finite and >= 0");
  DemoDataset ds;
  ds.task = prototype.task();
  ds.variant = prototype.variant();
  ds.obs_names = prototype.obs_names();
  ds.act_names = prototype.act_names();
  ds.obs_reflection = prototype.obs_reflection();
  ds.act_reflection = prototype.act_reflection();

  std::vector<Episode> episodes(o.episodes);
  std::exception_ptr error;
#pragma omp parallel num_threads(o.threads)
  {
    std::unique_ptr<sims::Env> env;
    try {
      env = prototype.clone();
    } catch (...) {
#pragma omp critical(symflow_collect_error)
      if (!error) error = std::current_exception();
    }
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i < o.episodes; ++i) {
      if (!env) continue;
      try {
        auto expert = make_expert(*env);
        episodes[i] =
            run_episode(*env, *expert, o.seed + uint64_t(i), episode_config(o.configs, i),
                        o.action_noise);
      } catch (...) {
#pragma omp critical(symflow_collect_error)
        if (!error) error = std::current_exception();
      }
    }
  }
  if (error) std::rethrow_exception(error);
  for (auto& e : episodes)
    if (!o.successful_only || e.success) ds.episodes.push_back(std::move(e));
  return ds;
}

CollectResult collect_demos(const sims::Env& prototype, const ExpertFactory& make_expert,
                            const CollectOptions& o, const std::string& out_path) {
  // Count successes before successful_only filtering: run all, then filter.
  CollectOptions all = o;
  all.successful_only = false;
  DemoDataset ds = collect(prototype, make_expert, all);
  CollectResult r;
  r.path = out_path;
  r.episodes = int(ds.episodes.size());
  r.success_rate = ds.success_rate();
  if (o.successful_only) {
    std::vector<Episode> kept;
    for (auto& e : ds.episodes)
      if (e.success) kept.push_back(std::move(e));
    ds.episodes = std::move(kept);
  }
  r.episodes_kept = int(ds.episodes.size());
  r.steps = ds.total_steps();
  write_dataset(ds, out_path);
  return r;
}

CollectResult collect_demos(const std::string& task, const std::string& variant,
                            const CollectOptions& o, const std::string& out_path) {
  std::unique_ptr<sims::Env> env = sims::make_env(task, variant);
  sims::make_expert(*env, o.expert);  // an unknown expert name fails before any work
  const std::string name = o.expert;
  return collect_demos(
      *env, [name](const sims::Env& e) { return sims::make_expert(e, name); }, o, out_path);
}

}  // namespace symflow::fm
