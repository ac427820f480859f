#include "autodiff/gemm.h"

#include <omp.h>
#include <oneapi/dnnl/dnnl.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <stdexcept>
#include <string>

namespace symflow::ad {

namespace {
std::atomic<std::vector<GemmShape>*> g_recorder{nullptr};
std::mutex g_recorder_mutex;

void record(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, int64_t lda,
            int64_t ldb, int64_t ldc, bool accumulate) {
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

template <>
void gemm<float>(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                 const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                 int64_t ldc) {
  if (M == 0 || N == 0) return;
  record(trans_a, trans_b, M, N, K, lda, ldb, ldc, beta != 0.f);
  if (K == 0) {
    // dnnl rejects K = 0; C = beta C.
    for (int64_t i = 0; i < M; ++i)
      for (int64_t j = 0; j < N; ++j) C[i * ldc + j] = beta == 0.f ? 0.f : beta * C[i * ldc + j];
    return;
  }
  // Small products with more than a few rows run on the calling thread: oneDNN's split of them
  // over two threads costs more than it saves (the transformer's batch-1 velocity, 19-row
  // products of width 128 to 512: 10-step sample 5.8-6.9 ms on two threads, 4.2-5.2 ms with
  // this rule). Matrix-vector products (fewer rows) are bound by reading the weights and keep
  // every thread (the MLP's batch-1 velocity: 0.035-0.044 ms, 0.042-0.050 ms on one thread; a
  // kernel of our own splitting the outputs over the threads took 0.044-0.048 ms).
  // The choice depends on the shape alone, so it is the same at every call of a shape.
  const int threads = omp_get_max_threads();
  const bool serial = threads > 1 && M >= kSerialGemmMinRows && M * N * K < kSerialGemmWork;
  if (serial) omp_set_num_threads(1);
  const dnnl_status_t st = dnnl_sgemm(trans_a ? 'T' : 'N', trans_b ? 'T' : 'N', M, N, K, alpha, A,
                                      lda, B, ldb, beta, C, ldc);
  if (serial) omp_set_num_threads(threads);  // before any throw below
  if (st != dnnl_success)
    throw std::runtime_error("gemm: dnnl_sgemm failed with status " + std::to_string(st) +
                             " for M=" + std::to_string(M) + " N=" + std::to_string(N) +
                             " K=" + std::to_string(K));
}

template <>
void gemm<double>(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, double alpha,
                  const double* A, int64_t lda, const double* B, int64_t ldb, double beta,
                  double* C, int64_t ldc) {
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
}

}  // namespace symflow::ad
