// Train-step time of each flow-matching method relative to the baseline, at the paper budget's
// network and batch size, on synthetic demonstrations shaped like the bimanual tasks
// (d_obs = 32 with a swap-and-negate reflection, d_act = 20, H = 2, T_p = 16), for the MLP and
// the transformer velocity fields.
//   flowmatch_train_step [--steps N] [--budget smoke|quick|paper] [--threads T] [--only TEXT]
#include <omp.h>
#include <time.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bench/synthetic_demos.h"
#include "flowmatch/trainer.h"

namespace fm = symflow::fm;

namespace {

// CPU time of the whole process (all threads), in seconds.
double process_cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

}  // namespace

int main(int argc, char** argv) {
  int steps = 30, threads = 2;
  std::string budget = "paper";
  std::string only;  // run only the variants whose label contains this (the MLP baseline always)
  for (int i = 1; i + 1 < argc; i += 2) {
    std::string a = argv[i];
    if (a == "--steps") steps = std::atoi(argv[i + 1]);
    if (a == "--budget") budget = argv[i + 1];
    if (a == "--threads") threads = std::atoi(argv[i + 1]);
    if (a == "--only") only = argv[i + 1];
  }
  omp_set_num_threads(threads);
  fm::DemoDataset ds = symflow::bench::synthetic_demos(32, 20, 20, 100);
  std::printf("train step, %s budget, %d threads, %d timed steps (after 3 warm-up steps)\n",
              budget.c_str(), threads, steps);
  std::printf(
      "| method | ms/step | relative to baseline | CPU ms/step | CPU relative to baseline |\n"
      "| --- | --- | --- | --- | --- |\n");
  double base = 0, base_cpu = 0;
  struct Variant {
    fm::Method method;
    const char* arch;
    const char* label;
    const char* net = "mlp";  // TrainConfig::arch
  };
  const Variant variants[] = {
      {fm::Method::kBaseline, "average", "baseline"},
      {fm::Method::kSymAug, "average", "symaug"},
      {fm::Method::kEquivReg, "average", "equivreg"},
      {fm::Method::kEquivNet, "average", "equivnet (average)"},
      {fm::Method::kEquivNet, "emlp", "equivnet (emlp)"},
      // The transformer fields (tf_width, tf_layers, heads at their defaults).
      {fm::Method::kBaseline, "average", "transformer baseline", "transformer"},
      {fm::Method::kEquivNet, "average", "transformer equivnet (average)", "transformer"},
      {fm::Method::kEquivNet, "etransformer", "transformer equivnet (etransformer)", "transformer"},
  };
  for (const Variant& v : variants) {
    const bool mlp_baseline = v.method == fm::Method::kBaseline && std::string(v.net) == "mlp";
    if (!only.empty() && !mlp_baseline && std::string(v.label).find(only) == std::string::npos)
      continue;
    fm::TrainConfig c = fm::TrainConfig::preset(budget);
    c.method = v.method;
    c.equivnet_arch = v.arch;
    c.arch = v.net;
    c.val_fraction = 0;
    c.threads = threads;
    fm::Trainer t(c, ds);
    for (int i = 0; i < 3; ++i) t.step();
    auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = process_cpu_seconds();
    for (int i = 0; i < steps; ++i) t.step();
    double ms =
        1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / steps;
    const double cpu_ms = 1e3 * (process_cpu_seconds() - cpu0) / steps;
    // Relative to the MLP baseline (the first row); on a loaded machine the CPU time (all
    // threads) is the steadier of the two.
    if (v.method == fm::Method::kBaseline && std::string(v.net) == "mlp")
      base = ms, base_cpu = cpu_ms;
    std::printf("| %s | %.2f | %.2f | %.2f | %.2f |\n", v.label, ms, ms / base, cpu_ms,
                cpu_ms / base_cpu);
  }
  return 0;
}
