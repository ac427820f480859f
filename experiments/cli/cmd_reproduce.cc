// `symflow reproduce`: the paper's experiments at a budget (smoke, quick, paper).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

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

// What the positional argument accepts: every experiment's name, then "all".
std::vector<std::string> experiment_choices() {
  std::vector<std::string> out;
  for (const exp::ExperimentInfo& e : exp::experiments()) out.push_back(e.name);
  out.emplace_back("all");
  return out;
}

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
  for (const exp::ExperimentInfo& e : exp::experiments())
    if (a.which == "all" || a.which == e.name)
      for (const std::string& t : e.tasks)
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
  auto sub = [&](const std::string& name) { return all ? out / name : out; };
  // The cells of each experiment are shared over the ranks (one rank: run here).
  dist::Comm& w = world();
  const int threads = a.threads > 0 ? a.threads : default_threads(0);
  for (const exp::ExperimentInfo& e : exp::experiments())
    if (all || a.which == e.name)
      exp::run_experiment(w, threads,
                          [&](const exp::Sweep& s) { e.run(sub(e.name), b, s); });
  if (w.is_root()) std::printf("results in %s\n", out.string().c_str());
}

Register reg("reproduce", [](CLI::App& app) {
  auto args = std::make_shared<ReproduceArgs>();
  auto* cmd = app.add_subcommand("reproduce", "Reproduce the paper's tables and figures");
  const std::vector<std::string> choices = experiment_choices();
  std::string names;
  for (size_t i = 0; i < choices.size(); ++i)
    names += (i == 0 ? "" : i + 1 == choices.size() ? " or " : ", ") + choices[i];
  cmd->add_option("experiment", args->which, names)->required()->check(CLI::IsMember(choices));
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
