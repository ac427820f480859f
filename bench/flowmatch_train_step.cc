// Train-step time of each flow-matching method relative to the baseline, at the paper budget's
// network and batch size, on synthetic demonstrations shaped like the bimanual tasks
// (d_obs = 32 with a swap-and-negate reflection, d_act = 20, H = 2, T_p = 16).
//   flowmatch_train_step [--steps N] [--budget smoke|quick|paper] [--threads T]
#include <omp.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>

#include "flowmatch/trainer.h"

namespace fm = symflow::fm;

namespace {

// Left/right blocks of `half` dimensions swapped; the first entry of each block negated.
symflow::eq::SignedPerm swap_halves(int n) {
  symflow::eq::SignedPerm p = symflow::eq::SignedPerm::identity(n);
  const int h = n / 2;
  for (int i = 0; i < n; ++i) {
    p.perm[i] = i < h ? i + h : i - h;
    p.sign[i] = (i % h == 0) ? -1 : 1;
  }
  return p;
}

fm::DemoDataset synthetic(int d_obs, int d_act, int episodes, int length) {
  fm::DemoDataset ds;
  ds.task = "synthetic";
  ds.variant = "default";
  for (int i = 0; i < d_obs; ++i) ds.obs_names.push_back("o" + std::to_string(i));
  for (int i = 0; i < d_act; ++i) ds.act_names.push_back("a" + std::to_string(i));
  ds.obs_reflection = swap_halves(d_obs);
  ds.act_reflection = swap_halves(d_act);
  std::mt19937_64 rng(0);
  std::normal_distribution<float> g(0, 1);
  for (int e = 0; e < episodes; ++e) {
    fm::Episode ep;
    ep.length = length;
    ep.success = true;
    for (int t = 0; t < length * d_obs; ++t) ep.obs.push_back(g(rng));
    for (int t = 0; t < length * d_act; ++t) ep.actions.push_back(g(rng));
    ds.episodes.push_back(ep);
  }
  return ds;
}

}  // namespace

int main(int argc, char** argv) {
  int steps = 30, threads = 2;
  std::string budget = "paper";
  for (int i = 1; i + 1 < argc; i += 2) {
    std::string a = argv[i];
    if (a == "--steps") steps = std::atoi(argv[i + 1]);
    if (a == "--budget") budget = argv[i + 1];
    if (a == "--threads") threads = std::atoi(argv[i + 1]);
  }
  omp_set_num_threads(threads);
  fm::DemoDataset ds = synthetic(32, 20, 20, 100);
  std::printf("train step, %s budget, %d threads, %d timed steps (after 3 warm-up steps)\n",
              budget.c_str(), threads, steps);
  std::printf("| method | ms/step | relative to baseline |\n| --- | --- | --- |\n");
  double base = 0;
  struct Variant {
    fm::Method method;
    const char* arch;
    const char* label;
  };
  const Variant variants[] = {
      {fm::Method::kBaseline, "average", "baseline"},
      {fm::Method::kSymAug, "average", "symaug"},
      {fm::Method::kEquivReg, "average", "equivreg"},
      {fm::Method::kEquivNet, "average", "equivnet (average)"},
#ifdef SYMFLOW_FM_HAVE_EMLP
      {fm::Method::kEquivNet, "emlp", "equivnet (emlp)"},
#endif
  };
  for (const Variant& v : variants) {
    fm::TrainConfig c = fm::TrainConfig::preset(budget);
    c.method = v.method;
    c.equivnet_arch = v.arch;
    c.val_fraction = 0;
    c.threads = threads;
    fm::Trainer t(c, ds);
    for (int i = 0; i < 3; ++i) t.step();
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < steps; ++i) t.step();
    double ms =
        1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / steps;
    if (v.method == fm::Method::kBaseline) base = ms;
    std::printf("| %s | %.2f | %.2f |\n", v.label, ms, ms / base);
  }
  return 0;
}
