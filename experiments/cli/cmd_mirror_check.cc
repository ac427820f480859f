// `symflow mirror-check --task T [--variant V] --seed S [--mode replay|expert]`
//
// Runs the task's scripted expert for one episode in configuration e and, side by side, the
// mirrored episode in g_r (started from the mirror image of e's initial state). In `replay`
// mode (the default) the g_r episode receives the reflected actions rho_A a_t of the e episode;
// in `expert` mode it runs its own expert. Prints the largest deviation max_t |rho_O o_t - o'_t|
// over the episode, at a few horizons, and both success flags. Works for every registered task.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "experiments/cli/command.h"
#include "sims/env.h"

namespace symflow::cli {
namespace {

void run_mirror_check(const std::string& task, const std::string& variant, uint64_t seed,
                      const std::string& mode) {
  if (mode != "replay" && mode != "expert")
    throw std::invalid_argument("mirror-check: --mode must be 'replay' or 'expert', not '" + mode +
                                "'");
  auto e = sims::make_env(task, variant), g = sims::make_env(task, variant);
  auto xe = sims::make_expert(*e), xg = sims::make_expert(*g);
  e->reset(seed, sims::MirrorSide::kE);
  g->reset(seed, sims::MirrorSide::kGr);
  xe->reset(*e, seed);
  xg->reset(*g, seed);
  const eq::SignedPerm ro = e->obs_reflection(), ra = e->act_reflection();
  std::vector<double> oe(e->obs_dim()), og(e->obs_dim()), mo(e->obs_dim());
  std::vector<double> a(e->act_dim()), b(e->act_dim());
  auto deviation = [&] {
    e->observe(oe.data());
    g->observe(og.data());
    ro.apply(oe.data(), mo.data());
    double d = 0;
    int worst = 0;
    for (int i = 0; i < e->obs_dim(); ++i)
      if (std::abs(mo[i] - og[i]) > d) d = std::abs(mo[i] - og[i]), worst = i;
    return std::make_pair(d, worst);
  };
  auto [dev, worst_dim] = deviation();
  std::printf("task %s (%s), seed %llu, mode %s: initial deviation %.3g\n", task.c_str(),
              e->variant().c_str(), static_cast<unsigned long long>(seed), mode.c_str(), dev);
  bool se = false, sg = false, done_e = false, done_g = false;
  int next_report = 10;
  for (int t = 0; t < e->max_steps() && !(done_e && done_g); ++t) {
    xe->act(*e, a.data());
    if (mode == "replay")
      ra.apply(a.data(), b.data());
    else
      xg->act(*g, b.data());
    const sims::StepResult re = e->step(a.data()), rg = g->step(b.data());
    se = se || re.success, sg = sg || rg.success;
    done_e = done_e || re.done, done_g = done_g || rg.done;
    const auto [d, i] = deviation();
    if (d > dev) dev = d, worst_dim = i;
    if (t + 1 == next_report) {
      std::printf("  after %4d steps (%6.2f s): largest deviation %.3g\n", t + 1,
                  (t + 1) * e->control_dt(), dev);
      next_report *= 2;
    }
  }
  std::printf("largest observation deviation over %d steps: %.3g (dimension %s)\n", e->steps(), dev,
              e->obs_names()[worst_dim].c_str());
  std::printf("success: e %s, g_r %s\n", se ? "yes" : "no", sg ? "yes" : "no");
}

Register reg("mirror-check", [](CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "mirror-check", "Run an expert episode in e and its mirror in g_r; print the deviation");
  auto task = std::make_shared<std::string>();
  auto variant = std::make_shared<std::string>();
  auto mode = std::make_shared<std::string>("replay");
  auto seed = std::make_shared<uint64_t>(0);
  cmd->add_option("--task", *task, "task name (pusht, reach, box_lift, cabinet_open, can_in_bowl)")
      ->required();
  cmd->add_option("--variant", *variant, "task variant (default: the task's default)");
  cmd->add_option("--seed", *seed, "episode seed");
  cmd->add_option("--mode", *mode, "replay: g_r gets rho_A a_t; expert: g_r runs its own expert");
  cmd->callback([=] { run_mirror_check(*task, *variant, *seed, *mode); });
});

}  // namespace
}  // namespace symflow::cli
