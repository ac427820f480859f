// The helper thread of batch-1 inference (autodiff/helper_thread.h) and what runs on it: the
// halves of small products (autodiff/gemm.h) and the heads of a small attention. Every test
// forces the helper's path (set_helper_wait) so it is taken whatever the machine's load, and
// compares with the path that runs both parts on the calling thread.
#include "autodiff/helper_thread.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <atomic>
#include <cstring>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "autodiff/gemm.h"
#include "autodiff/gradcheck.h"
#include "autodiff/ops.h"

namespace symflow::ad {
namespace {

// Sets the OpenMP thread count and the helper's forced wait for one test; restores both.
struct Setting {
  int before = omp_get_max_threads();
  Setting(int threads, bool wait) {
    omp_set_num_threads(threads);
    set_helper_wait(wait);
  }
  ~Setting() {
    set_helper_wait(false);
    omp_set_num_threads(before);
  }
};

TEST(HelperThread, RunsPartOneOnAnotherThreadWithOneOpenMPThreadEach) {
  Setting s(2, /*wait=*/true);
  std::thread::id ids[2];
  int threads[2] = {0, 0};
  auto parts = [&](int p) {
    ids[p] = std::this_thread::get_id();
    threads[p] = omp_get_max_threads();
  };
  const HelperStats before = helper_stats();
  EXPECT_TRUE(run_in_two(PartsRef(parts)));
  EXPECT_EQ(ids[0], std::this_thread::get_id());
  EXPECT_NE(ids[1], std::this_thread::get_id());
  EXPECT_EQ(threads[0], 1);
  EXPECT_EQ(threads[1], 1);
  EXPECT_EQ(omp_get_max_threads(), 2) << "the caller's thread count is restored";
  const HelperStats after = helper_stats();
  EXPECT_EQ(after.calls - before.calls, 1);
  EXPECT_EQ(after.on_helper - before.on_helper, 1);
}

TEST(HelperThread, RunsBothPartsHereWithOneThreadOrInsideAParallelRegion) {
  {
    Setting s(1, /*wait=*/true);
    std::thread::id ids[2];
    auto parts = [&](int p) { ids[p] = std::this_thread::get_id(); };
    EXPECT_FALSE(run_in_two(PartsRef(parts)));
    EXPECT_EQ(ids[0], std::this_thread::get_id());
    EXPECT_EQ(ids[1], std::this_thread::get_id());
  }
  Setting s(2, /*wait=*/true);
  std::atomic<int> on_helper{0}, ran{0};
#pragma omp parallel num_threads(2)
  {
    const std::thread::id me = std::this_thread::get_id();
    bool other = false;
    auto parts = [&](int) {
      other = other || std::this_thread::get_id() != me;
      ran.fetch_add(1);
    };
    if (run_in_two(PartsRef(parts)) || other) on_helper.fetch_add(1);
  }
  EXPECT_EQ(on_helper.load(), 0);
  EXPECT_EQ(ran.load(), 2 * 2);
}

TEST(HelperThread, RethrowsAPartsExceptionAfterBothEndedAndKeepsWorking) {
  Setting s(2, /*wait=*/true);
  for (int thrower = 0; thrower < 2; ++thrower) {
    std::atomic<int> ran{0};
    auto parts = [&](int p) {
      ran.fetch_add(1);
      if (p == thrower) throw std::runtime_error("part " + std::to_string(p));
    };
    try {
      run_in_two(PartsRef(parts));
      ADD_FAILURE() << "no exception from part " << thrower;
    } catch (const std::runtime_error& e) {
      EXPECT_EQ(std::string(e.what()), "part " + std::to_string(thrower));
    }
    EXPECT_EQ(ran.load(), 2) << "both parts ran";
  }
  int ran[2] = {0, 0};
  auto parts = [&](int p) { ++ran[p]; };
  EXPECT_TRUE(run_in_two(PartsRef(parts)));
  EXPECT_EQ(ran[0] + ran[1], 2);
}

TEST(HelperThread, ConcurrentCallersEachRunBothPartsOnce) {
  Setting s(2, /*wait=*/false);
  constexpr int kCalls = 2000;
  std::vector<int> count[2];
  auto caller = [&](int who) {
    omp_set_num_threads(2);  // a new thread's own setting
    count[who].assign(2 * kCalls, 0);
    for (int c = 0; c < kCalls; ++c) {
      auto parts = [&](int p) { ++count[who][2 * c + p]; };
      run_in_two(PartsRef(parts));
    }
  };
  std::thread a(caller, 0), b(caller, 1);
  a.join();
  b.join();
  for (int who = 0; who < 2; ++who)
    for (int e = 0; e < 2 * kCalls; ++e) ASSERT_EQ(count[who][e], 1) << who << " " << e;
}

struct GemmCase {
  int64_t M, N, K;
  bool trans_a, trans_b;
};

// C = 0.5 op(A) op(B) + 2 C by ad::gemm<float>.
std::vector<float> run_gemm(const GemmCase& c, const std::vector<float>& A,
                            const std::vector<float>& B, std::vector<float> C,
                            GemmEpilogue epi = {}) {
  const int64_t lda = c.trans_a ? c.M : c.K, ldb = c.trans_b ? c.K : c.N;
  gemm<float>(c.trans_a, c.trans_b, c.M, c.N, c.K, 0.5f, A.data(), lda, B.data(), ldb, 2.f,
              C.data(), c.N, epi);
  return C;
}

std::vector<float> random_floats(int64_t n, uint64_t seed) {
  Tensor<double> t({n});
  randomize(t, seed);
  std::vector<float> v(static_cast<size_t>(n));
  for (int64_t e = 0; e < n; ++e) v[size_t(e)] = float(t[e]);
  return v;
}

// The small products that are split (row and column halves, every transpose) give the same bits
// on one thread, on two with the helper, and on two without it, and match the double product.
TEST(HelperThread, SplitProductsGiveTheSameBitsOnEitherPath) {
  const GemmCase cases[] = {
      {19, 128, 512, false, true},  // rows: the transformer's FFN down-projection at batch 1
      {19, 512, 128, false, true},  // columns (N >= 256)
      {19, 128, 128, true, false},  // rows, A transposed
      {1, 512, 512, false, true},   // columns: a batch-1 MLP layer
      {1, 37, 2000, false, false},  // columns, an odd width
      {3, 333, 96, true, true}};    // columns, both transposed
  for (const GemmCase& c : cases) {
    const std::string what = std::to_string(c.M) + "x" + std::to_string(c.N) + "x" +
                             std::to_string(c.K) + (c.trans_a ? " At" : "") +
                             (c.trans_b ? " Bt" : "");
    ASSERT_LT(c.M * c.N * c.K, kSerialGemmWork) << what;
    const std::vector<float> A = random_floats(c.M * c.K, 1), B = random_floats(c.N * c.K, 2),
                             C0 = random_floats(c.M * c.N, 3);
    std::vector<float> one, helper, here;
    {
      Setting s(1, false);
      one = run_gemm(c, A, B, C0);
    }
    HelperStats before;
    {
      Setting s(2, true);
      before = helper_stats();
      helper = run_gemm(c, A, B, C0);
      EXPECT_EQ(helper_stats().on_helper - before.on_helper, 1) << what << ": split on the helper";
    }
    {
      Setting s(2, false);
      set_helper_wait(false);
      here = run_gemm(c, A, B, C0);
    }
    EXPECT_EQ(std::memcmp(one.data(), helper.data(), one.size() * sizeof(float)), 0) << what;
    EXPECT_EQ(std::memcmp(one.data(), here.data(), one.size() * sizeof(float)), 0) << what;
    double err = 0, scale = 1e-3;
    for (int64_t i = 0; i < c.M; ++i)
      for (int64_t j = 0; j < c.N; ++j) {
        double s = 0;
        for (int64_t p = 0; p < c.K; ++p)
          s += double(c.trans_a ? A[p * c.M + i] : A[i * c.K + p]) *
               double(c.trans_b ? B[j * c.K + p] : B[p * c.N + j]);
        const double ref = 0.5 * s + 2.0 * double(C0[i * c.N + j]);
        scale = std::max(scale, std::abs(ref));
        err = std::max(err, std::abs(ref - double(one[i * c.N + j])));
      }
    EXPECT_LT(err / scale, 1e-5) << what;
  }
}

// The epilogue covers every element exactly once, on the thread that computed its block, and
// is told not to fork on a half.
TEST(HelperThread, GemmEpilogueFinishesEveryBlockOnceWhereItWasComputed) {
  const GemmCase cases[] = {{19, 128, 512, false, true},   // two row halves
                            {1, 512, 512, false, true},    // two column halves
                            {8, 16, 8, false, false},      // small: whole
                            {256, 256, 64, false, true}};  // large: whole, OpenMP
  for (const GemmCase& c : cases) {
    const std::string what = std::to_string(c.M) + "x" + std::to_string(c.N);
    Setting s(2, true);
    const std::vector<float> A = random_floats(c.M * c.K, 4), B = random_floats(c.N * c.K, 5);
    std::vector<float> C(size_t(c.M * c.N), 0.f);
    std::vector<int> seen(C.size(), 0);
    std::atomic<int> calls{0}, forks{0};
    std::vector<float> at_epilogue(C.size());
    float* Cp = nullptr;
    auto epi = [&](int64_t i0, int64_t i1, int64_t j0, int64_t j1, bool may_fork) {
      calls.fetch_add(1);
      if (may_fork) forks.fetch_add(1);
      for (int64_t i = i0; i < i1; ++i)
        for (int64_t j = j0; j < j1; ++j) {
          ++seen[size_t(i * c.N + j)];
          at_epilogue[size_t(i * c.N + j)] = Cp[i * c.N + j];  // already computed here
          Cp[i * c.N + j] += 1.f;
        }
    };
    const int64_t lda = c.trans_a ? c.M : c.K, ldb = c.trans_b ? c.K : c.N;
    Cp = C.data();
    gemm<float>(c.trans_a, c.trans_b, c.M, c.N, c.K, 1.f, A.data(), lda, B.data(), ldb, 0.f,
                C.data(), c.N, GemmEpilogue(epi));
    std::vector<float> plain(C.size(), 0.f);
    gemm<float>(c.trans_a, c.trans_b, c.M, c.N, c.K, 1.f, A.data(), lda, B.data(), ldb, 0.f,
                plain.data(), c.N);
    const bool split = c.M * c.N * c.K >= kSplitGemmMinWork && c.M * c.N * c.K < kSerialGemmWork;
    EXPECT_EQ(calls.load(), split ? 2 : 1) << what;
    EXPECT_EQ(forks.load(), split ? 0 : 1) << what;
    for (size_t e = 0; e < C.size(); ++e) {
      ASSERT_EQ(seen[e], 1) << what << " element " << e;
      ASSERT_EQ(at_epilogue[e], plain[e]) << what << " element " << e;
      ASSERT_EQ(C[e], plain[e] + 1.f) << what << " element " << e;
    }
  }
}

// A batch-1 transformer's attention (4 heads, 19 tokens) shares its heads with the helper: the
// same bits as on one thread. A linear layer's epilogue on halves: the same bits too.
TEST(HelperThread, BatchOneAttentionAndLinearGiveTheSameBitsOnEitherPath) {
  auto forward = [](int threads, bool wait) {
    Setting s(threads, wait);
    Tape<float> t;
    t.set_grad_enabled(false);
    auto input = [&](Shape sh, uint64_t seed) {
      Tensor<float> x(sh);
      const std::vector<float> v = random_floats(sh.numel(), seed);
      std::copy(v.begin(), v.end(), x.data());
      return t.input(x);
    };
    Var<float> q = input({1, 19, 128}, 7), k = input({1, 19, 128}, 8), v = input({1, 19, 128}, 9);
    Var<float> W = input({512, 128}, 10), b = input({512}, 11);
    Var<float> h = linear(attention(q, k, v, 4), W, b, Act::kGELU);
    return std::vector<float>(h.value(), h.value() + h.numel());
  };
  const HelperStats before = helper_stats();
  const std::vector<float> one = forward(1, false), two = forward(2, true);
  EXPECT_GE(helper_stats().on_helper - before.on_helper, 2) << "attention and linear split";
  ASSERT_EQ(one.size(), two.size());
  EXPECT_EQ(std::memcmp(one.data(), two.data(), one.size() * sizeof(float)), 0);
}

}  // namespace
}  // namespace symflow::ad
