// `symflow collect`: run a task's scripted expert and write demonstrations to HDF5.
#include <cstdio>
#include <memory>
#include <string>

#include "experiments/cli/command.h"
#include "flowmatch/collect.h"
#include "flowmatch/toy_env.h"

namespace {

struct CollectArgs {
  std::string task, variant, config = "e", out, expert;
  double action_noise = 0.0;
  int episodes = 100;
  uint64_t seed = 0;
  int threads = 2;
  bool successful_only = false;
};

symflow::cli::Register reg("collect", [](CLI::App& app) {
  auto args = std::make_shared<CollectArgs>();
  auto* cmd = app.add_subcommand("collect", "Record scripted-expert demonstrations to HDF5");
  cmd->add_option("--task", args->task, "Task name (pusht, reach, box_lift, ..., toy_reach)")
      ->required();
  cmd->add_option("--variant", args->variant, "Task variant (default: the task's default)");
  cmd->add_option("--config", args->config, "Configurations: e, g_r or both (alternating)")
      ->check(CLI::IsMember({"e", "g_r", "both"}));
  cmd->add_option("--episodes", args->episodes, "Number of episodes")->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed, "Seed of episode 0 (episode i uses seed + i)");
  cmd->add_option("--threads", args->threads, "OpenMP threads")->check(CLI::PositiveNumber);
  cmd->add_option("--expert", args->expert,
                  "Scripted expert (default: the task's; pusht: feedback or planner)");
  cmd->add_option("--action-noise", args->action_noise,
                  "DART noise: std-dev added to every executed action component (action units; "
                  "the file records the expert's own actions)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--successful-only", args->successful_only, "Drop the expert's failed episodes");
  cmd->add_option("--out", args->out, "Output HDF5 file")->required();
  cmd->callback([args] {
    namespace fm = symflow::fm;
    fm::CollectOptions o;
    o.episodes = args->episodes;
    o.seed = args->seed;
    o.configs = fm::parse_config_set(args->config);
    o.threads = args->threads;
    o.successful_only = args->successful_only;
    o.expert = args->expert;
    o.action_noise = args->action_noise;
    fm::CollectResult r;
    if (args->task == "toy_reach") {
      fm::ToyReachEnv env;
      r = fm::collect_demos(env, fm::make_toy_expert, o, args->out);
    } else {
      r = fm::collect_demos(args->task, args->variant, o, args->out);
    }
    std::printf("task %s, config %s: %d episodes, expert success rate %.3f (%d/%d)\n",
                args->task.c_str(), args->config.c_str(), r.episodes, r.success_rate,
                int(r.success_rate * r.episodes + 0.5), r.episodes);
    std::printf("wrote %s: %d episodes, %lld steps\n", r.path.c_str(), r.episodes_kept,
                static_cast<long long>(r.steps));
  });
});

}  // namespace
