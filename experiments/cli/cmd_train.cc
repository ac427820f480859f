// `symflow train`: train a flow-matching policy on a demonstration file.
// Built only when flowmatch has its learning core (autodiff and nn present).
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "experiments/cli/command.h"
#include "flowmatch/dataset.h"
#include "flowmatch/trainer.h"

namespace {

struct TrainArgs {
  std::string data, method = "baseline", out, budget = "paper";
  uint64_t seed = 0;
  bool seed_set = false;
  std::vector<std::string> overrides;  // key=value
  bool no_resume = false, quiet = false;
};

symflow::cli::Register reg("train", [](CLI::App& app) {
  auto args = std::make_shared<TrainArgs>();
  auto* cmd = app.add_subcommand("train", "Train a flow-matching policy (writes a run folder)");
  cmd->add_option("--data", args->data, "Demonstrations (HDF5, from symflow collect)")->required();
  cmd->add_option("--method", args->method, "baseline, symaug, equivreg or equivnet")
      ->check(CLI::IsMember({"baseline", "symaug", "equivreg", "equivnet"}));
  cmd->add_option("--out", args->out, "Run folder (config.json, checkpoint, metrics.jsonl)")
      ->required();
  cmd->add_option("--budget", args->budget, "smoke, quick or paper")
      ->check(CLI::IsMember({"smoke", "quick", "paper"}));
  cmd->add_option("--seed", args->seed, "Training seed")->each([args](const std::string&) {
    args->seed_set = true;
  });
  cmd->add_option("--set", args->overrides,
                  "Override a TrainConfig field, e.g. --set steps=500 --set lr=3e-4 (repeatable)");
  cmd->add_flag("--no-resume", args->no_resume, "Start over even if the folder has a checkpoint");
  cmd->add_flag("--quiet", args->quiet, "No progress output");
  cmd->callback([args] {
    namespace fm = symflow::fm;
    // The preset `symflow reproduce` trains for this data's task at this budget (the file is
    // read once, here, and handed to train()).
    const fm::DemoDataset demos = fm::load_dataset(args->data);
    const nlohmann::json overrides = symflow::cli::parse_overrides(args->overrides);
    fm::TrainConfig c = fm::TrainConfig::preset(args->budget, demos.task, fm::arch_of(overrides));
    c.method = fm::parse_method(args->method);
    // Under mpirun: each batch is shared over the ranks, each rank on its share of the cores
    // (--set threads=N overrides).
    symflow::dist::Comm& w = symflow::cli::world();
    c.threads = symflow::cli::default_threads(c.threads);
    if (args->seed_set) c.seed = args->seed;
    c = fm::train_config_from_json(overrides, c);
    c.validate();
    fm::TrainOptions opt;
    opt.comm = &w;
    opt.resume = !args->no_resume;
    opt.progress = !args->quiet;
    // A run folder this call creates is removed again if training fails before its first
    // checkpoint (bad data, divergence at step 3, ...): no half-made run is left behind. A
    // folder that existed, or holds a checkpoint to resume from, is kept.
    namespace fs = std::filesystem;
    const bool existed = fs::exists(args->out);
    if (w.size() > 1) w.barrier();  // rank 0 may create it below: every rank looks first
    fm::TrainResult r;
    try {
      r = fm::train(c, demos, args->out, opt);
    } catch (...) {
      std::error_code ec;
      if (w.is_root() && !existed &&
          !fs::exists(fs::path(args->out) / "checkpoint.safetensors", ec))
        fs::remove_all(args->out, ec);
      throw;
    }
    if (!w.is_root()) return;
    std::printf("trained %s (%s budget): %lld steps in %.1f s (%.1f steps/s), loss %.5f",
                args->method.c_str(), args->budget.c_str(), static_cast<long long>(r.steps),
                r.seconds, r.steps_per_second, r.final_loss);
    if (w.size() > 1)
      std::printf(" (data-parallel over %d ranks, %d thread%s each, %s)", w.size(), c.threads,
                  c.threads == 1 ? "" : "s", w.name().c_str());
    if (r.val_loss >= 0) std::printf(", validation loss %.5f", r.val_loss);
    std::printf("\nrun folder: %s\n", r.run_dir.c_str());
  });
});

}  // namespace

