// The data-parallel train step and its allreduce, at the paper budget's shapes (synthetic
// bimanual-shaped demonstrations, bench/synthetic_demos.h), for the MLP and transformer
// baselines:
//   dist_train_step [--steps N] [--threads T] [--budget B]             one process
//   mpirun -np 2 dist_train_step --threads 1                           2 ranks, each batch split
// Prints one row per field: ranks, threads per rank, parameters, wall ms per step (median of
// the timed steps, rank 0), the allreduce of the step's flat buffer alone (median of 50), and its
// share of the step.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/synthetic_demos.h"
#include "common/mpi.h"
#include "flowmatch/trainer.h"

namespace fm = symflow::fm;
namespace dist = symflow::dist;

namespace {

double now_ms() {
  return 1e3 * std::chrono::duration<double>(
                   std::chrono::steady_clock::now().time_since_epoch())
                   .count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  dist::MpiSession mpi(&argc, &argv);
  dist::Comm& comm = mpi.world();
  int steps = 30, threads = 2;
  std::string budget = "paper";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--steps") steps = std::atoi(argv[i + 1]);
    if (a == "--threads") threads = std::atoi(argv[i + 1]);
    if (a == "--budget") budget = argv[i + 1];
  }
  omp_set_num_threads(threads);
  const fm::DemoDataset ds = symflow::bench::synthetic_demos(32, 20, 20, 100);
  if (comm.is_root()) {
    std::printf("data-parallel train step, %s budget, %d rank(s) x %d thread(s) (%s), %d timed "
                "steps after 3 warm-up steps\n",
                budget.c_str(), comm.size(), threads, comm.name().c_str(), steps);
    std::printf("| field | ranks | threads/rank | parameters | ms/step | allreduce ms | "
                "allreduce share |\n| --- | --- | --- | --- | --- | --- | --- |\n");
  }
  for (const char* arch : {"mlp", "transformer"}) {
    fm::TrainConfig c = fm::TrainConfig::preset(budget);
    c.output = "velocity";  // the workload the figures of docs/distributed.md were measured on
    c.arch = arch;
    c.val_fraction = 0;
    c.threads = threads;
    fm::Trainer t(c, ds, comm);
    for (int i = 0; i < 3; ++i) t.step();
    std::vector<double> step_ms;
    for (int i = 0; i < steps; ++i) {
      comm.barrier();
      const double t0 = now_ms();
      t.step();
      step_ms.push_back(now_ms() - t0);
    }
    // The step's reduction alone: the gradients and the two loss parts.
    const int64_t params = t.model().field->num_parameters();
    std::vector<float> buf(size_t(params) + 2, 1.0f);
    std::vector<double> reduce_ms;
    for (int i = 0; i < 53; ++i) {
      comm.barrier();
      const double t0 = now_ms();
      comm.allreduce_sum(buf.data(), int64_t(buf.size()));
      if (i >= 3) reduce_ms.push_back(now_ms() - t0);
    }
    const double ms = median(step_ms), red = comm.size() > 1 ? median(reduce_ms) : 0.0;
    if (comm.is_root())
      std::printf("| %s | %d | %d | %lld | %.2f | %.3f | %.1f %% |\n", arch, comm.size(), threads,
                  static_cast<long long>(params), ms, red, 100.0 * red / ms);
  }
  return 0;
}
