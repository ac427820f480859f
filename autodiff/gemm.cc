#include "autodiff/gemm.h"

#include <omp.h>
#include <oneapi/dnnl/dnnl.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <stdexcept>
#include <string>

#include "autodiff/helper_thread.h"

namespace symflow::ad {

namespace {
std::atomic<std::vector<GemmShape>*> g_recorder{nullptr};
std::mutex g_recorder_mutex;

void record(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, int64_t lda, int64_t ldb,
            int64_t ldc, bool accumulate) {
  if (!g_recorder.load(std::memory_order_relaxed)) return;
  const GemmShape s{trans_a, trans_b, M, N, K, lda, ldb, ldc, accumulate, omp_in_parallel() != 0};
  std::lock_guard<std::mutex> lock(g_recorder_mutex);
  // Read again under the lock: set_gemm_recorder(nullptr) may have run since.
  if (std::vector<GemmShape>* rec = g_recorder.load(std::memory_order_relaxed)) rec->push_back(s);
}
}  // namespace

void set_gemm_recorder(std::vector<GemmShape>* rec) {
  std::lock_guard<std::mutex> lock(g_recorder_mutex);
  g_recorder.store(rec, std::memory_order_release);
}

namespace {

// dnnl_sgemm on the calling thread's OpenMP threads; throws if it reports an error.
void sgemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
           int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  const dnnl_status_t st = dnnl_sgemm(trans_a ? 'T' : 'N', trans_b ? 'T' : 'N', M, N, K, alpha, A,
                                      lda, B, ldb, beta, C, ldc);
  if (st != dnnl_success)
    throw std::runtime_error("gemm: dnnl_sgemm failed with status " + std::to_string(st) +
                             " for M=" + std::to_string(M) + " N=" + std::to_string(N) +
                             " K=" + std::to_string(K));
}

// One block, rows [i0, i1) x columns [j0, j1), of C = alpha op(A) op(B) + beta C, then its
// epilogue; run by run_in_two, which sets the thread's OpenMP thread count to 1.
struct Half {
  bool trans_a = false, trans_b = false;
  int64_t K = 0, lda = 0, ldb = 0, ldc = 0, i0 = 0, i1 = 0, j0 = 0, j1 = 0;
  float alpha = 1, beta = 0;
  const float* A = nullptr;
  const float* B = nullptr;
  float* C = nullptr;
  GemmEpilogue epilogue;

  void run() const {
    // Rows i0.. of op(A) and columns j0.. of op(B), in their stored layouts.
    const float* a = trans_a ? A + i0 : A + i0 * lda;
    const float* b = trans_b ? B + j0 * ldb : B + j0;
    sgemm(trans_a, trans_b, i1 - i0, j1 - j0, K, alpha, a, lda, b, ldb, beta, C + i0 * ldc + j0,
          ldc);
    if (epilogue) epilogue(i0, i1, j0, j1, /*may_fork=*/false);
  }
};

}  // namespace

template <>
void gemm<float>(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                 const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                 int64_t ldc, GemmEpilogue epilogue) {
  if (M == 0 || N == 0) return;
  record(trans_a, trans_b, M, N, K, lda, ldb, ldc, beta != 0.f);
  // Small products. oneDNN's own split of them over OpenMP's threads costs more than it saves:
  // with 19 rows (the transformer's batch-1 velocity) the 10-step sample took 5.8-6.9 ms on two
  // threads against 4.2-5.2 on one, and for one row (the MLP's) the fork and join of every
  // layer took about half of the velocity's time (docs/benchmarks.md).
  const int64_t work = M * N * K;
  const bool by_rows = M >= kSplitGemmMinRows && N < kSplitGemmRowsBelowCols;
  const bool split = K > 0 && work >= kSplitGemmMinWork && work < kSerialGemmWork &&
                     M < kSplitGemmMaxRows && (by_rows || N >= kSplitGemmMinCols);
  if (!split) {
    if (K == 0) {
      // dnnl rejects K = 0; C = beta C.
      for (int64_t i = 0; i < M; ++i)
        for (int64_t j = 0; j < N; ++j) C[i * ldc + j] = beta == 0.f ? 0.f : beta * C[i * ldc + j];
    } else if (work >= kSerialGemmWork) {
      sgemm(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    } else {
      OneOpenMPThread one;
      sgemm(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    }
    if (epilogue) epilogue(0, M, 0, N, true);  // after the thread count is restored
    return;
  }
  Half left{trans_a, trans_b, K, lda, ldb, ldc, 0, M, 0, N, alpha, beta, A, B, C, epilogue};
  Half right = left;
  if (by_rows) {
    left.i1 = right.i0 = M - M / 2;  // the caller, who starts first, takes the larger half
  } else {
    left.j1 = right.j0 = (N / 2 + kSplitGemmColAlign - 1) / kSplitGemmColAlign * kSplitGemmColAlign;
  }
  auto parts = [&](int part) { (part == 0 ? left : right).run(); };
  run_in_two(PartsRef(parts));
}

template <>
void gemm<double>(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, double alpha,
                  const double* A, int64_t lda, const double* B, int64_t ldb, double beta,
                  double* C, int64_t ldc, GemmEpilogue epilogue) {
  // op(A)(i, p) and op(B)(p, j) from the row-major storage.
  auto a = [&](int64_t i, int64_t p) { return trans_a ? A[p * lda + i] : A[i * lda + p]; };
  auto b = [&](int64_t p, int64_t j) { return trans_b ? B[j * ldb + p] : B[p * ldb + j]; };
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) C[i * ldc + j] = beta == 0.0 ? 0.0 : beta * C[i * ldc + j];
  constexpr int64_t kBlock = 64;
  // Blocks over p keep the summation order per C entry fixed: p ascending.
  for (int64_t p0 = 0; p0 < K; p0 += kBlock) {
    const int64_t p1 = std::min(K, p0 + kBlock);
    for (int64_t i = 0; i < M; ++i) {
      double* c = C + i * ldc;
      for (int64_t p = p0; p < p1; ++p) {
        const double aip = alpha * a(i, p);
        if (!trans_b) {
          const double* brow = B + p * ldb;
          for (int64_t j = 0; j < N; ++j) c[j] += aip * brow[j];
        } else {
          for (int64_t j = 0; j < N; ++j) c[j] += aip * b(p, j);
        }
      }
    }
  }
  if (epilogue && M > 0 && N > 0) epilogue(0, M, 0, N, true);
}

}  // namespace symflow::ad
