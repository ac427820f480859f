// `symflow eval`: closed-loop success rate of a trained policy in e or g_r.
// Built only when flowmatch has its learning core (autodiff and nn present).
#include <cstdio>
#include <memory>
#include <string>

#include "experiments/cli/command.h"
#include "experiments/report.h"
#include "flowmatch/evaluate.h"

namespace {

struct EvalArgs {
  std::string run, config = "e", json;
  int episodes = 50, threads = 2;
  uint64_t seed = 0;
};

symflow::cli::Register reg("eval", [](CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  auto* cmd = app.add_subcommand("eval", "Evaluate a trained policy by closed-loop rollouts");
  cmd->add_option("--run", args->run, "Run folder written by symflow train")->required();
  cmd->add_option("--config", args->config, "e or g_r")->check(CLI::IsMember({"e", "g_r"}));
  cmd->add_option("--episodes", args->episodes, "Rollouts")->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed,
                  "Evaluation seed (episode i resets with 1000000 + seed + i)");
  cmd->add_option("--threads", args->threads, "OpenMP threads (results do not depend on it)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--json", args->json, "Also write the result as JSON to this file");
  cmd->callback([args] {
    namespace fm = symflow::fm;
    fm::EvalOptions o;
    o.config = symflow::sims::parse_config(args->config);
    o.episodes = args->episodes;
    o.seed = args->seed;
    o.threads = args->threads;
    fm::EvalResult r = fm::evaluate(args->run, o);
    std::printf(
        "%s in %s: success %.3f +- %.3f (%d/%d, Wilson 95%% [%.3f, %.3f]), mean %.1f steps\n",
        args->run.c_str(), args->config.c_str(), r.success_rate, r.std_error, r.successes,
        r.episodes, r.ci_low, r.ci_high, r.mean_steps);
    if (!args->json.empty()) {
      nlohmann::json j = r.to_json();
      j["run"] = args->run;
      j["config"] = args->config;
      j["seed"] = args->seed;
      symflow::write_file_atomic(args->json, j.dump(2) + "\n");
    }
  });
});

}  // namespace

