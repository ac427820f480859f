// The GEMM floor of a workload: record the float GEMMs of one call of it
// (ad::set_gemm_recorder), then replay exactly those calls, in order, on buffers of their own, and
// time them alone. What a step costs beyond its replay is everything that is not a GEMM plus
// what the step's other work does to the GEMMs (cold caches, threads handed over).
//
//   std::vector<ad::GemmShape> calls = bench::record_gemms([&] { trainer.step(); });
//   bench::GemmReplay replay(calls, /*distinct=*/true);
//   double ms = replay.median_ms(5);          // one pass over all the calls
//   double gflop = bench::total_flops(calls) * 1e-9;
//
// distinct = true gives every call its own A, B and C (as the step's tensors are: nothing is
// shared between layers but the weights, and caches are as cold as the buffers are many);
// false lets all calls share one set of the largest buffers (warm caches: a lower bound).
// Calls recorded inside a parallel region (the two Fourier blocks of c2_linear, one a thread)
// are replayed one after the other from the calling thread, each with the team the library
// gives it there, so their replay is not their cost inside the step; in_parallel() counts them.
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>
#include <vector>

#include "autodiff/gemm.h"

namespace symflow::bench {

template <class F>
std::vector<ad::GemmShape> record_gemms(F&& work) {
  std::vector<ad::GemmShape> calls;
  ad::set_gemm_recorder(&calls);
  work();
  ad::set_gemm_recorder(nullptr);
  return calls;
}

inline double total_flops(const std::vector<ad::GemmShape>& calls) {
  double f = 0;
  for (const auto& c : calls) f += c.flops();
  return f;
}

inline int in_parallel(const std::vector<ad::GemmShape>& calls) {
  int n = 0;
  for (const auto& c : calls) n += c.in_parallel ? 1 : 0;
  return n;
}

class GemmReplay {
 public:
  GemmReplay(std::vector<ad::GemmShape> calls, bool distinct) : calls_(std::move(calls)) {
    // The stored sizes (elements) of op(A), op(B) and C, as gemm's row-major convention has them.
    for (const auto& c : calls_) {
      sizes_.push_back({(c.trans_a ? c.K : c.M) * c.lda, (c.trans_b ? c.N : c.K) * c.ldb,
                        c.M * c.ldc});
    }
    const size_t nbuf = distinct ? calls_.size() : 1;
    for (size_t b = 0; b < nbuf; ++b) {
      Sizes need{0, 0, 0};
      for (size_t k = 0; k < calls_.size(); ++k)
        if (!distinct || k == b)
          for (int m = 0; m < 3; ++m) need[m] = std::max(need[m], sizes_[k][m]);
      // Small values, no denormals, bounded under repeated accumulation.
      bufs_.push_back({std::vector<float>(size_t(need[0]), 0.01f),
                       std::vector<float>(size_t(need[1]), 0.01f),
                       std::vector<float>(size_t(need[2]), 0.f)});
    }
  }

  // One pass over every call, in the recorded order.
  void run() {
    for (size_t k = 0; k < calls_.size(); ++k) {
      const auto& c = calls_[k];
      Buffers& b = bufs_[bufs_.size() == 1 ? 0 : k];
      ad::gemm<float>(c.trans_a, c.trans_b, c.M, c.N, c.K, 1.f, b.a.data(), c.lda, b.b.data(),
                      c.ldb, c.accumulate ? 1.f : 0.f, b.c.data(), c.ldc);
    }
  }

  // Median wall time of one pass over `reps` passes, after one untimed pass (oneDNN's JIT).
  double median_ms(int reps) {
    run();
    std::vector<double> t;
    for (int r = 0; r < reps; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      run();
      t.push_back(1e3 *
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(t.begin(), t.end());
    return t[t.size() / 2];
  }

 private:
  using Sizes = std::array<int64_t, 3>;
  struct Buffers {
    std::vector<float> a, b, c;
  };
  std::vector<ad::GemmShape> calls_;
  std::vector<Sizes> sizes_;
  std::vector<Buffers> bufs_;
};

}  // namespace symflow::bench
