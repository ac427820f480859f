// `symflow eval`: closed-loop success rate of a trained policy in e or g_r, or of both as mirror
// twins (`--config twins`: every e episode and its g_r twin with mirrored noise, stepped together;
// fm::evaluate_twins).
// Built only when flowmatch has its learning core (autodiff and nn present).
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>

#include "experiments/cli/command.h"
#include "common/stats.h"
#include "experiments/report.h"
#include "flowmatch/evaluate.h"

namespace {

struct EvalArgs {
  std::string run, config = "e", json;
  int episodes = 50, threads = 2;
  uint64_t seed = 0;
  bool mirror_noise = false;
  double tolerance = 1e-3;
};

void print_result(const std::string& run, const char* config, const symflow::fm::EvalResult& r) {
  std::printf(
      "%s in %s: success %.3f +- %.3f (%d/%d, Wilson 95%% [%.3f, %.3f]), mean %.1f steps, "
      "mean score %.3f\n",
      run.c_str(), config, r.success_rate, r.std_error, r.successes, r.episodes, r.ci_low,
      r.ci_high, r.mean_steps, r.mean_score);
}

symflow::cli::Register reg("eval", [](CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  auto* cmd = app.add_subcommand("eval", "Evaluate a trained policy by closed-loop rollouts");
  cmd->add_option("--run", args->run, "Run folder written by symflow train")->required();
  cmd->add_option("--config", args->config,
                  "e, g_r, or twins (each e episode and its mirror twin in g_r)")
      ->check(CLI::IsMember({"e", "g_r", "twins"}));
  cmd->add_option("--episodes", args->episodes, "Rollouts")->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed,
                  "Evaluation seed (episode i resets with 1000000 + seed + i)");
  cmd->add_option("--threads", args->threads, "OpenMP threads (results do not depend on it)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--json", args->json, "Also write the result as JSON to this file");
  cmd->add_flag("--mirror-noise", args->mirror_noise,
                "In g_r, draw the mirrored noise g a0 (the twins of the e episodes)");
  cmd->add_option("--tolerance", args->tolerance,
                  "twins: largest observation deviation for a trajectory to agree")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([args] {
    namespace fm = symflow::fm;
    if (args->config == "twins") {
      fm::TwinEvalOptions o;
      o.episodes = args->episodes;
      o.seed = args->seed;
      o.threads = args->threads;
      o.tolerance = args->tolerance;
      const fm::TwinEvalResult r = fm::evaluate_twins(args->run, o);
      print_result(args->run, "e", r.e);
      print_result(args->run, "g_r (mirrored noise)", r.gr);
      const auto p = symflow::stats::paired(r.e.success, r.gr.success);
      double dev = 0;
      for (double d : r.twins.obs_deviation) dev = std::max(dev, d);
      std::printf("twins: outcomes agree %d/%d (e only %d, g_r only %d, exact McNemar p = %.4g); "
                  "scores e %.3f / g_r %.3f (Wilcoxon signed-rank p = %.4g); "
                  "trajectories within %g: %d/%d; largest observation deviation %.3g\n",
                  r.twins.outcomes_agree, o.episodes, p.only_a, p.only_b,
                  symflow::stats::mcnemar_exact_p(p.only_a, p.only_b), r.e.mean_score,
                  r.gr.mean_score, symflow::stats::wilcoxon_signed_rank_p(r.e.score, r.gr.score),
                  o.tolerance, r.twins.trajectories_agree, o.episodes, dev);
      if (!args->json.empty()) {
        nlohmann::json j = {{"run", args->run}, {"seed", args->seed}, {"e", r.e.to_json()},
                            {"g_r", r.gr.to_json()}, {"twins", r.twins.to_json()}};
        symflow::write_file_atomic(args->json, j.dump(2) + "\n");
      }
      return;
    }
    fm::EvalOptions o;
    o.config = symflow::sims::parse_config(args->config);
    o.episodes = args->episodes;
    o.seed = args->seed;
    o.threads = args->threads;
    o.mirror_noise = args->mirror_noise;
    fm::EvalResult r = fm::evaluate(args->run, o);
    print_result(args->run, args->config.c_str(), r);
    if (!args->json.empty()) {
      nlohmann::json j = r.to_json();
      j["run"] = args->run;
      j["config"] = args->config;
      j["seed"] = args->seed;
      j["mirror_noise"] = args->mirror_noise && args->config == "g_r";
      symflow::write_file_atomic(args->json, j.dump(2) + "\n");
    }
  });
});

}  // namespace

