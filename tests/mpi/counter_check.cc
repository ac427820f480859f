// dist::WorkCounter under mpirun -np 2 (run by mpi_test, MpiCounter.*): exits 0 and prints
// "work counter ok" if
//  1. rank 1 takes 100 values while rank 0 computes without calling MPI (the counter must not
//     wait for its owner: the sweep's rank 0 trains for minutes between two requests), and gets
//     0..99;
//  2. both ranks then take 500 values each at once, and every value 0..1099 was taken exactly
//     once over the two phases.
// Rank 1 tells rank 0 that phase 1 is done through the file argv[1] (no MPI); rank 0 gives up
// after 30 s.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "common/mpi.h"

namespace fs = std::filesystem;
using symflow::dist::Comm;

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: mpirun -np 2 %s <flag file>\n", argv[0]);
    return 2;
  }
  symflow::dist::MpiSession session(&argc, &argv);
  Comm& comm = session.world();
  if (comm.size() != 2) {
    std::fprintf(stderr, "needs exactly 2 ranks, got %d\n", comm.size());
    return 2;
  }
  const fs::path flag = argv[1];
  if (comm.rank() == 0) fs::remove(flag);
  comm.barrier();
  double failures = 0;
  {
    auto counter = comm.make_counter();
    std::vector<int64_t> got;
    if (comm.rank() == 1) {
      for (int i = 0; i < 100; ++i) got.push_back(counter->next());
      for (int i = 0; i < 100; ++i)
        if (got[size_t(i)] != i) {
          std::fprintf(stderr, "rank 1 alone: value %d was %lld\n", i, (long long)got[size_t(i)]);
          ++failures;
          break;
        }
      const fs::path tmp = flag.string() + ".tmp";
      std::ofstream(tmp) << "done\n";
      fs::rename(tmp, flag);
    } else {
      const auto t0 = std::chrono::steady_clock::now();
      volatile double busy = 0;  // computing, no MPI call
      while (!fs::exists(flag)) {
        for (int i = 0; i < 100000; ++i) busy = busy + 1e-9 * i;
        if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(30)) {
          std::fprintf(stderr, "rank 1 could not take values while rank 0 computed (30 s)\n");
          ++failures;
          break;
        }
      }
    }
    comm.barrier();
    for (int i = 0; i < 500; ++i) got.push_back(counter->next());
    std::vector<double> seen(1100, 0.0);
    for (int64_t v : got)
      if (v >= 0 && v < 1100) seen[size_t(v)] += 1;
    comm.allreduce_sum(seen.data(), int64_t(seen.size()));
    for (size_t v = 0; v < seen.size(); ++v)
      if (seen[v] != 1) {
        std::fprintf(stderr, "value %zu was taken %g times\n", v, seen[v]);
        ++failures;
        break;
      }
  }
  comm.allreduce_sum(&failures, 1);
  if (comm.rank() == 0 && failures == 0) std::printf("work counter ok\n");
  return failures == 0 ? 0 : 1;
}
