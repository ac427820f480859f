#include "experiments/experiment.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <stdexcept>

#include "flowmatch/policy.h"
#include "flowmatch/trainer.h"
#include "sims/video.h"

namespace symflow::exp {

namespace fs = std::filesystem;

static double now_seconds() {
  using clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(clock::now().time_since_epoch()).count();
}

Budget Budget::named(const std::string& name) {
  Budget b;
  b.name = name;
  if (name == "smoke") {
    // Proves the pipeline end to end; the numbers mean nothing.
    b.demos = 3;
    b.demo_counts = {3};
    b.seeds = 1;
    b.eval_episodes = 2;
    b.render_episodes = 1;
  } else if (name == "quick") {
    // The qualitative picture of Table I within about half an hour on 2 cores.
    b.demos = 50;
    b.demo_counts = {10, 25, 50};
    b.seeds = 3;
    b.eval_episodes = 20;
    b.render_episodes = 1;
  } else if (name == "paper") {
    // The paper's protocol: 3 seeds, 50 rollouts in e and 50 in g_r per seed.
    b.demos = 100;
    b.demo_counts = {10, 20, 50, 100};
    b.seeds = 3;
    b.eval_episodes = 50;
    b.render_episodes = 1;
  } else {
    throw std::invalid_argument("unknown budget '" + name + "': expected smoke, quick or paper");
  }
  return b;
}

nlohmann::json Budget::to_json() const {
  return {{"name", name},   {"demos", demos},
          {"demo_counts", demo_counts}, {"seeds", seeds},
          {"eval_episodes", eval_episodes}, {"render_episodes", render_episodes},
          {"methods", methods}};
}

std::string CellSpec::data_name() const {
  return task + "-" + (variant.empty() ? "default" : variant) + "-" +
         fm::config_set_name(demo_configs) + "-" + std::to_string(demos);
}

std::string CellSpec::run_name() const {
  return data_name() + "/" + fm::method_name(method) + "/seed" + std::to_string(seed);
}

Experiment::Experiment(fs::path out_dir, Budget budget, std::string name)
    : out_(std::move(out_dir)), budget_(std::move(budget)), name_(std::move(name)),
      t0_(now_seconds()) {
  fs::create_directories(out_);
  // "train" is the configuration every cell trains with, up to the cell's method and seed.
  nlohmann::json cfg = {
      {"experiment", name_}, {"budget", budget_.to_json()}, {"train", fm::to_json(train_config())}};
  write_file_atomic(out_ / "config.json", cfg.dump(2) + "\n");
}

double Experiment::seconds() const { return now_seconds() - t0_; }

fm::TrainConfig Experiment::train_config() const {
  fm::TrainConfig cfg = fm::TrainConfig::preset(budget_.name);
  // The network predicts the clean chunk (TrainConfig::output): with the velocity output the
  // noise survived into the sampled chunks and no policy succeeded on box_lift or cabinet_open
  // (0/20 in e, even after 20000 steps); with "clean" a quick baseline opens the cabinet 11/20.
  cfg.output = "clean";
  return cfg;
}

std::string Experiment::dataset(const std::string& task, const std::string& variant,
                                fm::ConfigSet configs, int demos) {
  CellSpec s{task, variant, configs, demos, fm::Method::kBaseline, 0};
  const fs::path path = out_ / "data" / (s.data_name() + ".h5");
  if (fs::exists(path)) return path.string();
  fs::create_directories(path.parent_path());
  fm::CollectOptions o;
  o.episodes = demos;
  o.seed = 0;
  o.configs = configs;
  const double t = now_seconds();
  fm::CollectResult r = fm::collect_demos(task, variant, o, path.string());
  const double dt = now_seconds() - t;
  std::fprintf(stderr, "[%s] collected %d demos of %s (%s): expert success %.2f, %.1f s\n",
               name_.c_str(), r.episodes, task.c_str(), fm::config_set_name(configs),
               r.success_rate, dt);
  append_jsonl(out_ / "data.jsonl", {{"dataset", s.data_name()},
                                     {"task", task},
                                     {"variant", variant},
                                     {"configs", fm::config_set_name(configs)},
                                     {"episodes", r.episodes},
                                     {"expert_success", r.success_rate},
                                     {"steps", r.steps},
                                     {"seconds", dt}});
  return path.string();
}

CellResult Experiment::run_cell(const CellSpec& spec) {
  CellResult res;
  res.spec = spec;
  const std::string data = dataset(spec.task, spec.variant, spec.demo_configs, spec.demos);
  const fs::path run_dir = out_ / "runs" / spec.run_name();

  fm::TrainConfig cfg = train_config();
  cfg.method = spec.method;
  cfg.seed = spec.seed;
  fm::TrainOptions topt;
  topt.progress = ::isatty(2);
  double t = now_seconds();
  fm::TrainResult tr = fm::train(cfg, data, run_dir.string(), topt);
  res.train_seconds = now_seconds() - t;
  res.final_loss = tr.final_loss;

  t = now_seconds();
  // Each evaluation's record names the configuration and seed it was run with, taken from the
  // options evaluate() received.
  auto evaluate_in = [&](sims::MirrorSide config, nlohmann::json& record) {
    fm::EvalOptions eo;
    eo.episodes = budget_.eval_episodes;
    eo.seed = 0;  // the same evaluation episodes for every method and seed (paired comparison)
    eo.config = config;
    fm::EvalResult r = fm::evaluate(run_dir.string(), eo);
    record = r.to_json();
    record["config"] = sims::config_name(eo.config);
    record["seed"] = eo.seed;
    return r;
  };
  nlohmann::json eval_e, eval_gr;
  res.e = evaluate_in(sims::MirrorSide::kE, eval_e);
  res.gr = evaluate_in(sims::MirrorSide::kGr, eval_gr);
  res.eval_seconds = now_seconds() - t;

  std::fprintf(stderr, "[%s] %-40s e %.2f  g_r %.2f  (train %.1f s, eval %.1f s)\n",
               name_.c_str(), spec.run_name().c_str(), res.e.success_rate, res.gr.success_rate,
               res.train_seconds, res.eval_seconds);
  append_jsonl(out_ / "metrics.jsonl", {{"experiment", name_},
                                        {"budget", budget_.name},
                                        {"task", spec.task},
                                        {"variant", spec.variant},
                                        {"demo_configs", fm::config_set_name(spec.demo_configs)},
                                        {"demos", spec.demos},
                                        {"method", fm::method_name(spec.method)},
                                        {"seed", spec.seed},
                                        {"success_e", res.e.success_rate},
                                        {"success_g_r", res.gr.success_rate},
                                        {"success_total", res.total()},
                                        {"eval_e", eval_e},
                                        {"eval_g_r", eval_gr},
                                        {"train_steps", tr.steps},
                                        {"final_loss", tr.final_loss},
                                        {"val_loss", tr.val_loss},
                                        {"train_seconds", res.train_seconds},
                                        {"eval_seconds", res.eval_seconds}});

  if (spec.seed == 0 && budget_.render_episodes > 0) {
    const fs::path prefix = out_ / "renders" / spec.run_name();
    fs::create_directories(prefix.parent_path());
    for (int i = 0; i < budget_.render_episodes; ++i) {
      const uint64_t seed = fm::kEvalSeedOffset + i;
      render_policy_rollout(run_dir.string(), sims::MirrorSide::kE, seed,
                            prefix.string() + "-e-" + std::to_string(i));
      render_policy_rollout(run_dir.string(), sims::MirrorSide::kGr, seed,
                            prefix.string() + "-g_r-" + std::to_string(i));
    }
  }
  return res;
}

Aggregate aggregate(const std::vector<CellResult>& cells) {
  std::vector<double> e, gr, tot, se, sg;
  for (const auto& c : cells) {
    e.push_back(c.e.success_rate);
    gr.push_back(c.gr.success_rate);
    tot.push_back(c.total());
    se.push_back(c.e.mean_score);
    sg.push_back(c.gr.mean_score);
  }
  return {spread_of(e), spread_of(gr), spread_of(tot), spread_of(se), spread_of(sg)};
}

bool render_policy_rollout(const std::string& run_dir, sims::MirrorSide config, uint64_t seed,
                           const std::string& prefix, int size, int max_frames) {
  fm::Policy policy = fm::Policy::load(run_dir);
  auto env = fm::make_task_env(policy.model().task, policy.model().variant);
  env->reset(seed, config);
  policy.reset(1, seed);
  const int every = std::max(1, (env->max_steps() + max_frames - 1) / std::max(1, max_frames));
  std::vector<double> obs(env->obs_dim()), act(env->act_dim());
  std::vector<sims::Image> frames;
  frames.push_back(env->render(size, size));
  sims::StepResult r;
  do {
    env->observe(obs.data());
    policy.act(obs.data(), act.data());
    r = env->step(act.data());
    if (r.done || env->steps() % every == 0) frames.push_back(env->render(size, size));
  } while (!r.done);
  sims::write_gif(prefix + ".gif", frames, 1.0 / (env->control_dt() * every));
  sims::write_png(prefix + ".png", sims::make_strip(frames, 8));
  return r.success;
}

}  // namespace symflow::exp
