// `symflow reproduce`: the paper's experiments at a budget (smoke, quick, paper).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>

#include "experiments/cli/command.h"
#include "experiments/experiment.h"

namespace symflow::cli {
namespace {

struct ReproduceArgs {
  std::string which;
  std::string budget = "quick";
  std::string out;
  std::string methods;  // comma-separated subset of the four methods (default: all)
  std::string tasks;    // comma-separated subset of the experiment's tasks (default: all)
  int seeds = 0;        // override the budget's number of training seeds (0: keep)
  int episodes = 0;     // override the budget's evaluation rollouts per configuration (0: keep)
  int renders = -1;     // override the budget's rendered rollouts per configuration (-1: keep)
  int threads = 0;      // per process (0: the preset's; under MPI the cores shared by the ranks)
  std::vector<std::string> overrides;  // --set key=value: TrainConfig fields for every cell
};

// The non-empty items of a comma-separated list, in order.
std::vector<std::string> split_commas(const std::string& list) {
  std::vector<std::string> out;
  std::string item;
  for (char c : list + ",") {
    if (c != ',') {
      item += c;
    } else if (!item.empty()) {
      out.push_back(item);
      item.clear();
    }
  }
  return out;
}

void run_reproduce(const ReproduceArgs& a) {
  exp::Budget b = exp::Budget::named(a.budget);
  if (!a.methods.empty()) {
    b.methods.clear();
    for (const std::string& m : split_commas(a.methods))
      b.methods.push_back(fm::method_name(fm::parse_method(m)));
  }
  // --tasks: each must be a task of the experiment (of one of them with `all`).
  std::vector<std::string> known;
  for (const char* e : {"table1", "sample-efficiency", "spatial", "can-in-bowl", "pusht"})
    if (a.which == "all" || a.which == e)
      for (const std::string& t : exp::experiment_tasks(e))
        if (std::find(known.begin(), known.end(), t) == known.end()) known.push_back(t);
  for (const std::string& t : split_commas(a.tasks)) {
    if (std::find(known.begin(), known.end(), t) == known.end()) {
      std::string list;
      for (const std::string& k : known) list += (list.empty() ? "" : ", ") + k;
      throw std::invalid_argument("reproduce: --tasks '" + t + "' is not a task of " + a.which +
                                  " (its tasks: " + list + ")");
    }
    b.tasks.push_back(t);
  }
  if (a.seeds < 0 || a.episodes < 0)
    throw std::invalid_argument("reproduce: --seeds and --episodes must be positive");
  if (a.seeds > 0) b.seeds = a.seeds;
  if (a.episodes > 0) b.eval_episodes = a.episodes;
  if (a.renders >= 0) b.render_episodes = a.renders;
  b.train_overrides = parse_overrides(a.overrides);
  const std::filesystem::path out =
      a.out.empty() ? std::filesystem::path("results") / (a.which + "-" + a.budget)
                    : std::filesystem::path(a.out);
  if (a.threads < 0) throw std::invalid_argument("reproduce: --threads must be positive");
  const bool all = a.which == "all";
  auto sub = [&](const char* name) { return all ? out / name : out; };
  // The cells of each experiment are shared over the ranks (one rank: run here).
  dist::Comm& w = world();
  const int threads = a.threads > 0 ? a.threads : default_threads(0);
  using Run = void (*)(const std::filesystem::path&, const exp::Budget&, const exp::Sweep&);
  const std::pair<const char*, Run> experiments[] = {{"table1", exp::run_table1},
                                                     {"sample-efficiency", exp::run_sample_efficiency},
                                                     {"spatial", exp::run_spatial},
                                                     {"can-in-bowl", exp::run_can_in_bowl},
                                                     {"pusht", exp::run_pusht}};
  for (const auto& [name, fn] : experiments)
    if (all || a.which == name)
      exp::run_experiment(w, threads, [&, fn = fn, name = name](const exp::Sweep& s) {
        fn(sub(name), b, s);
      });
  if (w.is_root()) std::printf("results in %s\n", out.string().c_str());
}

Register reg("reproduce", [](CLI::App& app) {
  auto args = std::make_shared<ReproduceArgs>();
  auto* cmd = app.add_subcommand("reproduce", "Reproduce the paper's tables and figures");
  cmd->add_option("experiment", args->which,
                  "table1, sample-efficiency, spatial, can-in-bowl, pusht or all")
      ->required()
      ->check(CLI::IsMember({"table1", "sample-efficiency", "spatial", "can-in-bowl", "pusht", "all"}));
  cmd->add_option("--budget", args->budget, "smoke, quick or paper")
      ->capture_default_str()
      ->check(CLI::IsMember({"smoke", "quick", "paper"}));
  cmd->add_option("--out", args->out, "Output folder (default results/<experiment>-<budget>)");
  cmd->add_option("--methods", args->methods,
                  "Comma-separated methods (default: baseline,symaug,equivreg,equivnet)");
  cmd->add_option("--tasks", args->tasks,
                  "Comma-separated tasks of the experiment (default: all of them; table1: "
                  "box_lift,cabinet_open); cells already computed in --out are reused");
  cmd->add_option("--seeds", args->seeds, "Training seeds per cell (default: the budget's)");
  cmd->add_option("--episodes", args->episodes,
                  "Evaluation rollouts per configuration (default: the budget's)");
  cmd->add_option("--renders", args->renders,
                  "Rendered policy rollouts per configuration of each seed-0 cell (default: the "
                  "budget's 1; 0: none)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--set", args->overrides,
                  "Override a TrainConfig field of every cell, on top of the budget's preset (and "
                  "Push-T's recipe), e.g. --set arch=mlp --set equivnet_arch=emlp "
                  "(repeatable; recorded in config.json and every cell)");
  cmd->add_option("--threads", args->threads,
                  "OpenMP threads per process for training and evaluation (default: the preset's "
                  "2; under mpirun the machine's cores shared by its ranks)");
  cmd->callback([args] { run_reproduce(*args); });
});

}  // namespace
}  // namespace symflow::cli
