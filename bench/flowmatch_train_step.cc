// Train-step time of each flow-matching method relative to the baseline, at the paper budget's
// network and batch size, on synthetic demonstrations shaped like the bimanual tasks
// (d_obs = 32 with a swap-and-negate reflection, d_act = 20, H = 2, T_p = 16), for the MLP and
// the transformer velocity fields.
//   flowmatch_train_step [--steps N] [--rounds R] [--budget smoke|quick|paper] [--threads T]
//                        [--only TEXT] [--alone] [--gemm]
// Every variant's trainer is built and warmed up first; then R rounds each time N steps of every
// variant in turn, so a drift of the machine's speed hits all of them alike. Printed per variant:
// the median over rounds of its ms per step (wall and CPU, all threads) and the median over
// rounds of its ratio to the baseline of its round: the MLP baseline for the MLP variants, the
// transformer baseline for the transformer ones (and, for those, to the MLP baseline too).
// --alone: only the --only variants, without their baselines (for profiling one variant; the
// ratio columns are then not meaningful).
// --gemm: then the GEMM floor of each variant (bench/gemm_replay.h): one step's float GEMMs
// recorded, their GFLOP, and the same calls replayed alone, on distinct buffers and on shared
// ones, against the step's own median time; and the machine's GEMM rate on one large square
// product, for scale.
#include <omp.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "bench/gemm_replay.h"
#include "bench/synthetic_demos.h"
#include "common/openmp_wait.h"
#include "common/rng.h"
#include "flowmatch/policy.h"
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
  symflow::default_openmp_wait(argv);  // the symflow program's policy (common/openmp_wait.h)
  int steps = 30, threads = 2, rounds = 5;
  std::string budget = "paper";
  std::string only;  // run only the variants whose label contains this (and their baselines)
  bool alone = false, gemm_floor = false;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--alone") alone = true;
    if (std::string(argv[i]) == "--gemm") gemm_floor = true;
  }
  for (int i = 1; i + 1 < argc; i += 2) {
    std::string a = argv[i];
    if (a == "--alone" || a == "--gemm") {
      --i;
      continue;
    }
    if (a == "--steps") steps = std::atoi(argv[i + 1]);
    if (a == "--rounds") rounds = std::atoi(argv[i + 1]);
    if (a == "--budget") budget = argv[i + 1];
    if (a == "--threads") threads = std::atoi(argv[i + 1]);
    if (a == "--only") only = argv[i + 1];
  }
  if (steps < 1 || rounds < 1 || threads < 1) {
    std::fprintf(stderr, "flowmatch_train_step: --steps, --rounds and --threads must be >= 1\n");
    return 2;
  }
  omp_set_num_threads(threads);
  fm::DemoDataset ds = symflow::bench::synthetic_demos(32, 20, 20, 100);
  struct Variant {
    fm::Method method;
    const char* arch;
    const char* label;
    const char* net = "mlp";  // TrainConfig::arch
  };
  const Variant all[] = {
      {fm::Method::kBaseline, "average", "baseline"},
      {fm::Method::kSymAug, "average", "symaug"},
      {fm::Method::kEquivReg, "average", "equivreg"},
      {fm::Method::kEquivNet, "average", "equivnet (average)"},
      {fm::Method::kEquivNet, "emlp", "equivnet (emlp)"},
      // The transformer fields (tf_width, tf_layers, heads at their defaults).
      {fm::Method::kBaseline, "average", "transformer baseline", "transformer"},
      {fm::Method::kSymAug, "average", "transformer symaug", "transformer"},
      {fm::Method::kEquivReg, "average", "transformer equivreg", "transformer"},
      {fm::Method::kEquivNet, "average", "transformer equivnet (average)", "transformer"},
      {fm::Method::kEquivNet, "etransformer", "transformer equivnet (etransformer)", "transformer"},
  };
  auto is_transformer = [](const Variant& v) { return std::string(v.net) == "transformer"; };
  // The variants asked for, with the baselines they are compared with: the MLP baseline always,
  // the transformer baseline when a transformer variant is measured.
  std::vector<const Variant*> chosen{&all[0]};
  bool any_tf = false;
  for (const Variant& v : all) {
    if (&v == &all[0] || (!only.empty() && std::string(v.label).find(only) == std::string::npos))
      continue;
    chosen.push_back(&v);
    any_tf = any_tf || is_transformer(v);
  }
  const Variant* tf_baseline = &all[5];
  if (any_tf && std::find(chosen.begin(), chosen.end(), tf_baseline) == chosen.end())
    chosen.insert(chosen.begin() + 1, tf_baseline);
  if (alone && !only.empty()) {
    std::vector<const Variant*> asked;
    for (const Variant* v : chosen)
      if (std::string(v->label).find(only) != std::string::npos) asked.push_back(v);
    chosen = asked;
  }
  std::vector<std::unique_ptr<fm::Trainer>> trainers;
  for (const Variant* v : chosen) {
    fm::TrainConfig c = fm::TrainConfig::preset(budget);
    c.output = "velocity";  // the workload the figures of docs/benchmarks.md were measured on
    c.method = v->method;
    c.equivnet_arch = v->arch;
    c.arch = v->net;
    c.val_fraction = 0;
    c.threads = threads;
    trainers.push_back(std::make_unique<fm::Trainer>(c, ds));
    for (int i = 0; i < 3; ++i) trainers.back()->step();
  }
  const size_t n = chosen.size();
  std::vector<std::vector<double>> ms(n), cpu(n);
  for (int r = 0; r < rounds; ++r)
    for (size_t k = 0; k < n; ++k) {
      auto t0 = std::chrono::steady_clock::now();
      const double cpu0 = process_cpu_seconds();
      for (int i = 0; i < steps; ++i) trainers[k]->step();
      ms[k].push_back(1e3 *
                      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() /
                      steps);
      cpu[k].push_back(1e3 * (process_cpu_seconds() - cpu0) / steps);
    }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const size_t h = v.size() / 2;
    return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
  };
  // Per-round ratios of variant k to variant b.
  auto ratio = [&](const std::vector<std::vector<double>>& t, size_t k, size_t b) {
    std::vector<double> q;
    for (int r = 0; r < rounds; ++r) q.push_back(t[k][r] / t[b][r]);
    return median(q);
  };
  size_t mlp_base = 0, tf_base = 0;
  for (size_t k = 0; k < n; ++k)
    if (chosen[k]->method == fm::Method::kBaseline)
      (is_transformer(*chosen[k]) ? tf_base : mlp_base) = k;
  std::printf(
      "train step, %s budget, %d threads, %d rounds of %d timed steps per variant (after 3 "
      "warm-up steps), medians over the rounds\n",
      budget.c_str(), threads, rounds, steps);
  std::printf(
      "| method | ms/step | relative to its baseline | relative to the MLP baseline | CPU ms/step "
      "| CPU relative to its baseline |\n"
      "| --- | --- | --- | --- | --- | --- |\n");
  for (size_t k = 0; k < n; ++k) {
    const size_t b = is_transformer(*chosen[k]) ? tf_base : mlp_base;
    std::printf("| %s | %.2f | %.2f | %.2f | %.2f | %.2f |\n", chosen[k]->label, median(ms[k]),
                ratio(ms, k, b), ratio(ms, k, mlp_base), median(cpu[k]), ratio(cpu, k, b));
  }
  // Batch-1 sampling, what a robot runs at control rate: Policy::sample of one chunk (10 Euler
  // steps, the preset's integrator) from a fixed observation history and noise, median of 5
  // rounds of 40 samples after 5 untimed ones.
  std::printf(
      "\nbatch-1 sample (%d %s steps), %d threads, median of 5 rounds of 40 samples\n"
      "| method | ms/sample | relative to its baseline |\n| --- | --- | --- |\n",
      trainers[0]->model().config.integration_steps,
      fm::integrator_name(trainers[0]->model().config.integrator), threads);
  std::vector<double> sample_ms(n);
  for (size_t k = 0; k < n; ++k) {
    fm::Policy policy(trainers[k]->ema_model());
    const fm::PolicyModel& m = policy.model();
    std::vector<float> hist(size_t(m.obs_size()), 0.25f), a0(size_t(m.chunk_size())),
        chunk(size_t(m.chunk_size()));
    symflow::Rng rng(7);
    for (float& v : a0) v = float(symflow::standard_normal(rng));
    for (int i = 0; i < 5; ++i) policy.sample(hist.data(), a0.data(), chunk.data(), 1);
    std::vector<double> per;
    for (int r = 0; r < 5; ++r) {
      auto t0 = std::chrono::steady_clock::now();
      for (int i = 0; i < 40; ++i) policy.sample(hist.data(), a0.data(), chunk.data(), 1);
      per.push_back(1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
                              .count() / 40);
    }
    sample_ms[k] = median(per);
  }
  for (size_t k = 0; k < n; ++k) {
    const size_t b = is_transformer(*chosen[k]) ? tf_base : mlp_base;
    std::printf("| %s | %.3f | %.2f |\n", chosen[k]->label, sample_ms[k],
                sample_ms[k] / sample_ms[b]);
  }
  if (!gemm_floor) return 0;

  // The machine's rate on a large square product, for scale.
  {
    const int64_t s = 1024;
    std::vector<symflow::ad::GemmShape> sq(
        1, symflow::ad::GemmShape{false, false, s, s, s, s, s, s, false, false});
    symflow::bench::GemmReplay r(sq, true);
    const double t = r.median_ms(9);
    std::printf("\nsgemm %lld x %lld x %lld alone: %.2f ms, %.1f GFLOP/s\n", (long long)s,
                (long long)s, (long long)s, t, sq[0].flops() / (t * 1e6));
  }
  std::printf(
      "\nGEMM floor: one step's float GEMMs replayed alone, median of 9 passes\n"
      "| method | GEMM calls (in parallel regions) | GFLOP/step | replay ms, distinct buffers "
      "| replay ms, shared buffers | step ms | replay (distinct) / step | GFLOP/s in the replay "
      "| GFLOP/s in the step |\n"
      "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
  for (size_t k = 0; k < n; ++k) {
    const auto calls = symflow::bench::record_gemms([&] { trainers[k]->step(); });
    const double gflop = symflow::bench::total_flops(calls) * 1e-9;
    double dist_ms, shared_ms;
    {
      symflow::bench::GemmReplay r(calls, true);
      dist_ms = r.median_ms(9);
    }
    {
      symflow::bench::GemmReplay r(calls, false);
      shared_ms = r.median_ms(9);
    }
    const double step_ms = median(ms[k]);
    std::printf("| %s | %zu (%d) | %.3f | %.2f | %.2f | %.2f | %.2f | %.1f | %.1f |\n",
                chosen[k]->label, calls.size(), symflow::bench::in_parallel(calls), gflop,
                dist_ms, shared_ms, step_ms, dist_ms / step_ms, gflop / dist_ms * 1e3,
                gflop / step_ms * 1e3);
  }
  return 0;
}
